//! The Tanh-Normal policy distribution: a diagonal Normal squashed by tanh.
//!
//! The actor's raw log-std is mapped smoothly into (-10, 2) by
//! `log_std = -10 + 6 (1 + tanh(raw))` (no hard clip), and a sample at std
//! multiplier `t` (the "temperature": 1 conservative, `f_sigma` optimistic, 0
//! deterministic) is `a = tanh(u)`, `u = mean + t * std * eps`. Its log-density
//! is `sum_i [log N(u_i; mean_i, t std_i) - log(1 - tanh(u_i)^2)]`, the log-det
//! computed stably as `2 (log 2 - u - softplus(-2u))`.

use std::any::{Any, TypeId};

use crate::fast_f32;
use crate::real::Real;

/// Lower end of the log-std range.
pub(crate) const LOG_STD_MIN: f64 = -10.0;
/// Upper end of the log-std range.
pub(crate) const LOG_STD_MAX: f64 = 2.0;

/// A batch of reparameterised Tanh-Normal samples with what their VJP needs.
/// All matrices are `[batch, dim]` row-major; buffers grow on first use only.
#[derive(Clone, Debug, Default)]
pub struct TanhNormalBatch<T> {
    /// Rows in the batch.
    pub batch: usize,
    /// Action dimensions.
    pub dim: usize,
    /// Std multiplier the sample was drawn at.
    pub temperature: T,
    /// Mean of the base Normal.
    pub mean: Vec<T>,
    /// Log of the unscaled std, in (-10, 2).
    pub log_std: Vec<T>,
    /// Unscaled std, `exp(log_std)`.
    pub std: Vec<T>,
    /// Pre-tanh sample `u`.
    pub(crate) pre_tanh: Vec<T>,
    /// The action `tanh(u)`.
    pub action: Vec<T>,
    /// `d log_std / d raw`.
    pub(crate) dlogstd_draw: Vec<T>,
    /// The standard-normal noise used.
    pub noise: Vec<T>,
    /// Log-density of each row's action at the sampled std (`0` when
    /// `temperature == 0`, where the density is a point mass).
    pub log_prob: Vec<T>,
    /// Per-element log-density terms before the row sum (scratch).
    pub(crate) log_prob_terms: Vec<T>,
}

impl<T: Real> TanhNormalBatch<T> {
    /// Sizes every buffer for `batch x dim`; allocates only when growing.
    pub fn resize(&mut self, batch: usize, dim: usize) {
        self.batch = batch;
        self.dim = dim;
        let n = batch * dim;
        for v in [
            &mut self.mean,
            &mut self.log_std,
            &mut self.std,
            &mut self.pre_tanh,
            &mut self.action,
            &mut self.dlogstd_draw,
            &mut self.noise,
            &mut self.log_prob_terms,
        ] {
            v.resize(n, T::zero());
        }
        self.log_prob.resize(batch, T::zero());
    }
}

/// Incoming gradients for the head's VJP; `None` means zero.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeadGrads<'a, T> {
    /// d loss / d action `[batch, dim]`.
    pub action: Option<&'a [T]>,
    /// d loss / d log_prob `[batch]`.
    pub log_prob: Option<&'a [T]>,
    /// d loss / d mean `[batch, dim]` (direct, e.g. from a KL term).
    pub mean: Option<&'a [T]>,
    /// d loss / d log_std `[batch, dim]` (direct, e.g. from a KL term).
    pub log_std: Option<&'a [T]>,
}

