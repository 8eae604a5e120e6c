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

/// A LayerNorm layer's own parameters over its width: the Dense bias added
/// before the norm, the norm's scale and shift, and its epsilon.
#[derive(Clone, Copy)]
pub(crate) struct NormedBias<'a, T> {
    pub(crate) bias: &'a [T],
    pub(crate) scale: &'a [T],
    pub(crate) shift: &'a [T],
    pub(crate) eps: T,
}

/// Bias, LayerNorm and ReLU over rows of width `w = bias.len()`: reads the
/// GEMM output from `z` and overwrites it with the normalised `xhat`; writes
/// `1 / sqrt(var + eps)` per row into `rstd` and the activation into `act`.
#[inline]
pub(crate) fn bias_ln_relu<T: Real>(
    z: &mut [T],
    rstd: &mut [T],
    act: &mut [T],
    layer: NormedBias<'_, T>,
) {
    let NormedBias {
        bias,
        scale,
        shift,
        eps,
    } = layer;
    let w = bias.len();
    let (scale, shift) = (&scale[..w], &shift[..w]);
    let inv_w = T::one() / T::of(w as f64);
    let zero = T::zero();
    for ((zr, ar), rs) in z
        .chunks_exact_mut(w)
        .zip(act.chunks_exact_mut(w))
        .zip(rstd.iter_mut())
    {
        let mean = add_bias_sum(zr, bias) * inv_w;
        let var = centered_sq_sum(zr, mean) * inv_w;
        let r = T::one() / (var + eps).sqrt();
        *rs = r;
        for (((d, a), &g), &s) in zr.iter_mut().zip(ar.iter_mut()).zip(scale).zip(shift) {
            let xh = (*d - mean) * r;
            *d = xh;
            let y = xh * g + s;
            *a = if y > zero { y } else { zero };
        }
    }
}

/// `x += bias`, then `sum(x)` of the result with [`LANES`] independent
/// accumulators, in one pass (the bias is added while the row is in
/// registers).
#[inline]
pub(crate) fn add_bias_sum<T: Real>(x: &mut [T], bias: &[T]) -> T {
    let bias = &bias[..x.len()];
    if let (Some(b), true) = (as_f32(bias), simd::BUILT) {
        let x = as_f32_mut(x).expect("T is f32");
        return T::of_f32(simd::add_bias_sum(x, b));
    }
    portable_add_bias_sum(x, bias)
}

/// [`add_bias_sum`] in portable loops.
#[inline]
pub(crate) fn portable_add_bias_sum<T: Real>(x: &mut [T], bias: &[T]) -> T {
    let bias = &bias[..x.len()];
    let mut acc = [T::zero(); LANES];
    let mut xc = x.chunks_exact_mut(LANES);
    let mut bc = bias.chunks_exact(LANES);
    for (c, b) in (&mut xc).zip(&mut bc) {
        for j in 0..LANES {
            c[j] += b[j];
            acc[j] += c[j];
        }
    }
    let mut tail = T::zero();
    for (v, &b) in xc.into_remainder().iter_mut().zip(bc.remainder()) {
        *v += b;
        tail += *v;
    }
    reduce(acc) + tail
}

/// `sum((x - mean)^2)` with [`LANES`] independent accumulators.
#[inline]
pub(crate) fn centered_sq_sum<T: Real>(x: &[T], mean: T) -> T {
    if let (Some(x), true) = (as_f32(x), simd::BUILT) {
        return T::of_f32(simd::centered_sq_sum(x, mean.f32()));
    }
    portable_centered_sq_sum(x, mean)
}

/// [`centered_sq_sum`] in portable loops.
#[inline]
pub(crate) fn portable_centered_sq_sum<T: Real>(x: &[T], mean: T) -> T {
    let mut acc = [T::zero(); LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            let d = v - mean;
            *a += d * d;
        }
    }
    let mut tail = T::zero();
    for &v in rest {
        let d = v - mean;
        tail += d * d;
    }
    reduce(acc) + tail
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

