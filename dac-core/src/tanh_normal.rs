//! The Tanh-Normal policy distribution: a diagonal Normal squashed by tanh.
//!
//! The actor's raw log-std is mapped smoothly into (-10, 2) by
//! `log_std = -10 + 6 (1 + tanh(raw))` (no hard clip), and a sample at std
//! multiplier `t` (the "temperature": 1 conservative, `f_sigma` optimistic, 0
//! deterministic) is `a = tanh(u)`, `u = mean + t * std * eps`. Its log-density
//! is `sum_i [log N(u_i; mean_i, t std_i) - log(1 - tanh(u_i)^2)]`, the log-det
//! computed stably as `2 (log 2 - u - softplus(-2u))`.

use crate::real::Real;

/// Lower end of the log-std range.
pub const LOG_STD_MIN: f64 = -10.0;
/// Upper end of the log-std range.
pub const LOG_STD_MAX: f64 = 2.0;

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
    pub pre_tanh: Vec<T>,
    /// The action `tanh(u)`.
    pub action: Vec<T>,
    /// `d log_std / d raw`.
    pub dlogstd_draw: Vec<T>,
    /// The standard-normal noise used.
    pub noise: Vec<T>,
    /// Log-density of each row's action at the sampled std (`0` when
    /// `temperature == 0`, where the density is a point mass).
    pub log_prob: Vec<T>,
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
pub fn log_det_tanh<T: Real>(u: T) -> T {
    let two = T::of(2.0);
    two * (T::of(std::f64::consts::LN_2) - u - softplus(-two * u))
}

/// Maps the actor's raw log-std output into (-10, 2).
#[inline]
pub fn squash_log_std<T: Real>(raw: T) -> T {
    T::of(LOG_STD_MIN) + T::of(0.5 * (LOG_STD_MAX - LOG_STD_MIN)) * (T::one() + raw.tanh())
}

/// Reference (host) forward pass; see [`crate::backend::Backend::tanh_normal_forward`].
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
    out.resize(batch, dim);
    out.temperature = temperature;
    let half_ln_2pi = T::of(0.5 * (2.0 * std::f64::consts::PI).ln());
    let half_range = T::of(0.5 * (LOG_STD_MAX - LOG_STD_MIN));
    let ln_t = if temperature > T::zero() {
        temperature.ln()
    } else {
        T::zero()
    };
    for r in 0..batch {
        let h = &head[r * 2 * dim..(r + 1) * 2 * dim];
        let mut lp = T::zero();
        for i in 0..dim {
            let k = r * dim + i;
            let mean = h[i];
            let th = h[dim + i].tanh();
            let ls = T::of(LOG_STD_MIN) + half_range * (T::one() + th);
            let std = ls.exp();
            let eps = noise[k];
            let u = mean + temperature * std * eps;
            out.mean[k] = mean;
            out.log_std[k] = ls;
            out.std[k] = std;
            out.dlogstd_draw[k] = half_range * (T::one() - th * th);
            out.noise[k] = eps;
            out.pre_tanh[k] = u;
            out.action[k] = u.tanh();
            lp += -T::of(0.5) * eps * eps - ls - ln_t - half_ln_2pi - log_det_tanh(u);
        }
        out.log_prob[r] = if temperature > T::zero() {
            lp
        } else {
            T::zero()
        };
    }
}

/// Reference (host) VJP; see [`crate::backend::Backend::tanh_normal_backward`].
pub fn backward<T: Real>(sample: &TanhNormalBatch<T>, grads: HeadGrads<'_, T>, grad_head: &mut [T]) {
    let (batch, dim) = (sample.batch, sample.dim);
    assert_eq!(grad_head.len(), batch * 2 * dim, "grad_head must be [batch, 2*dim]");
    let t = sample.temperature;
    let two = T::of(2.0);
    for r in 0..batch {
        let g_lp = grads.log_prob.map_or(T::zero(), |g| g[r]);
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
