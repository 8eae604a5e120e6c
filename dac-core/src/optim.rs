//! Adam (and AdamW), written once on host slices: backends that keep
//! parameters on the host call [`adam_update`]; the scalar adjusters (alpha,
//! beta_ub, tau) use [`ScalarAdam`].
//!
//! AdamW is Adam with decoupled weight decay (Loshchilov & Hutter, 2019), as
//! optax's `adamw`: `p <- p - lr * (m_hat / (sqrt(v_hat) + eps) + wd * p)`,
//! on every parameter (no mask), `p` the value before the step. With
//! `weight_decay = 0` the update is Adam's, bit for bit (a separate loop).

use serde::{Deserialize, Serialize};

use crate::real::Real;

/// Adam's hyperparameters (no gradient clipping); AdamW when
/// `weight_decay > 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamHyper {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
    /// Decoupled weight decay (0: plain Adam; BRO's AdamW: 1e-4).
    #[serde(default)]
    pub weight_decay: f64,
}

impl AdamHyper {
    /// The networks' Adam: lr 3e-4, betas (0.9, 0.999), eps 1e-8.
    pub const NETWORK: AdamHyper = AdamHyper {
        lr: 3e-4,
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-8,
        weight_decay: 0.0,
    };

    /// Bias-corrected step size and epsilon for step `t >= 1`, so that
    /// `p -= step * m / (sqrt(v) + eps_hat)` equals the textbook update
    /// `p -= lr * m_hat / (sqrt(v_hat) + eps)`.
    pub fn corrected(&self, t: u64) -> (f64, f64) {
        let t = t.max(1) as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        (self.lr * bc2.sqrt() / bc1, self.eps * bc2.sqrt())
    }
}

/// One Adam step over flat slices (Kingma & Ba, Algorithm 1, with the
/// bias correction folded into the step size).
pub fn adam_update<T: Real>(
    params: &mut [T],
    grads: &[T],
    m: &mut [T],
    v: &mut [T],
    hyper: &AdamHyper,
    t: u64,
) {
    let n = params.len();
    let (grads, m, v) = (&grads[..n], &mut m[..n], &mut v[..n]);
    let (step, eps_hat) = hyper.corrected(t);
    let (b1, b2) = (T::of(hyper.beta1), T::of(hyper.beta2));
    let (c1, c2) = (T::one() - b1, T::one() - b2);
    let (step, eps_hat) = (T::of(step), T::of(eps_hat));
    if hyper.weight_decay != 0.0 {
        let decay = T::of(hyper.lr * hyper.weight_decay);
        for i in 0..n {
            let g = grads[i];
            let mi = b1 * m[i] + c1 * g;
            let vi = b2 * v[i] + c2 * g * g;
            m[i] = mi;
            v[i] = vi;
            let p = params[i];
            params[i] = p - (step * mi / (vi.sqrt() + eps_hat) + decay * p);
        }
        return;
    }
    for i in 0..n {
        let g = grads[i];
        let mi = b1 * m[i] + c1 * g;
        let vi = b2 * v[i] + c2 * g * g;
        m[i] = mi;
        v[i] = vi;
        params[i] -= step * mi / (vi.sqrt() + eps_hat);
    }
}

/// `target <- rate * source + (1 - rate) * target` over flat slices.
pub fn polyak_update<T: Real>(source: &[T], target: &mut [T], rate: T) {
    let keep = T::one() - rate;
    for (t, &s) in target.iter_mut().zip(source) {
        *t = rate * s + keep * *t;
    }
}

/// Adam on one scalar parameter, in f64 (the adjusters' log-parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalarAdam {
    /// The parameter.
    pub value: f64,
    /// First moment.
    pub m: f64,
    /// Second moment.
    pub v: f64,
    /// Steps taken.
    pub t: u64,
    /// Hyperparameters.
    pub hyper: AdamHyper,
}

impl ScalarAdam {
    /// A fresh optimiser state around `value`.
    pub fn new(value: f64, hyper: AdamHyper) -> Self {
        Self {
            value,
            m: 0.0,
            v: 0.0,
            t: 0,
            hyper,
        }
    }

    /// One step against gradient `grad`.
    pub fn step(&mut self, grad: f64) {
        self.t += 1;
        let mut p = [self.value];
        let mut m = [self.m];
        let mut v = [self.v];
        adam_update(&mut p, &[grad], &mut m, &mut v, &self.hyper, self.t);
        (self.value, self.m, self.v) = (p[0], m[0], v[0]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_matches_textbook_update() {
        let h = AdamHyper::NETWORK;
        let mut p = [1.0f64, -2.0];
        let g = [0.5, -0.25];
        let (mut m, mut v) = ([0.0; 2], [0.0; 2]);
        let (mut p_ref, mut m_ref, mut v_ref) = (p, [0.0f64; 2], [0.0f64; 2]);
        for t in 1..=5u64 {
            adam_update(&mut p, &g, &mut m, &mut v, &h, t);
            for i in 0..2 {
                m_ref[i] = h.beta1 * m_ref[i] + (1.0 - h.beta1) * g[i];
                v_ref[i] = h.beta2 * v_ref[i] + (1.0 - h.beta2) * g[i] * g[i];
                let mh = m_ref[i] / (1.0 - h.beta1.powi(t as i32));
                let vh = v_ref[i] / (1.0 - h.beta2.powi(t as i32));
                p_ref[i] -= h.lr * mh / (vh.sqrt() + h.eps);
            }
        }
        for i in 0..2 {
            assert!((p[i] - p_ref[i]).abs() < 1e-12, "{} vs {}", p[i], p_ref[i]);
        }
    }

    #[test]
    fn adamw_matches_optax_decoupled_update() {
        let h = AdamHyper {
            weight_decay: 1e-4,
            lr: 1e-2,
            ..AdamHyper::NETWORK
        };
        let mut p = [1.0f64, -2.0];
        let g = [0.5, -0.25];
        let (mut m, mut v) = ([0.0; 2], [0.0; 2]);
        let (mut p_ref, mut m_ref, mut v_ref) = (p, [0.0f64; 2], [0.0f64; 2]);
        for t in 1..=5u64 {
            adam_update(&mut p, &g, &mut m, &mut v, &h, t);
            for i in 0..2 {
                m_ref[i] = h.beta1 * m_ref[i] + (1.0 - h.beta1) * g[i];
                v_ref[i] = h.beta2 * v_ref[i] + (1.0 - h.beta2) * g[i] * g[i];
                let mh = m_ref[i] / (1.0 - h.beta1.powi(t as i32));
                let vh = v_ref[i] / (1.0 - h.beta2.powi(t as i32));
                p_ref[i] -= h.lr * (mh / (vh.sqrt() + h.eps) + h.weight_decay * p_ref[i]);
            }
        }
        for i in 0..2 {
            assert!((p[i] - p_ref[i]).abs() < 1e-12, "{} vs {}", p[i], p_ref[i]);
        }
        // A zero gradient still shrinks every parameter by lr * wd.
        let mut q = [3.0f64];
        adam_update(&mut q, &[0.0], &mut [0.0], &mut [0.0], &h, 1);
        assert!((q[0] - 3.0 * (1.0 - 1e-6)).abs() < 1e-15, "{}", q[0]);
    }

    #[test]
    fn polyak_blends() {
        let mut t = [0.0f32, 10.0];
        polyak_update(&[1.0, 0.0], &mut t, 0.25);
        assert_eq!(t, [0.25, 7.5]);
    }
}