/// The row sums of the LayerNorm forward in f32 AVX2 instructions, lane for
/// lane the portable loops' arithmetic (separate multiply and add, as Rust
/// compiles `a += d * d`, and [`reduce`]'s pairwise order), so both give the
/// same bits (tested). Written out because the compiler vectorised the
/// portable variance loop two lanes wide.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod simd {
    use std::arch::x86_64::*;

    use super::LANES;

    /// The vector loops exist in this build.
    pub(super) const BUILT: bool = true;

    /// `lo + hi` summed as [`super::reduce`] sums 16 lanes.
    #[inline(always)]
    pub(crate) fn reduce(lo: __m256, hi: __m256) -> f32 {
        // SAFETY: AVX2 is enabled for this build (the module's cfg).
        unsafe {
            let v8 = _mm256_add_ps(lo, hi);
            let v4 = _mm_add_ps(_mm256_castps256_ps128(v8), _mm256_extractf128_ps::<1>(v8));
            let v2 = _mm_add_ps(v4, _mm_movehl_ps(v4, v4));
            _mm_cvtss_f32(_mm_add_ss(v2, _mm_shuffle_ps::<1>(v2, v2)))
        }
    }

    /// `super::add_bias_sum` in f32.
    pub(super) fn add_bias_sum(x: &mut [f32], bias: &[f32]) -> f32 {
        let n = x.len();
        let bias = &bias[..n];
        let body = n - n % LANES;
        // SAFETY: AVX2 is enabled for this build; every access below lies
        // in `x[..body]` and `bias[..body]`.
        let (lo, hi) = unsafe {
            let (mut lo, mut hi) = (_mm256_setzero_ps(), _mm256_setzero_ps());
            for j in (0..body).step_by(LANES) {
                let p = x.as_mut_ptr().add(j);
                let b = bias.as_ptr().add(j);
                let c0 = _mm256_add_ps(_mm256_loadu_ps(p), _mm256_loadu_ps(b));
                let c1 = _mm256_add_ps(_mm256_loadu_ps(p.add(8)), _mm256_loadu_ps(b.add(8)));
                _mm256_storeu_ps(p, c0);
                _mm256_storeu_ps(p.add(8), c1);
                lo = _mm256_add_ps(lo, c0);
                hi = _mm256_add_ps(hi, c1);
            }
            (lo, hi)
        };
        let mut tail = 0.0f32;
        for (v, &b) in x[body..].iter_mut().zip(&bias[body..]) {
            *v += b;
            tail += *v;
        }
        reduce(lo, hi) + tail
    }

    /// `super::centered_sq_sum` in f32.
    pub(super) fn centered_sq_sum(x: &[f32], mean: f32) -> f32 {
        let body = x.len() - x.len() % LANES;
        // SAFETY: AVX2 is enabled for this build; every load lies in
        // `x[..body]`.
        let (lo, hi) = unsafe {
            let m = _mm256_set1_ps(mean);
            let (mut lo, mut hi) = (_mm256_setzero_ps(), _mm256_setzero_ps());
            for j in (0..body).step_by(LANES) {
                let p = x.as_ptr().add(j);
                let d0 = _mm256_sub_ps(_mm256_loadu_ps(p), m);
                let d1 = _mm256_sub_ps(_mm256_loadu_ps(p.add(8)), m);
                lo = _mm256_add_ps(lo, _mm256_mul_ps(d0, d0));
                hi = _mm256_add_ps(hi, _mm256_mul_ps(d1, d1));
            }
            (lo, hi)
        };
        let mut tail = 0.0f32;
        for &v in &x[body..] {
            let d = v - mean;
            tail += d * d;
        }
        reduce(lo, hi) + tail
    }
}

/// The 16 lanes of two AVX2 vectors summed in [`reduce`]'s pairwise order.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
pub(crate) use simd::reduce as simd_reduce;

