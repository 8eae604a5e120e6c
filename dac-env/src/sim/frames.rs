//! Small helpers over MuJoCo's packed frame arrays (`xpos`, `xmat`).

/// Column `c` of row `r` of body/geom rotation `i` in an `xmat`-like array.
#[inline]
pub fn mat(xmat: &[f64], i: usize, r: usize, c: usize) -> f64 {
    xmat[9 * i + 3 * r + c]
}

/// Entry `i` of a packed array of 3-vectors.
#[inline]
pub fn vec3(a: &[f64], i: usize) -> [f64; 3] {
    [a[3 * i], a[3 * i + 1], a[3 * i + 2]]
}

/// `Rᵀ v` for the row-major rotation `i` of an `xmat`-like array (`v` in the
/// frame of body `i`; dm_control's `v.dot(R)`).
#[inline]
pub fn to_local(xmat: &[f64], i: usize, v: [f64; 3]) -> [f64; 3] {
    let r = &xmat[9 * i..9 * i + 9];
    [
        v[0] * r[0] + v[1] * r[3] + v[2] * r[6],
        v[0] * r[1] + v[1] * r[4] + v[2] * r[7],
        v[0] * r[2] + v[1] * r[5] + v[2] * r[8],
    ]
}
