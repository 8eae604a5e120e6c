//! Helpers shared by dac-env's integration tests.

/// `a` equals `b` to 1e-9 relative (plus 1e-9 absolute), or the test fails
/// naming `what`.
pub fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: got {a}, expected {b}"
    );
}