/// Builds without AVX2 run the portable loops only.
#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
mod simd {
    pub(super) const BUILT: bool = false;
    pub(super) fn add_bias_sum(_: &mut [f32], _: &[f32]) -> f32 {
        unreachable!("no vector loops in this build")
    }
    pub(super) fn centered_sq_sum(_: &[f32], _: f32) -> f32 {
        unreachable!("no vector loops in this build")
    }
}

/// In place `g <- relu'(act) * g * scale`, returning `(sum(g), sum(g * xhat))`
/// of the result, with [`LANES`] independent accumulators each.
#[inline]
fn dxhat_sums<T: Real>(g: &mut [T], act: &[T], xhat: &[T], scale: &[T]) -> (T, T) {
    let n = g.len();
    let (act, xhat, scale) = (&act[..n], &xhat[..n], &scale[..n]);
    let zero = T::zero();
    let (mut s1, mut s2) = ([zero; LANES], [zero; LANES]);
    let mut gc = g.chunks_exact_mut(LANES);
    let mut ac = act.chunks_exact(LANES);
    let mut xc = xhat.chunks_exact(LANES);
    let mut sc = scale.chunks_exact(LANES);
    for (((g, a), x), s) in (&mut gc).zip(&mut ac).zip(&mut xc).zip(&mut sc) {
        for j in 0..LANES {
            let d = if a[j] > zero { g[j] * s[j] } else { zero };
            g[j] = d;
            s1[j] += d;
            s2[j] += d * x[j];
        }
    }
    let (mut t1, mut t2) = (zero, zero);
    for (((g, &a), &x), &s) in gc
        .into_remainder()
        .iter_mut()
        .zip(ac.remainder())
        .zip(xc.remainder())
        .zip(sc.remainder())
    {
        let d = if a > zero { *g * s } else { zero };
        *g = d;
        t1 += d;
        t2 += d * x;
    }
    (reduce(s1) + t1, reduce(s2) + t2)
}

