//! Branch-free f32 `expm1`, `exp`, `tanh` and `log1p` that the compiler
//! vectorises, for the Tanh-Normal head's element-wise loops (libm's scalar
//! calls were 8-20% of a DAC update). Accurate to a few f32 ulps on the
//! ranges used (tested against f64 libm); the f64 path keeps libm.

const LOG2_E: f32 = std::f32::consts::LOG2_E;
/// ln 2 split for Cody-Waite range reduction (hi part exact in few bits).
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Adding and subtracting 1.5 * 2^23 rounds an f32 of magnitude < 2^22 to
/// the nearest integer.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// `2^k` for integral `k` in [-126, 127], by building the exponent bits.
#[inline(always)]
fn pow2i(k: f32) -> f32 {
    f32::from_bits(((k as i32 + 127) as u32) << 23)
}

/// `(2^k, expm1(r))` with `x = k ln 2 + r`, `|r| <= ln(2)/2`; `x` in [-87, 88].
#[inline(always)]
fn reduce(x: f32) -> (f32, f32) {
    let k = (x * LOG2_E + ROUND_MAGIC) - ROUND_MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Taylor to degree 7: remainder r^8/8! <= 5.3e-9 at |r| = ln(2)/2.
    let p = r
        * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    (pow2i(k), p)
}

/// `exp(x)` for `x` in [-87, 88].
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let (scale, p) = reduce(x);
    scale * (1.0 + p)
}

/// `(expm1(x), exp(x))` for `x` in [-87, 0], each with relative accuracy:
/// `expm1` near 0 (k = 0 there, so the polynomial is used as is), `exp`
/// where it is tiny.
#[inline(always)]
pub(crate) fn expm1_and_exp(x: f32) -> (f32, f32) {
    let (scale, p) = reduce(x);
    (scale * p + (scale - 1.0), scale + scale * p)
}

/// `log1p(w)` for `w` in [0, 1]: `2 atanh(w / (2 + w))`, series to s^13
/// (s <= 1/3, remainder <= 5e-9 relative).
#[inline(always)]
pub(crate) fn log1p_unit(w: f32) -> f32 {
    let s = w / (2.0 + w);
    let z = s * s;
    2.0 * s
        * (1.0
            + z * (1.0 / 3.0
                + z * (1.0 / 5.0
                    + z * (1.0 / 7.0 + z * (1.0 / 9.0 + z * (1.0 / 11.0 + z * (1.0 / 13.0)))))))
}

/// `|x|` capped at 40 (where `tanh` is 1 in f32), NaN kept NaN: `f32::min`
/// would turn a NaN into 40 and hide a diverged network behind a valid
/// number, so the cap is a comparison that is false for NaN.
#[inline(always)]
fn abs_capped(x: f32) -> f32 {
    let ax = x.abs();
    if ax > 40.0 { 40.0 } else { ax }
}

/// `copysign(magnitude, sign)`.
#[inline(always)]
fn with_sign_of(magnitude: f32, sign: f32) -> f32 {
    f32::from_bits((magnitude.to_bits() & 0x7fff_ffff) | (sign.to_bits() & 0x8000_0000))
}

/// `(tanh(x), log(1 - tanh(x)^2))` from one range reduction: with
/// `e = expm1(-2|x|)` and `w = exp(-2|x|)`, `tanh|x| = -e / (2 + e)` and
/// `log(1 - tanh^2) = 2 (ln 2 - |x| - log1p(w))`.
#[inline(always)]
pub(crate) fn tanh_and_log_det(x: f32) -> (f32, f32) {
    let ax = abs_capped(x);
    let (e, w) = expm1_and_exp(-2.0 * ax);
    let t = -e / (2.0 + e);
    let log_det = 2.0 * (std::f32::consts::LN_2 - x.abs() - log1p_unit(w));
    (with_sign_of(t, x), log_det)
}

