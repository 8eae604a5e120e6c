//! dm_control's `rewards.tolerance`: 1 inside `bounds`, decaying outside
//! with a chosen sigmoid so that the value is `value_at_margin` at distance
//! `margin` from the nearest bound.

use std::f64::consts::PI;

/// The shape of the decay outside the bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sigmoid {
    /// `exp(-½ (d k)²)`, `k = sqrt(-2 ln v)`.
    Gaussian,
    /// `1 / cosh(d k)`, `k = arccosh(1/v)`.
    Hyperbolic,
    /// `1 / ((d k)² + 1)`, `k = sqrt(1/v - 1)`.
    LongTail,
    /// `1 / (|d| k + 1)`, `k = 1/v - 1`.
    Reciprocal,
    /// `(1 + cos(π d k)) / 2` for `|d k| < 1`, else 0; `k = arccos(2v - 1)/π`.
    Cosine,
    /// `1 - d k` for `|d k| < 1`, else 0; `k = 1 - v`.
    Linear,
    /// `1 - (d k)²` for `|d k| < 1`, else 0; `k = sqrt(1 - v)`.
    Quadratic,
    /// `1 - tanh(d k)²`, `k = arctanh(sqrt(1 - v))`.
    TanhSquared,
}

/// The sigmoid at distance `d` (in margins) with value `v` at `d = 1`.
///
/// Parameter ranges are those dm_control asserts; they are fixed constants
/// in the tasks, and are checked by [`check_value_at_margin`] in the tests.
#[inline]
pub(crate) fn sigmoid(d: f64, v: f64, kind: Sigmoid) -> f64 {
    match kind {
        Sigmoid::Gaussian => {
            let k = (-2.0 * v.ln()).sqrt();
            (-0.5 * (d * k) * (d * k)).exp()
        }
        Sigmoid::Hyperbolic => {
            let k = (1.0 / v).acosh();
            1.0 / (d * k).cosh()
        }
        Sigmoid::LongTail => {
            let k = (1.0 / v - 1.0).sqrt();
            1.0 / ((d * k) * (d * k) + 1.0)
        }
        Sigmoid::Reciprocal => {
            let k = 1.0 / v - 1.0;
            1.0 / (d.abs() * k + 1.0)
        }
        Sigmoid::Cosine => {
            let k = (2.0 * v - 1.0).acos() / PI;
            let s = d * k;
            if s.abs() < 1.0 {
                (1.0 + (PI * s).cos()) / 2.0
            } else {
                0.0
            }
        }
        Sigmoid::Linear => {
            let s = d * (1.0 - v);
            if s.abs() < 1.0 { 1.0 - s } else { 0.0 }
        }
        Sigmoid::Quadratic => {
            let s = d * (1.0 - v).sqrt();
            if s.abs() < 1.0 { 1.0 - s * s } else { 0.0 }
        }
        Sigmoid::TanhSquared => {
            let k = (1.0 - v).sqrt().atanh();
            let t = (d * k).tanh();
            1.0 - t * t
        }
    }
}

/// Whether `v` is an allowed `value_at_margin` for `kind` (dm_control's
/// checks: `0 < v < 1`, or `0 <= v < 1` for the finite-support sigmoids).
pub fn check_value_at_margin(v: f64, kind: Sigmoid) -> Result<(), String> {
    let ok = match kind {
        Sigmoid::Cosine | Sigmoid::Linear | Sigmoid::Quadratic => (0.0..1.0).contains(&v),
        _ => v > 0.0 && v < 1.0,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "value_at_margin {v} is out of range for sigmoid {kind:?}"
        ))
    }
}

/// `rewards.tolerance(x, bounds=(lo, hi), margin, sigmoid, value_at_margin)`.
///
/// 1.0 when `lo <= x <= hi`; otherwise 0.0 when `margin == 0`, else the
/// sigmoid at `d = distance to the nearest bound / margin`.
#[inline]
pub fn tolerance(
    x: f64,
    lo: f64,
    hi: f64,
    margin: f64,
    kind: Sigmoid,
    value_at_margin: f64,
) -> f64 {
    let in_bounds = lo <= x && x <= hi;
    if margin == 0.0 {
        return if in_bounds { 1.0 } else { 0.0 };
    }
    if in_bounds {
        return 1.0;
    }
    let d = if x < lo {
        (lo - x) / margin
    } else {
        (x - hi) / margin
    };
    sigmoid(d, value_at_margin, kind)
}

/// Gaussian tolerance with dm_control's default `value_at_margin` 0.1.
#[inline]
pub(crate) fn gaussian(x: f64, lo: f64, hi: f64, margin: f64) -> f64 {
    tolerance(x, lo, hi, margin, Sigmoid::Gaussian, 0.1)
}
