//! BRO's bounded scalar adjusters (the optimism beta_o and the KL weight):
//! a raw parameter `p` maps to `v = exp(lo + (hi - lo) / 2 * (1 + tanh p))`,
//! so `v` lies in `(e^lo, e^hi)`, smoothly and strictly positive (BRO:
//! `lo = -10`, `hi = 7.5`). Source: BRO's
//! `jaxrl/bro/temperature.py:6-15` (docs/references.md, BRO §3).

/// The value `exp(lo + (hi - lo) / 2 * (1 + tanh p))`.
pub fn value(p: f64, lo: f64, hi: f64) -> f64 {
    (lo + 0.5 * (hi - lo) * (1.0 + p.tanh())).exp()
}

/// `d value / d p = value * (hi - lo) / 2 * (1 - tanh(p)^2)`.
pub fn derivative(p: f64, lo: f64, hi: f64) -> f64 {
    let t = p.tanh();
    value(p, lo, hi) * 0.5 * (hi - lo) * (1.0 - t * t)
}

/// The raw parameter of an initial value `v0` in `(e^lo, e^hi)`:
/// `atanh((ln v0 - lo) / ((hi - lo) / 2) - 1)`.
pub fn raw(v0: f64, lo: f64, hi: f64) -> f64 {
    ((v0.ln() - lo) / (0.5 * (hi - lo)) - 1.0).atanh()
}

/// Gradient with respect to `p` of the optimism loss
/// `(beta_o - pessimism) * (k - k*)` (pessimism 0 in BRO): if the KL per
/// dimension `k` is above its target, beta_o goes down.
pub(crate) fn optimism_grad(p: f64, lo: f64, hi: f64, kl_per_dim: f64, target: f64) -> f64 {
    derivative(p, lo, hi) * (kl_per_dim - target)
}

/// Gradient with respect to `p` of the KL-weight loss `-tau * (k - k*)`:
/// if `k` is above its target, tau goes up.
pub(crate) fn kl_weight_grad(p: f64, lo: f64, hi: f64, kl_per_dim: f64, target: f64) -> f64 {
    -derivative(p, lo, hi) * (kl_per_dim - target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bro_initial_raw_values_and_bounds() {
        let (lo, hi) = (-10.0, 7.5);
        // BRO §3: beta_o = 1.0 at p = 0.143841, tau = 0.25 at p = -0.015578.
        assert!((raw(1.0, lo, hi) - 0.143841).abs() < 1e-6);
        assert!((raw(0.25, lo, hi) + 0.015578).abs() < 1e-6);
        assert!((value(raw(0.25, lo, hi), lo, hi) - 0.25).abs() < 1e-12);
        assert!(value(-30.0, lo, hi) > 0.0 && value(30.0, lo, hi) <= hi.exp());
        let h = 1e-6;
        for p in [-0.7, 0.0, 0.3] {
            let fd = (value(p + h, lo, hi) - value(p - h, lo, hi)) / (2.0 * h);
            assert!((fd - derivative(p, lo, hi)).abs() < 1e-6 * fd.abs().max(1.0));
        }
        // Signs: above target the optimism falls, the KL weight rises.
        assert!(optimism_grad(0.1, lo, hi, 0.2, 0.05) > 0.0);
        assert!(kl_weight_grad(0.1, lo, hi, 0.2, 0.05) < 0.0);
    }
}