/// `(tanh(x), 1 - tanh(x)^2)`, the latter as `4 w / (1 + w)^2` with
/// `w = exp(-2|x|)`, free of the cancellation of `1 - tanh^2` near +-1.
#[inline(always)]
pub(crate) fn tanh_and_sech2(x: f32) -> (f32, f32) {
    let ax = abs_capped(x);
    let (e, w) = expm1_and_exp(-2.0 * ax);
    let d = 2.0 + e;
    (with_sign_of(-e / d, x), 4.0 * w / (d * d))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(lo: f32, hi: f32, n: usize) -> impl Iterator<Item = f32> {
        (0..=n).map(move |i| lo + (hi - lo) * i as f32 / n as f32)
    }

    fn rel(a: f32, b: f64) -> f64 {
        (a as f64 - b).abs() / b.abs().max(1e-30)
    }

    #[test]
    fn tanh_within_a_few_ulps() {
        let (mut worst, mut worst_sech2) = (0.0f64, 0.0f64);
        for x in grid(-20.0, 20.0, 400_001).chain(grid(-1e-3, 1e-3, 20_001)) {
            let want = (x as f64).tanh();
            let got = tanh_and_sech2(x).0;
            let err = if want.abs() < 1e-30 {
                got.abs() as f64
            } else {
                rel(got, want)
            };
            worst = worst.max(err);
            assert_eq!(tanh_and_log_det(x).0, got);
            let sech2 = 1.0 / (x as f64).cosh().powi(2);
            if x.abs() <= 40.0 {
                worst_sech2 = worst_sech2.max(rel(tanh_and_sech2(x).1, sech2));
            }
        }
        eprintln!("tanh max relative error {worst:e}, sech^2 {worst_sech2:e}");
        assert!(
            worst_sech2 < 6.0 * f32::EPSILON as f64,
            "sech^2 relative error {worst_sech2:e}"
        );
        assert!(
            worst < 4.0 * f32::EPSILON as f64,
            "tanh relative error {worst:e}"
        );
    }

    #[test]
    fn log_det_accurate_and_finite() {
        let mut worst = 0.0f64;
        for x in grid(-60.0, 60.0, 600_001) {
            let xd = x as f64;
            let want = 2.0 * (std::f64::consts::LN_2 - xd.abs() - (-2.0 * xd.abs()).exp().ln_1p());
            let got = tanh_and_log_det(x).1 as f64;
            assert!(got.is_finite());
            // Absolute error relative to max(|value|, 1): the term enters a sum.
            worst = worst.max((got - want).abs() / want.abs().max(1.0));
        }
        eprintln!("log-det max error {worst:e}");
        assert!(worst < 4.0 * f32::EPSILON as f64, "log-det error {worst:e}");
    }

    #[test]
    fn nan_stays_nan() {
        let nan = f32::NAN;
        let (t, log_det) = tanh_and_log_det(nan);
        assert!(
            t.is_nan() && log_det.is_nan(),
            "tanh_and_log_det(NaN) = ({t}, {log_det})"
        );
        let (t, sech2) = tanh_and_sech2(nan);
        assert!(
            t.is_nan() && sech2.is_nan(),
            "tanh_and_sech2(NaN) = ({t}, {sech2})"
        );
        assert!(exp(nan).is_nan());
        let (em1, e) = expm1_and_exp(nan);
        assert!(em1.is_nan() && e.is_nan());
        assert!(log1p_unit(nan).is_nan());
        // Large but finite inputs still saturate instead of overflowing.
        let (t, sech2) = tanh_and_sech2(1e30);
        assert!(t == 1.0 && (0.0..1e-30).contains(&sech2));
        assert_eq!(tanh_and_sech2(-f32::INFINITY).0, -1.0);
    }

    #[test]
    fn exp_within_a_few_ulps_on_the_log_std_range() {
        let mut worst = 0.0f64;
        for x in grid(-10.5, 2.5, 400_001) {
            worst = worst.max(rel(exp(x), (x as f64).exp()));
        }
        eprintln!("exp max relative error {worst:e}");
        assert!(
            worst < 4.0 * f32::EPSILON as f64,
            "exp relative error {worst:e}"
        );
    }
}
