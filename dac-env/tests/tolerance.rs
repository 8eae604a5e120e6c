//! `tolerance` for every sigmoid against values worked out by hand from
//! dm_control's `utils/rewards.py` (docs/references.md, DMC §2).

use common::close;
use dac_env::tolerance::{Sigmoid, check_value_at_margin, tolerance};

mod common;

#[test]
fn tolerance_in_bounds_is_one_and_margin_zero_is_an_indicator() {
    for s in [
        Sigmoid::Gaussian,
        Sigmoid::Hyperbolic,
        Sigmoid::LongTail,
        Sigmoid::Reciprocal,
        Sigmoid::Cosine,
        Sigmoid::Linear,
        Sigmoid::Quadratic,
        Sigmoid::TanhSquared,
    ] {
        assert_eq!(tolerance(0.5, 0.0, 1.0, 0.3, s, 0.1), 1.0, "{s:?}");
        assert_eq!(tolerance(1.0, 0.0, 1.0, 0.3, s, 0.1), 1.0, "{s:?}");
        assert_eq!(tolerance(1.5, 0.0, 1.0, 0.0, s, 0.1), 0.0, "{s:?}");
        assert_eq!(tolerance(1.0, 0.0, 1.0, 0.0, s, 0.1), 1.0, "{s:?}");
        // At one margin from either bound the value is value_at_margin.
        close(
            tolerance(1.3, 0.0, 1.0, 0.3, s, 0.1),
            0.1,
            &format!("{s:?} above"),
        );
        close(
            tolerance(-0.3, 0.0, 1.0, 0.3, s, 0.1),
            0.1,
            &format!("{s:?} below"),
        );
        assert!(check_value_at_margin(0.1, s).is_ok());
        assert!(check_value_at_margin(1.0, s).is_err());
    }
}

#[test]
fn tolerance_sigmoid_values_by_hand() {
    // d = 2 (x = 3, bounds (0, 1), margin 1), v = 0.1 unless stated.
    let t = |s, v| tolerance(3.0, 0.0, 1.0, 1.0, s, v);
    // gaussian: exp(-½ (2k)²), k² = -2 ln 0.1 → 0.1^4.
    close(t(Sigmoid::Gaussian, 0.1), 1e-4, "gaussian");
    // hyperbolic: 1/cosh(2 arccosh 10) = 1/(2·10² − 1).
    close(t(Sigmoid::Hyperbolic, 0.1), 1.0 / 199.0, "hyperbolic");
    // long_tail: 1/((2·3)² + 1).
    close(t(Sigmoid::LongTail, 0.1), 1.0 / 37.0, "long_tail");
    // reciprocal: 1/(2·9 + 1).
    close(t(Sigmoid::Reciprocal, 0.1), 1.0 / 19.0, "reciprocal");
    // tanh_squared: 1 − tanh(2 artanh √0.9)²; tanh(2a) = 2t/(1+t²), t = √0.9.
    let tt = 2.0 * 0.9f64.sqrt() / 1.9;
    close(t(Sigmoid::TanhSquared, 0.1), 1.0 - tt * tt, "tanh_squared");
    // Finite-support sigmoids are 0 at d·k ≥ 1.
    assert_eq!(t(Sigmoid::Linear, 0.0), 0.0);
    assert_eq!(t(Sigmoid::Quadratic, 0.0), 0.0);
    assert_eq!(t(Sigmoid::Cosine, 0.0), 0.0);
    // d = 0.5 (x = 1.5).
    let h = |s, v| tolerance(1.5, 0.0, 1.0, 1.0, s, v);
    close(h(Sigmoid::Linear, 0.0), 0.5, "linear");
    close(h(Sigmoid::Linear, 0.5), 0.75, "linear v .5");
    close(h(Sigmoid::Quadratic, 0.0), 0.75, "quadratic");
    close(h(Sigmoid::Cosine, 0.0), 0.5, "cosine");
    close(
        h(Sigmoid::Gaussian, 0.1),
        0.1f64.powf(0.25),
        "gaussian d=.5",
    );
    // The closed forms of §2.
    close(
        tolerance(4.0, 10.0, f64::INFINITY, 10.0, Sigmoid::Linear, 0.0),
        0.4,
        "clip(x/10)",
    );
    close(
        tolerance(1.5, 2.0, f64::INFINITY, 1.0, Sigmoid::Linear, 0.5),
        0.75,
        "clip(x/2)",
    );
    close(
        tolerance(0.5, 0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0),
        0.75,
        "1 - c²",
    );
}
