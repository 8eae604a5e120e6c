//! Element-wise and reduction loops around the GEMMs, written over
//! exact-length slices (`chunks_exact`, `zip`) so that bounds checks vanish
//! and the loops vectorise.

use dac_core::Real;

/// Independent accumulators for horizontal sums (two AVX2 f32 vectors).
const LANES: usize = 16;

/// `sum(x)` with [`LANES`] independent accumulators.
#[inline]
pub(crate) fn sum<T: Real>(x: &[T]) -> T {
    let mut acc = [T::zero(); LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    let mut tail = T::zero();
    for &v in rest {
        tail += v;
    }
    reduce(acc) + tail
}

/// `sum(x * y)` with [`LANES`] independent accumulators.
#[inline]
pub(crate) fn dot<T: Real>(x: &[T], y: &[T]) -> T {
    let n = x.len();
    let y = &y[..n];
    let mut acc = [T::zero(); LANES];
    let cx = x.chunks_exact(LANES);
    let cy = y.chunks_exact(LANES);
    let (rx, ry) = (cx.remainder(), cy.remainder());
    for (a, b) in cx.zip(cy) {
        for ((s, &u), &v) in acc.iter_mut().zip(a).zip(b) {
            *s += u * v;
        }
    }
    let mut tail = T::zero();
    for (&u, &v) in rx.iter().zip(ry) {
        tail += u * v;
    }
    reduce(acc) + tail
}

#[inline(always)]
fn reduce<T: Real>(acc: [T; LANES]) -> T {
    // Pairwise, fixed order.
    let mut a = acc;
    let mut w = LANES;
    while w > 1 {
        w /= 2;
        for i in 0..w {
            a[i] += a[i + w];
        }
    }
    a[0]
}

/// `dst[r, :] += bias` for every row.
#[inline]
pub(crate) fn add_bias<T: Real>(dst: &mut [T], bias: &[T]) {
    let w = bias.len();
    for row in dst.chunks_exact_mut(w) {
        for (d, &b) in row.iter_mut().zip(bias) {
            *d += b;
        }
    }
}

/// `x <- relu(x + bias)`, row-wise.
#[inline]
pub(crate) fn bias_relu<T: Real>(x: &mut [T], bias: &[T]) {
    let w = bias.len();
    let zero = T::zero();
    for row in x.chunks_exact_mut(w) {
        for (d, &b) in row.iter_mut().zip(bias) {
            let v = *d + b;
            *d = if v > zero { v } else { zero };
        }
    }
}

/// Bias, LayerNorm and ReLU over rows of width `w = bias.len()`: reads the
/// GEMM output from `z` and overwrites it with the normalised `xhat`; writes
/// `1 / sqrt(var + eps)` per row into `rstd` and the activation into `act`.
#[inline]
pub(crate) fn bias_ln_relu<T: Real>(
    z: &mut [T],
    rstd: &mut [T],
    act: &mut [T],
    bias: &[T],
    scale: &[T],
    shift: &[T],
    eps: T,
) {
    let w = bias.len();
    let (scale, shift) = (&scale[..w], &shift[..w]);
    let inv_w = T::one() / T::of(w as f64);
    let zero = T::zero();
    for ((zr, ar), rs) in z
        .chunks_exact_mut(w)
        .zip(act.chunks_exact_mut(w))
        .zip(rstd.iter_mut())
    {
        for (d, &b) in zr.iter_mut().zip(bias) {
            *d += b;
        }
        let mean = sum(zr) * inv_w;
        for d in zr.iter_mut() {
            *d -= mean;
        }
        let var = dot(zr, zr) * inv_w;
        let r = T::one() / (var + eps).sqrt();
        *rs = r;
        for (((d, a), &g), &s) in zr.iter_mut().zip(ar.iter_mut()).zip(scale).zip(shift) {
            let xh = *d * r;
            *d = xh;
            let y = xh * g + s;
            *a = if y > zero { y } else { zero };
        }
    }
}

/// ReLU backward in place: `g <- g * (act > 0)` (a select, no branch).
#[inline]
pub(crate) fn relu_backward<T: Real>(g: &mut [T], act: &[T]) {
    let zero = T::zero();
    let act = &act[..g.len()];
    for (d, &a) in g.iter_mut().zip(act) {
        *d = if a > zero { *d } else { zero };
    }
}

/// LayerNorm + ReLU backward in place over rows of width `w = scale.len()`:
/// `g` holds dL/d(act) on entry and dL/d(pre-norm) on exit. When `dparams` is
/// given, adds dL/d(scale) and dL/d(shift) into it.
#[inline]
pub(crate) fn ln_relu_backward<T: Real>(
    g: &mut [T],
    act: &[T],
    xhat: &[T],
    rstd: &[T],
    scale: &[T],
    mut dparams: Option<(&mut [T], &mut [T])>,
) {
    let w = scale.len();
    let inv_w = T::one() / T::of(w as f64);
    let zero = T::zero();
    for (((gr, ar), xr), &r) in g
        .chunks_exact_mut(w)
        .zip(act.chunks_exact(w))
        .zip(xhat.chunks_exact(w))
        .zip(rstd)
    {
        // dy = g * relu'(y); dxhat = dy * scale.
        match dparams.as_mut() {
            Some((dscale, dshift)) => {
                let (dscale, dshift) = (&mut dscale[..w], &mut dshift[..w]);
                for (((((d, &a), &xh), &s), ds), dt) in gr
                    .iter_mut()
                    .zip(ar)
                    .zip(xr)
                    .zip(scale)
                    .zip(dscale.iter_mut())
                    .zip(dshift.iter_mut())
                {
                    let dy = if a > zero { *d } else { zero };
                    *ds += dy * xh;
                    *dt += dy;
                    *d = dy * s;
                }
            }
            None => {
                for ((d, &a), &s) in gr.iter_mut().zip(ar).zip(scale) {
                    let dy = if a > zero { *d } else { zero };
                    *d = dy * s;
                }
            }
        }
        let m1 = sum(gr) * inv_w;
        let m2 = dot(gr, xr) * inv_w;
        for (d, &xh) in gr.iter_mut().zip(xr) {
            *d = r * (*d - m1 - xh * m2);
        }
    }
}

/// `out = sum over rows of x` (rows of width `out.len()`), four rows at a
/// time so each column has independent partial sums.
#[inline]
pub(crate) fn col_sum<T: Real>(x: &[T], out: &mut [T]) {
    let w = out.len();
    out.fill(T::zero());
    let quads = x.chunks_exact(4 * w);
    let rest = quads.remainder();
    for q in quads {
        let (r0, q) = q.split_at(w);
        let (r1, q) = q.split_at(w);
        let (r2, r3) = q.split_at(w);
        for ((((o, &a), &b), &c), &d) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            *o += (a + b) + (c + d);
        }
    }
    for r in rest.chunks_exact(w) {
        for (o, &a) in out.iter_mut().zip(r) {
            *o += a;
        }
    }
}

/// `dst += src`.
#[inline]
pub(crate) fn add_assign<T: Real>(dst: &mut [T], src: &[T]) {
    let src = &src[..dst.len()];
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}