/// `softplus(x) = log(1 + exp(x))`, stable for large |x|.
#[inline]
pub fn softplus<T: Real>(x: T) -> T {
    if x > T::zero() {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

/// `log(1 - tanh(u)^2)` computed stably.
#[inline]
pub(crate) fn log_det_tanh<T: Real>(u: T) -> T {
    let two = T::of(2.0);
    two * (T::of(std::f64::consts::LN_2) - u - softplus(-two * u))
}

/// Maps the actor's raw log-std output into (-10, 2).
#[inline]
pub fn squash_log_std<T: Real>(raw: T) -> T {
    T::of(LOG_STD_MIN) + T::of(0.5 * (LOG_STD_MAX - LOG_STD_MIN)) * (T::one() + raw.tanh())
}

/// Reference (host) forward pass; see [`crate::backend::Backend::tanh_normal_forward`].
/// In f32 the element-wise work runs through vectorised kernels (a few ulps
/// from libm); in f64 through libm.
pub fn forward<T: Real>(
    head: &[T],
    noise: &[T],
    dim: usize,
    temperature: T,
    out: &mut TanhNormalBatch<T>,
) {
    let batch = noise.len() / dim;
    assert_eq!(noise.len(), batch * dim, "noise must be [batch, dim]");
    assert_eq!(head.len(), batch * 2 * dim, "head must be [batch, 2*dim]");
    if let (Some(head), Some(noise)) = (as_f32(head), as_f32(noise)) {
        let out = (out as &mut dyn Any)
            .downcast_mut::<TanhNormalBatch<f32>>()
            .expect("T is f32");
        return forward_f32(head, noise, dim, temperature.f32(), out);
    }
    forward_libm(head, noise, dim, temperature, out);
}

/// `s` as `&[f32]` when `T` is `f32`.
fn as_f32<T: 'static>(s: &[T]) -> Option<&[f32]> {
    if TypeId::of::<T>() == TypeId::of::<f32>() {
        // SAFETY: T is f32 (checked above), so the layout is identical.
        Some(unsafe { std::slice::from_raw_parts(s.as_ptr().cast::<f32>(), s.len()) })
    } else {
        None
    }
}

/// Element-wise constants of the log-density: `-ln t - ln(2 pi) / 2`.
fn log_density_offset<T: Real>(temperature: T) -> T {
    let ln_t = if temperature > T::zero() {
        temperature.ln()
    } else {
        T::zero()
    };
    -ln_t - T::of(0.5 * (2.0 * std::f64::consts::PI).ln())
}

/// The f32 forward: gathers means and raw log-stds into contiguous rows,
/// then one branch-free loop the compiler vectorises.
fn forward_f32(head: &[f32], noise: &[f32], dim: usize, t: f32, out: &mut TanhNormalBatch<f32>) {
    let batch = noise.len() / dim;
    out.resize(batch, dim);
    out.temperature = t;
    let n = batch * dim;
    for (r, h) in head.chunks_exact(2 * dim).enumerate() {
        out.mean[r * dim..(r + 1) * dim].copy_from_slice(&h[..dim]);
        out.log_std[r * dim..(r + 1) * dim].copy_from_slice(&h[dim..]);
    }
    out.noise.copy_from_slice(noise);
    let (lo, half_range) = (
        LOG_STD_MIN as f32,
        (0.5 * (LOG_STD_MAX - LOG_STD_MIN)) as f32,
    );
    let mean = &out.mean[..n];
    let eps = &out.noise[..n];
    let log_std = &mut out.log_std[..n];
    let std = &mut out.std[..n];
    let draw = &mut out.dlogstd_draw[..n];
    let pre = &mut out.pre_tanh[..n];
    let action = &mut out.action[..n];
    let terms = &mut out.log_prob_terms[..n];
    for k in 0..n {
        let (th, sech2) = fast_f32::tanh_and_sech2(log_std[k]);
        let ls = lo + half_range * (1.0 + th);
        let sd = fast_f32::exp(ls);
        let u = mean[k] + t * sd * eps[k];
        let (a, log_det) = fast_f32::tanh_and_log_det(u);
        log_std[k] = ls;
        std[k] = sd;
        draw[k] = half_range * sech2;
        pre[k] = u;
        action[k] = a;
        terms[k] = -0.5 * eps[k] * eps[k] - ls - log_det;
    }
    let offset = dim as f32 * log_density_offset(t);
    for (lp, row) in out
        .log_prob
        .iter_mut()
        .zip(out.log_prob_terms.chunks_exact(dim))
    {
        *lp = if t > 0.0 {
            row.iter().sum::<f32>() + offset
        } else {
            0.0
        };
    }
}

/// The libm forward, for f64 (gradient checks, cross-backend parity).
fn forward_libm<T: Real>(
    head: &[T],
    noise: &[T],
    dim: usize,
    temperature: T,
    out: &mut TanhNormalBatch<T>,
) {
    let half_range = T::of(0.5 * (LOG_STD_MAX - LOG_STD_MIN));
    let squash = |raw: T| {
        let th = raw.tanh();
        (
            T::of(LOG_STD_MIN) + half_range * (T::one() + th),
            half_range * (T::one() - th * th),
        )
    };
    forward_mapped(head, noise, dim, temperature, squash, out);
}

/// The forward pass with the raw log-std clipped into `[min, max]` instead
/// of squashed (CrossQ's actor: `jnp.clip(log_std, -20, 2)`), its gradient
/// 1 inside, 0 outside and 1/2 on a bound, as JAX's. libm throughout; the
/// VJP is [`backward`].
pub fn forward_clipped<T: Real>(
    head: &[T],
    noise: &[T],
    dim: usize,
    temperature: T,
    (min, max): (f64, f64),
    out: &mut TanhNormalBatch<T>,
) {
    let (lo, hi) = (T::of(min), T::of(max));
    let clip = |raw: T| {
        if raw < lo {
            (lo, T::zero())
        } else if raw > hi {
            (hi, T::zero())
        } else if raw == lo || raw == hi {
            (raw, T::of(0.5))
        } else {
            (raw, T::one())
        }
    };
    forward_mapped(head, noise, dim, temperature, clip, out);
}

/// The forward pass with `log_std_of(raw) = (log_std, d log_std / d raw)`.
fn forward_mapped<T: Real>(
    head: &[T],
    noise: &[T],
    dim: usize,
    temperature: T,
    log_std_of: impl Fn(T) -> (T, T),
    out: &mut TanhNormalBatch<T>,
) {
    let batch = noise.len() / dim;
    assert_eq!(head.len(), batch * 2 * dim, "head must be [batch, 2*dim]");
    out.resize(batch, dim);
    out.temperature = temperature;
    let offset = T::of(dim as f64) * log_density_offset(temperature);
    for r in 0..batch {
        let h = &head[r * 2 * dim..(r + 1) * 2 * dim];
        for i in 0..dim {
            let k = r * dim + i;
            let mean = h[i];
            let (ls, dls) = log_std_of(h[dim + i]);
            let std = ls.exp();
            let eps = noise[k];
            let u = mean + temperature * std * eps;
            out.mean[k] = mean;
            out.log_std[k] = ls;
            out.std[k] = std;
            out.dlogstd_draw[k] = dls;
            out.noise[k] = eps;
            out.pre_tanh[k] = u;
            out.action[k] = u.tanh();
            out.log_prob_terms[k] = -T::of(0.5) * eps * eps - ls - log_det_tanh(u);
        }
        let row = &out.log_prob_terms[r * dim..(r + 1) * dim];
        out.log_prob[r] = if temperature > T::zero() {
            row.iter().copied().sum::<T>() + offset
        } else {
            T::zero()
        };
    }
}

/// Reference (host) VJP; see [`crate::backend::Backend::tanh_normal_backward`].
pub fn backward<T: Real>(
    sample: &TanhNormalBatch<T>,
    grads: HeadGrads<'_, T>,
    grad_head: &mut [T],
) {
    let (batch, dim) = (sample.batch, sample.dim);
    assert_eq!(
        grad_head.len(),
        batch * 2 * dim,
        "grad_head must be [batch, 2*dim]"
    );
    let t = sample.temperature;
    let two = T::of(2.0);
    for r in 0..batch {
        // At temperature 0 the log-prob is reported as the constant 0.
        let g_lp = match grads.log_prob {
            Some(g) if t > T::zero() => g[r],
            _ => T::zero(),
        };
        for i in 0..dim {
            let k = r * dim + i;
            let a = sample.action[k];
            let g_a = grads.action.map_or(T::zero(), |g| g[k]);
            // d log_prob / d u = -d logdet/du = 2 tanh(u); direct d log_prob / d log_std = -1.
            let g_u = g_a * (T::one() - a * a) + g_lp * two * a;
            let g_mean = g_u + grads.mean.map_or(T::zero(), |g| g[k]);
            let g_ls = g_u * t * sample.std[k] * sample.noise[k] - g_lp
                + grads.log_std.map_or(T::zero(), |g| g[k]);
            grad_head[r * 2 * dim + i] = g_mean;
            grad_head[r * 2 * dim + dim + i] = g_ls * sample.dlogstd_draw[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn randn(rng: &mut Xoshiro256PlusPlus, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.sample(StandardNormal)).collect()
    }

    /// L = sum(ga . action) + sum(gl . log_prob) + sum(gm . mean) + sum(gs . log_std)
    fn loss(head: &[f64], noise: &[f64], dim: usize, t: f64, g: &[Vec<f64>; 4]) -> f64 {
        let mut s = TanhNormalBatch::default();
        forward(head, noise, dim, t, &mut s);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        dot(&s.action, &g[0])
            + dot(&s.log_prob, &g[1])
            + dot(&s.mean, &g[2])
            + dot(&s.log_std, &g[3])
    }

    #[test]
    fn vjp_matches_central_differences() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (batch, dim) = (4, 3);
        for t in [1.0, 1.25, 0.0] {
            let head: Vec<f64> = randn(&mut rng, batch * 2 * dim)
                .iter()
                .map(|x| 0.7 * x)
                .collect();
            let noise = randn(&mut rng, batch * dim);
            let g = [
                randn(&mut rng, batch * dim),
                randn(&mut rng, batch),
                randn(&mut rng, batch * dim),
                randn(&mut rng, batch * dim),
            ];
            let mut s = TanhNormalBatch::default();
            forward(&head, &noise, dim, t, &mut s);
            let grads = HeadGrads {
                action: Some(&g[0]),
                log_prob: Some(&g[1]),
                mean: Some(&g[2]),
                log_std: Some(&g[3]),
            };
            let mut analytic = vec![0.0; head.len()];
            backward(&s, grads, &mut analytic);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            let scale = analytic.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for i in 0..head.len() {
                let (mut hp, mut hm) = (head.clone(), head.clone());
                hp[i] += h;
                hm[i] -= h;
                let fd =
                    (loss(&hp, &noise, dim, t, &g) - loss(&hm, &noise, dim, t, &g)) / (2.0 * h);
                worst = worst.max((fd - analytic[i]).abs() / scale);
            }
            assert!(worst < 1e-4, "temperature {t}: relative error {worst}");
        }
    }

    #[test]
    fn log_prob_equals_change_of_variables_density() {
        // log p(a) = log N(atanh(a); m, t s) - log(1 - a^2), evaluated naively.
        let (m, raw, t) = (0.3f64, -0.4f64, 1.25f64);
        let s = squash_log_std(raw).exp() * t;
        for eps in [-1.5f64, -0.2, 0.0, 0.9, 2.0] {
            let mut out = TanhNormalBatch::default();
            forward(&[m, raw], &[eps], 1, t, &mut out);
            let a = out.action[0];
            let u = a.atanh();
            let normal =
                -0.5 * ((u - m) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
            let want = normal - (1.0 - a * a).ln();
            assert!(
                (out.log_prob[0] - want).abs() < 1e-8,
                "eps {eps}: {} vs {want}",
                out.log_prob[0]
            );
        }
        // And the density integrates to one over (-1, 1).
        let n = 200_000;
        let mut total = 0.0;
        for k in 0..n {
            let a = -1.0 + (k as f64 + 0.5) * 2.0 / n as f64;
            let u = a.atanh();
            let lp = -0.5 * ((u - m) / s).powi(2)
                - s.ln()
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - a * a).ln();
            total += lp.exp() * 2.0 / n as f64;
        }
        assert!((total - 1.0).abs() < 1e-3, "integral {total}");
    }

    #[test]
    fn f32_forward_is_as_accurate_as_libm() {
        // The vectorised f32 path against f64, next to the libm f32 path
        // against f64: its worst error may be at most twice libm's (plus
        // one f32 eps), field by field.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
        let (batch, dim) = (64, 7);
        for t in [1.0, 1.25, 0.0] {
            // Heads spanning saturated and small values of both outputs.
            let head: Vec<f32> = randn(&mut rng, batch * 2 * dim)
                .iter()
                .map(|x| 3.0 * *x as f32)
                .collect();
            let noise: Vec<f32> = randn(&mut rng, batch * dim)
                .iter()
                .map(|x| *x as f32)
                .collect();
            let wide = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<_>>();
            let mut exact = TanhNormalBatch::default();
            forward(&wide(&head), &wide(&noise), dim, t, &mut exact);
            let (mut fast, mut libm) = (
                TanhNormalBatch::<f32>::default(),
                TanhNormalBatch::<f32>::default(),
            );
            forward(&head, &noise, dim, t as f32, &mut fast);
            forward_libm(&head, &noise, dim, t as f32, &mut libm);
            let worst = |a: &[f32], b: &[f64]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (*x as f64 - y).abs() / y.abs().max(1.0))
                    .fold(0.0, f64::max)
            };
            let fields = [
                ("action", &fast.action, &libm.action, &exact.action),
                ("std", &fast.std, &libm.std, &exact.std),
                ("log_std", &fast.log_std, &libm.log_std, &exact.log_std),
                (
                    "dlogstd_draw",
                    &fast.dlogstd_draw,
                    &libm.dlogstd_draw,
                    &exact.dlogstd_draw,
                ),
                ("log_prob", &fast.log_prob, &libm.log_prob, &exact.log_prob),
            ];
            for (name, fast_field, libm_field, exact_field) in fields {
                let (e_fast, e_libm) = (
                    worst(fast_field, exact_field),
                    worst(libm_field, exact_field),
                );
                assert!(
                    e_fast <= 2.0 * e_libm + f32::EPSILON as f64,
                    "{name} at t={t}: fast error {e_fast:e}, libm error {e_libm:e}"
                );
            }
        }
    }

    #[test]
    fn log_std_is_squashed_into_its_range() {
        assert!((squash_log_std(0.0f64) - (-4.0)).abs() < 1e-12);
        assert!(squash_log_std(50.0f64) <= LOG_STD_MAX && squash_log_std(-50.0f64) >= LOG_STD_MIN);
        assert!((log_det_tanh(0.3f64) - (1.0 - 0.3f64.tanh().powi(2)).ln()).abs() < 1e-12);
        assert!(log_det_tanh(40.0f64).is_finite());
    }
}
#[cfg(test)]
mod history_tests {
    use super::*;

