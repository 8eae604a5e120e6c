//! Element-wise and reduction loops around the GEMMs, written over
//! exact-length slices (`chunks_exact`, `zip`) so that bounds checks vanish
//! and the loops vectorise.

use std::any::TypeId;

use dac_core::Real;

/// Independent accumulators for horizontal sums (two AVX2 f32 vectors).
pub(crate) const LANES: usize = 16;

/// `sum_l acc[l]`, added pairwise in a fixed order.
#[inline(always)]
pub(crate) fn reduce<T: Real>(acc: [T; LANES]) -> T {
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

/// The same slice as `f32`, when `T` is `f32`.
#[inline(always)]
pub(crate) fn as_f32<T: Real>(s: &[T]) -> Option<&[f32]> {
    (TypeId::of::<T>() == TypeId::of::<f32>())
        // SAFETY: T is f32, so the cast is the identity.
        .then(|| unsafe { std::slice::from_raw_parts(s.as_ptr().cast::<f32>(), s.len()) })
}

/// [`as_f32`], mutably.
#[inline(always)]
pub(crate) fn as_f32_mut<T: Real>(s: &mut [T]) -> Option<&mut [f32]> {
    (TypeId::of::<T>() == TypeId::of::<f32>())
        // SAFETY: T is f32, so the cast is the identity.
        .then(|| unsafe { std::slice::from_raw_parts_mut(s.as_mut_ptr().cast::<f32>(), s.len()) })
}

/// `lo + hi`, the 16 lanes of two AVX2 vectors, summed in [`reduce`]'s
/// pairwise order: the end of the hand-written vector reductions.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
pub(crate) fn simd_reduce(lo: std::arch::x86_64::__m256, hi: std::arch::x86_64::__m256) -> f32 {
    use std::arch::x86_64::*;
    // SAFETY: AVX2 is enabled for this build (the function's cfg).
    unsafe {
        let v8 = _mm256_add_ps(lo, hi);
        let v4 = _mm_add_ps(_mm256_castps256_ps128(v8), _mm256_extractf128_ps::<1>(v8));
        let v2 = _mm_add_ps(v4, _mm_movehl_ps(v4, v4));
        _mm_cvtss_f32(_mm_add_ss(v2, _mm_shuffle_ps::<1>(v2, v2)))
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

/// Column sums of columns `c0..c0 + out.len()` of the row-major `x` of
/// width `stride` (one thread's share of a bias gradient), four rows at a
/// time so each column has independent partial sums, in the same order for
/// every share.
#[inline]
pub(crate) fn col_sum_cols<T: Real>(x: &[T], stride: usize, c0: usize, out: &mut [T]) {
    let w = out.len();
    out.fill(T::zero());
    if w == 0 {
        return;
    }
    let rows = x.len() / stride;
    let row = |r: usize| &x[r * stride + c0..r * stride + c0 + w];
    let mut r = 0;
    while r + 4 <= rows {
        let (r0, r1, r2, r3) = (row(r), row(r + 1), row(r + 2), row(r + 3));
        for ((((o, &a), &b), &c), &d) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            *o += (a + b) + (c + d);
        }
        r += 4;
    }
    while r < rows {
        for (o, &a) in out.iter_mut().zip(row(r)) {
            *o += a;
        }
        r += 1;
    }
}

/// LayerNorm parameter gradients from per-chunk partials
/// `part = [chunks, 2, w]` (scale, then shift), columns `c0..c0 + gs.len()`,
/// summed in chunk order.
#[inline]
pub(crate) fn sum_chunks<T: Real>(part: &[T], w: usize, c0: usize, gs: &mut [T], gt: &mut [T]) {
    let n = gs.len();
    gs.fill(T::zero());
    gt.fill(T::zero());
    for chunk in part.chunks_exact(2 * w) {
        let (ps, pt) = chunk.split_at(w);
        for (g, &v) in gs.iter_mut().zip(&ps[c0..c0 + n]) {
            *g += v;
        }
        for (g, &v) in gt.iter_mut().zip(&pt[c0..c0 + n]) {
            *g += v;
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
