//! The LayerNorm loops of the dense passes: the forward's bias, norm and
//! activation (`bias_ln_relu`, BroNet's `bias_ln_add`) and the VJP back
//! through them (`ln_relu_backward`, `ln_backward`), row by row while each
//! row is in L1, each fused loop tested bit for bit against the separate
//! passes it replaced.

use dac_core::Real;

use super::kernels::{LANES, as_f32, as_f32_mut, reduce};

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
    let w = layer.bias.len();
    let (scale, shift) = (&layer.scale[..w], &layer.shift[..w]);
    let zero = T::zero();
    for ((zr, ar), rs) in z
        .chunks_exact_mut(w)
        .zip(act.chunks_exact_mut(w))
        .zip(rstd.iter_mut())
    {
        let (mean, r) = biased_row_stats(zr, layer);
        *rs = r;
        for (((d, a), &g), &s) in zr.iter_mut().zip(ar.iter_mut()).zip(scale).zip(shift) {
            let xh = (*d - mean) * r;
            *d = xh;
            let y = xh * g + s;
            *a = if y > zero { y } else { zero };
        }
    }
}

/// Adds the layer's bias to the row `z` (of its width) and returns the
/// biased row's mean and `1 / sqrt(var + eps)`: the two row sums both
/// LayerNorm forwards start with.
#[inline(always)]
fn biased_row_stats<T: Real>(z: &mut [T], layer: NormedBias<'_, T>) -> (T, T) {
    let inv_w = T::one() / T::of(layer.bias.len() as f64);
    let mean = add_bias_sum(z, layer.bias) * inv_w;
    let var = centered_sq_sum(z, mean) * inv_w;
    (mean, T::one() / (var + layer.eps).sqrt())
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
    let w = layer.bias.len();
    let (scale, shift) = (&layer.scale[..w], &layer.shift[..w]);
    for (((zr, or), sr), rs) in z
        .chunks_exact_mut(w)
        .zip(out.chunks_exact_mut(w))
        .zip(skip.chunks_exact(w))
        .zip(rstd.iter_mut())
    {
        let (mean, r) = biased_row_stats(zr, layer);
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
        norm_input_grad(gr, xr, r, m1, m2);
    }
}

/// The LayerNorm VJP's last step on one row, both VJPs' own:
/// `dxhat <- rstd * (dxhat - mean(dxhat) - xhat * mean(dxhat * xhat))`,
/// given the two means `m1` and `m2`.
#[inline(always)]
fn norm_input_grad<T: Real>(g: &mut [T], xhat: &[T], r: T, m1: T, m2: T) {
    for (d, &xh) in g.iter_mut().zip(xhat) {
        *d = r * (*d - m1 - xh * m2);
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
        norm_input_grad(gr, xr, r, s1 * inv_w, s2 * inv_w);
    }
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
    use crate::faer::kernels::simd_reduce as reduce;

    /// The vector loops exist in this build.
    pub(super) const BUILT: bool = true;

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

#[cfg(test)]
mod tests;