    /// Outputs depend on the inputs only, not on what the buffers held
    /// before (a resumed run starts from fresh buffers).
    #[test]
    fn output_is_independent_of_buffer_history() {
        let head: Vec<f32> = (0..2 * 6 * 256)
            .map(|i| ((i * 37 % 101) as f32) / 30.0 - 1.5)
            .collect();
        let noise: Vec<f32> = (0..6 * 256)
            .map(|i| ((i * 13 % 41) as f32) / 10.0 - 2.0)
            .collect();
        let mut a = TanhNormalBatch::<f32>::default();
        forward(&head, &noise, 6, 1.0, &mut a);
        let mut b = TanhNormalBatch::<f32>::default();
        let h2: Vec<f32> = head.iter().map(|x| x * 2.0).collect();
        forward(&h2, &noise, 6, 1.25, &mut b);
        forward(&head, &noise, 6, 1.0, &mut b);
        assert_eq!(a.action, b.action);
        assert_eq!(a.log_prob, b.log_prob);
        assert_eq!(a.dlogstd_draw, b.dlogstd_draw);
        // batch 1 then batch 256
        let mut c = TanhNormalBatch::<f32>::default();
        forward(&head[..12], &noise[..6], 6, 1.0, &mut c);
        forward(&head, &noise, 6, 1.0, &mut c);
        assert_eq!(a.action, c.action);
        assert_eq!(a.log_prob, c.log_prob);
    }