/// [`dxhat_sums`] and, in the same pass, the LayerNorm parameters'
/// gradients of the row: `dscale += relu'(act) g xhat`, `dshift +=
/// relu'(act) g` (each column's sum over rows in row order, as two separate
/// passes would add them).
#[inline]
fn dxhat_sums_and_params<T: Real>(
    g: &mut [T],
    act: &[T],
    xhat: &[T],
    scale: &[T],
    dscale: &mut [T],
    dshift: &mut [T],
) -> (T, T) {
    let n = g.len();
    let (act, xhat, scale) = (&act[..n], &xhat[..n], &scale[..n]);
    let (dscale, dshift) = (&mut dscale[..n], &mut dshift[..n]);
    let zero = T::zero();
    let (mut s1, mut s2) = ([zero; LANES], [zero; LANES]);
    let mut gc = g.chunks_exact_mut(LANES);
    let mut ac = act.chunks_exact(LANES);
    let mut xc = xhat.chunks_exact(LANES);
    let mut sc = scale.chunks_exact(LANES);
    let mut dsc = dscale.chunks_exact_mut(LANES);
    let mut dtc = dshift.chunks_exact_mut(LANES);
    for (((((g, a), x), s), ds), dt) in (&mut gc)
        .zip(&mut ac)
        .zip(&mut xc)
        .zip(&mut sc)
        .zip(&mut dsc)
        .zip(&mut dtc)
    {
        for j in 0..LANES {
            let on = a[j] > zero;
            let dy = if on { g[j] } else { zero };
            ds[j] += dy * x[j];
            dt[j] += dy;
            let d = if on { g[j] * s[j] } else { zero };
            g[j] = d;
            s1[j] += d;
            s2[j] += d * x[j];
        }
    }
    let (mut t1, mut t2) = (zero, zero);
    for (((((g, &a), &x), &s), ds), dt) in gc
        .into_remainder()
        .iter_mut()
        .zip(ac.remainder())
        .zip(xc.remainder())
        .zip(sc.remainder())
        .zip(dsc.into_remainder())
        .zip(dtc.into_remainder())
    {
        let on = a > zero;
        let dy = if on { *g } else { zero };
        *ds += dy * x;
        *dt += dy;
        let d = if on { *g * s } else { zero };
        *g = d;
        t1 += d;
        t2 += d * x;
    }
    (reduce(s1) + t1, reduce(s2) + t2)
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
    for (((gr, ar), xr), &r) in g
        .chunks_exact_mut(w)
        .zip(act.chunks_exact(w))
        .zip(xhat.chunks_exact(w))
        .zip(rstd)
    {
        // dy = g * relu'(y) (parameter gradients); dxhat = dy * scale.
        let (s1, s2) = match dparams.as_mut() {
            Some((dscale, dshift)) => dxhat_sums_and_params(gr, ar, xr, scale, dscale, dshift),
            None => dxhat_sums(gr, ar, xr, scale),
        };
        let (m1, m2) = (s1 * inv_w, s2 * inv_w);
        for (d, &xh) in gr.iter_mut().zip(xr) {
            *d = r * (*d - m1 - xh * m2);
        }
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

/// BroNet's block end: bias and LayerNorm without activation, plus the
/// residual stream. Reads the GEMM output from `z` and overwrites it with
/// the normalised `xhat`; writes `1 / sqrt(var + eps)` per row into `rstd`
/// and `xhat * scale + shift + skip` into `out`.
#[inline]
pub(crate) fn bias_ln_add<T: Real>(
    z: &mut [T],
    rstd: &mut [T],
    out: &mut [T],
    layer: NormedBias<'_, T>,
    skip: &[T],
) {
    let NormedBias {
        bias,
        scale,
        shift,
        eps,
    } = layer;
    let w = bias.len();
    let (scale, shift) = (&scale[..w], &shift[..w]);
    let inv_w = T::one() / T::of(w as f64);
    for (((zr, or), sr), rs) in z
        .chunks_exact_mut(w)
        .zip(out.chunks_exact_mut(w))
        .zip(skip.chunks_exact(w))
        .zip(rstd.iter_mut())
    {
        let mean = add_bias_sum(zr, bias) * inv_w;
        let var = centered_sq_sum(zr, mean) * inv_w;
        let r = T::one() / (var + eps).sqrt();
        *rs = r;
        for ((((d, o), &k), &g), &s) in zr
            .iter_mut()
            .zip(or.iter_mut())
            .zip(sr)
            .zip(scale)
            .zip(shift)
        {
            let xh = (*d - mean) * r;
            *d = xh;
            *o = xh * g + s + k;
        }
    }
}

/// LayerNorm backward (no activation) in place over rows of width
/// `w = scale.len()`: `g` holds dL/d(LN output) on entry and dL/d(pre-norm)
/// on exit. When `dparams` is given, adds dL/d(scale) and dL/d(shift).
#[inline]
pub(crate) fn ln_backward<T: Real>(
    g: &mut [T],
    xhat: &[T],
    rstd: &[T],
    scale: &[T],
    mut dparams: Option<(&mut [T], &mut [T])>,
) {
    let w = scale.len();
    let inv_w = T::one() / T::of(w as f64);
    for ((gr, xr), &r) in g.chunks_exact_mut(w).zip(xhat.chunks_exact(w)).zip(rstd) {
        if let Some((dscale, dshift)) = dparams.as_mut() {
            let (dscale, dshift) = (&mut dscale[..w], &mut dshift[..w]);
            for (((&d, &xh), ds), dt) in gr
                .iter()
                .zip(xr)
                .zip(dscale.iter_mut())
                .zip(dshift.iter_mut())
            {
                *ds += d * xh;
                *dt += d;
            }
        }
        let (mut s1, mut s2) = ([T::zero(); LANES], [T::zero(); LANES]);
        let mut gc = gr.chunks_exact_mut(LANES);
        let mut xc = xr.chunks_exact(LANES);
        let mut sc = scale.chunks_exact(LANES);
        for ((g, x), s) in (&mut gc).zip(&mut xc).zip(&mut sc) {
            for j in 0..LANES {
                let d = g[j] * s[j];
                g[j] = d;
                s1[j] += d;
                s2[j] += d * x[j];
            }
        }
        let (mut t1, mut t2) = (T::zero(), T::zero());
        for ((g, &x), &s) in gc
            .into_remainder()
            .iter_mut()
            .zip(xc.remainder())
            .zip(sc.remainder())
        {
            let d = *g * s;
            *g = d;
            t1 += d;
            t2 += d * x;
        }
        let (m1, m2) = ((reduce(s1) + t1) * inv_w, (reduce(s2) + t2) * inv_w);
        for (d, &xh) in gr.iter_mut().zip(xr) {
            *d = r * (*d - m1 - xh * m2);
        }
    }
}

#[cfg(test)]
mod tests {
    //! The fused loops against the unfused passes they replaced, bit for bit.
    use super::*;

    /// The separate pass `add_bias_sum` fuses with the bias: `sum(x)` with
    /// [`LANES`] independent accumulators.
    fn sum(x: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let chunks = x.chunks_exact(LANES);
        let rest = chunks.remainder();
        for c in chunks {
            for (a, &v) in acc.iter_mut().zip(c) {
                *a += v;
            }
        }
        reduce(acc) + rest.iter().fold(0.0, |t, &v| t + v)
    }

    #[test]
    fn vector_row_sums_equal_the_portable_loops_bit_for_bit() {
        // Many rows of values of mixed magnitude, so that a different
        // rounding (a fused multiply-add, another summation order) shows.
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let u = (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
            u * [1.0, 3.7, 0.01, 250.0][(s & 3) as usize]
        };
        for w in [1, 7, 15, 16, 17, 23, 64, 256, 300] {
            for _ in 0..64 {
                let x: Vec<f32> = (0..w).map(|_| next()).collect();
                let bias: Vec<f32> = (0..w).map(|_| next()).collect();
                let (mut a, mut b) = (x.clone(), x.clone());
                let sa = add_bias_sum(&mut a, &bias);
                let sb = portable_add_bias_sum(&mut b, &bias);
                assert_eq!(sa.to_bits(), sb.to_bits(), "add_bias_sum, width {w}");
                assert_eq!(a, b, "x + bias, width {w}");
                let mean = sa / w as f32;
                assert_eq!(
                    centered_sq_sum(&a, mean).to_bits(),
                    portable_centered_sq_sum(&a, mean).to_bits(),
                    "centered_sq_sum, width {w}"
                );
            }
        }
    }

    /// Bias, LayerNorm and ReLU as three passes (bias, mean, the rest).
    fn bias_ln_relu_unfused(
        z: &mut [f32],
        rstd: &mut [f32],
        act: &mut [f32],
        l: NormedBias<'_, f32>,
    ) {
        let w = l.bias.len();
        let inv_w = 1.0 / w as f32;
        for ((zr, ar), rs) in z.chunks_exact_mut(w).zip(act.chunks_exact_mut(w)).zip(rstd) {
            for (d, &b) in zr.iter_mut().zip(l.bias) {
                *d += b;
            }
            let mean = sum(zr) * inv_w;
            let var = centered_sq_sum(zr, mean) * inv_w;
            let r = 1.0 / (var + l.eps).sqrt();
            *rs = r;
            for (((d, a), &g), &s) in zr.iter_mut().zip(ar.iter_mut()).zip(l.scale).zip(l.shift) {
                let xh = (*d - mean) * r;
                *d = xh;
                *a = (xh * g + s).max(0.0);
            }
        }
    }

    /// LayerNorm and ReLU backward with the parameter gradients as a pass
    /// of their own before the input gradient's.
    fn ln_relu_backward_unfused(
        g: &mut [f32],
        act: &[f32],
        xhat: &[f32],
        rstd: &[f32],
        scale: &[f32],
        (dscale, dshift): (&mut [f32], &mut [f32]),
    ) {
        let w = scale.len();
        let inv_w = 1.0 / w as f32;
        for (((gr, ar), xr), &r) in g
            .chunks_exact_mut(w)
            .zip(act.chunks_exact(w))
            .zip(xhat.chunks_exact(w))
            .zip(rstd)
        {
            for ((((&d, &a), &xh), ds), dt) in gr
                .iter()
                .zip(ar)
                .zip(xr)
                .zip(dscale.iter_mut())
                .zip(dshift.iter_mut())
            {
                let dy = if a > 0.0 { d } else { 0.0 };
                *ds += dy * xh;
                *dt += dy;
            }
            let (s1, s2) = dxhat_sums(gr, ar, xr, scale);
            let (m1, m2) = (s1 * inv_w, s2 * inv_w);
            for (d, &xh) in gr.iter_mut().zip(xr) {
                *d = r * (*d - m1 - xh * m2);
            }
        }
    }

    /// Deterministic values in [-1, 1) with exact zeros and both signs.
    fn values(n: usize, seed: usize) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let k = (i * 2654435761 + seed * 40503) % 1000;
                if k.is_multiple_of(13) {
                    0.0
                } else {
                    k as f32 / 500.0 - 1.0
                }
            })
            .collect()
    }

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn fused_bias_ln_relu_equals_the_three_passes_bit_for_bit() {
        for (w, rows) in [(256, 7), (37, 5), (5, 3), (16, 2)] {
            let (bias, scale, shift) = (values(w, 1), values(w, 2), values(w, 3));
            let layer = NormedBias {
                bias: &bias,
                scale: &scale,
                shift: &shift,
                eps: 1e-6,
            };
            let z0 = values(rows * w, 4);
            let (mut z, mut rstd, mut act) = (z0.clone(), vec![0.0; rows], vec![0.0; rows * w]);
            bias_ln_relu(&mut z, &mut rstd, &mut act, layer);
            let (mut zr, mut rr, mut ar) = (z0, vec![0.0; rows], vec![0.0; rows * w]);
            bias_ln_relu_unfused(&mut zr, &mut rr, &mut ar, layer);
            assert_eq!(
                (bits(&z), bits(&rstd), bits(&act)),
                (bits(&zr), bits(&rr), bits(&ar)),
                "width {w}"
            );
        }
    }

    #[test]
    fn fused_ln_relu_backward_equals_the_two_passes_bit_for_bit() {
        for (w, rows) in [(256, 7), (37, 5), (5, 3), (16, 2)] {
            let (act, xhat, scale) = (values(rows * w, 5), values(rows * w, 6), values(w, 7));
            let rstd = values(rows, 8);
            let g0 = values(rows * w, 9);
            let (ds0, dt0) = (values(w, 10), values(w, 11));
            let (mut g, mut ds, mut dt) = (g0.clone(), ds0.clone(), dt0.clone());
            ln_relu_backward(&mut g, &act, &xhat, &rstd, &scale, Some((&mut ds, &mut dt)));
            let (mut gr, mut dsr, mut dtr) = (g0.clone(), ds0, dt0);
            ln_relu_backward_unfused(&mut gr, &act, &xhat, &rstd, &scale, (&mut dsr, &mut dtr));
            assert_eq!(
                (bits(&g), bits(&ds), bits(&dt)),
                (bits(&gr), bits(&dsr), bits(&dtr)),
                "width {w}"
            );
            // Without the parameters: the input gradient alone, unchanged.
            let mut g2 = g0;
            ln_relu_backward(&mut g2, &act, &xhat, &rstd, &scale, None);
            assert_eq!(bits(&g2), bits(&gr), "width {w}, no parameters");
        }
    }
}