    /// A NaN raw log-std (a diverged network) must reach the log-prob and
    /// the action, in f32 (vectorised kernels) and f64 (libm), so that the
    /// trainer's non-finite check sees it; the other rows stay finite.
    #[test]
    fn nan_log_std_propagates() {
        fn check<T: Real>() {
            let dim = 2;
            // Row 0 finite, row 1 with a NaN raw log-std in dimension 1.
            let mut head: Vec<T> = [0.1, -0.2, 0.3, -0.4, 0.5, 0.6, 0.7, 0.8]
                .iter()
                .map(|&x| T::of(x))
                .collect();
            head[2 * dim + dim + 1] = T::of(f64::NAN);
            let noise: Vec<T> = [0.3, -1.0, 0.5, 0.2].iter().map(|&x| T::of(x)).collect();
            let mut s = TanhNormalBatch::<T>::default();
            forward(&head, &noise, dim, T::of(1.0), &mut s);
            assert!(s.log_std[dim + 1].f64().is_nan(), "log_std");
            assert!(s.std[dim + 1].f64().is_nan(), "std");
            assert!(s.action[dim + 1].f64().is_nan(), "action");
            assert!(s.log_prob[1].f64().is_nan(), "log_prob");
            assert!(
                s.log_prob[0].f64().is_finite()
                    && s.action[..dim].iter().all(|a| a.f64().is_finite())
            );
        }
        check::<f32>();
        check::<f64>();
    }
}
