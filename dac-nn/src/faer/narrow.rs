//! The products of a one-output layer (the critic's scalar head), where
//! faer's general GEMM runs at a fifth to a third of its large-shape rate
//! (docs/performance.md, "The floor"):
//!
//! * [`dot_rows`]: the forward product `c = a w`, a dot product per row;
//! * [`weighted_row_sum`]: the weight gradient `g = x^T du`, a sum of rows.
//!
//! (Its input gradient, an outer product, is faster through faer's GEMM.)
//!
//! Each output element is one fixed sequence of multiply-adds whatever the
//! blocking, so results do not depend on how rows are split among threads.
//! In f32 on x86-64 with AVX2 and FMA (the workspace's build) both
//! reductions are written with the vector instructions themselves
//! (`simd`), since the compiler does not keep their partial sums in
//! registers; in f64, and in other builds, portable loops compute the same
//! sequence, so where both exist they give the same bits (tested).

use dac_core::Real;

use super::kernels::{self, LANES, reduce};

/// Rows [`dot_rows`] computes at once.
const ROWS: usize = 6;

/// Output columns [`weighted_row_sum`] keeps in registers over all rows.
const SPAN: usize = 64;

/// `a * b + c`, with one rounding where the build has FMA (the vector
/// loops exist only then).
#[inline(always)]
fn mul_add<T: Real>(a: T, b: T, c: T) -> T {
    if cfg!(target_feature = "fma") {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// The same slice as `f32`, when `T` is `f32` and the vector loops exist.
#[inline(always)]
fn simd_f32<T: Real>(s: &[T]) -> Option<&[f32]> {
    kernels::as_f32(s).filter(|_| simd::BUILT)
}

/// [`simd_f32`], mutably.
#[inline(always)]
fn simd_f32_mut<T: Real>(s: &mut [T]) -> Option<&mut [f32]> {
    kernels::as_f32_mut(s).filter(|_| simd::BUILT)
}

/// `c[i] = a[i, :] . w` for row-major `a` `[rows, w.len()]`: a one-output
/// layer's forward product; each dot product is [`LANES`] interleaved
/// partial sums, added pairwise, then the leftover columns in order.
pub(crate) fn dot_rows<T: Real>(c: &mut [T], a: &[T], w: &[T]) {
    let inner = w.len();
    assert_eq!(a.len(), c.len() * inner, "dot_rows: a");
    if let (Some(a), Some(w)) = (simd_f32(a), simd_f32(w)) {
        return simd::dot_rows(simd_f32_mut(c).expect("f32"), a, w);
    }
    portable_dot_rows(c, a, w);
}

/// [`dot_rows`] in portable loops.
fn portable_dot_rows<T: Real>(c: &mut [T], a: &[T], w: &[T]) {
    let inner = w.len();
    if inner == 0 {
        c.fill(T::zero());
        return;
    }
    let body = inner - inner % LANES;
    for (ci, row) in c.iter_mut().zip(a.chunks_exact(inner)) {
        let mut acc = [T::zero(); LANES];
        for (xs, ws) in row[..body]
            .chunks_exact(LANES)
            .zip(w[..body].chunks_exact(LANES))
        {
            for ((s, &x), &v) in acc.iter_mut().zip(xs).zip(ws) {
                *s = mul_add(x, v, *s);
            }
        }
        let mut sum = reduce(acc);
        for (&x, &v) in row[body..].iter().zip(&w[body..]) {
            sum = mul_add(x, v, sum);
        }
        *ci = sum;
    }
}

/// `g[j] = sum_i x[i * stride + j] du[i]` (rows summed in order from
/// zero): a block of columns of a one-output layer's weight gradient
/// `x^T du`, `x` starting at the block's first column.
pub(crate) fn weighted_row_sum<T: Real>(g: &mut [T], x: &[T], stride: usize, du: &[T]) {
    let width = g.len();
    assert!(
        width <= stride,
        "weighted_row_sum: width {width} over stride {stride}"
    );
    assert!(
        du.is_empty() || x.len() >= (du.len() - 1) * stride + width,
        "weighted_row_sum: x"
    );
    let mut done = 0;
    if let (Some(x), Some(du)) = (simd_f32(x), simd_f32(du)) {
        done = simd::weighted_row_sum(simd_f32_mut(g).expect("f32"), x, stride, du);
    }
    portable_weighted_row_sum(g, x, stride, du, done);
}

/// Columns `from..` of [`weighted_row_sum`] in portable loops.
fn portable_weighted_row_sum<T: Real>(g: &mut [T], x: &[T], stride: usize, du: &[T], from: usize) {
    let width = g.len();
    let g = &mut g[from..];
    g.fill(T::zero());
    for (i, &d) in du.iter().enumerate() {
        let row = &x[i * stride + from..i * stride + width];
        for (s, &v) in g.iter_mut().zip(row) {
            *s = mul_add(v, d, *s);
        }
    }
}

/// The f32 loops in AVX2 and FMA instructions, computing exactly the
/// portable loops' sums.
#[cfg(all(
    target_arch = "x86_64",
    target_feature = "avx2",
    target_feature = "fma"
))]
mod simd {
    use std::arch::x86_64::*;

    use super::{LANES, ROWS, SPAN};

    /// The vector loops exist in this build.
    pub(super) const BUILT: bool = true;

    /// `dot_rows`, `ROWS` rows at a time.
    pub(super) fn dot_rows(c: &mut [f32], a: &[f32], w: &[f32]) {
        let inner = w.len();
        let rows = c.len();
        let mut i0 = 0;
        while i0 + ROWS <= rows {
            dots::<ROWS>(
                &mut c[i0..i0 + ROWS],
                &a[i0 * inner..(i0 + ROWS) * inner],
                w,
            );
            i0 += ROWS;
        }
        while i0 < rows {
            dots::<1>(&mut c[i0..i0 + 1], &a[i0 * inner..(i0 + 1) * inner], w);
            i0 += 1;
        }
    }

    /// `R` dot products at once: lanes `0..8` and `8..16` of each are two
    /// vectors, reduced in the portable loop's pairwise order.
    #[inline(always)]
    fn dots<const R: usize>(c: &mut [f32], a: &[f32], w: &[f32]) {
        let inner = w.len();
        assert_eq!(a.len(), R * inner);
        let body = inner - inner % LANES;
        // SAFETY: AVX2 and FMA are enabled for this build (the module's cfg).
        let mut acc = [[unsafe { _mm256_setzero_ps() }; 2]; R];
        for j in (0..body).step_by(LANES) {
            // SAFETY: `j + 16 <= body <= inner`, so every load lies inside
            // `w` and row `r` of `a`.
            unsafe {
                let w0 = _mm256_loadu_ps(w.as_ptr().add(j));
                let w1 = _mm256_loadu_ps(w.as_ptr().add(j + 8));
                for (r, acc) in acc.iter_mut().enumerate() {
                    let x = a.as_ptr().add(r * inner + j);
                    acc[0] = _mm256_fmadd_ps(_mm256_loadu_ps(x), w0, acc[0]);
                    acc[1] = _mm256_fmadd_ps(_mm256_loadu_ps(x.add(8)), w1, acc[1]);
                }
            }
        }
        for (r, (acc, ci)) in acc.iter().zip(c).enumerate() {
            let mut sum = super::kernels::simd_reduce(acc[0], acc[1]);
            for (&x, &v) in a[r * inner + body..(r + 1) * inner].iter().zip(&w[body..]) {
                sum = x.mul_add(v, sum);
            }
            *ci = sum;
        }
    }

    /// `weighted_row_sum` for the leading multiple of `SPAN` columns of
    /// `g`, each span in registers over all rows; returns how many columns
    /// it wrote.
    pub(super) fn weighted_row_sum(g: &mut [f32], x: &[f32], stride: usize, du: &[f32]) -> usize {
        let spans = g.len() / SPAN;
        for (s, g) in g.chunks_exact_mut(SPAN).enumerate() {
            // SAFETY: AVX2 and FMA are enabled for this build (the module's cfg).
            let mut acc = [unsafe { _mm256_setzero_ps() }; SPAN / 8];
            for (i, &d) in du.iter().enumerate() {
                let at = i * stride + s * SPAN;
                let row = &x[at..at + SPAN];
                // SAFETY: as above, and `row` holds SPAN floats.
                unsafe {
                    let d = _mm256_set1_ps(d);
                    for (v, acc) in acc.iter_mut().enumerate() {
                        *acc = _mm256_fmadd_ps(_mm256_loadu_ps(row.as_ptr().add(8 * v)), d, *acc);
                    }
                }
            }
            for (v, acc) in acc.iter().enumerate() {
                // SAFETY: `g` holds SPAN floats.
                unsafe { _mm256_storeu_ps(g.as_mut_ptr().add(8 * v), *acc) };
            }
        }
        spans * SPAN
    }
}

/// Stand-ins where the vector loops are not built; never called.
#[cfg(not(all(
    target_arch = "x86_64",
    target_feature = "avx2",
    target_feature = "fma"
)))]
mod simd {
    pub(super) const BUILT: bool = false;

    pub(super) fn dot_rows(_: &mut [f32], _: &[f32], _: &[f32]) {
        unreachable!("no vector loops in this build")
    }

    pub(super) fn weighted_row_sum(_: &mut [f32], _: &[f32], _: usize, _: &[f32]) -> usize {
        unreachable!("no vector loops in this build")
    }
}

#[cfg(test)]
mod tests {
    //! Each kernel against the plain sum it stands for, over shapes that
    //! reach every remainder path; in f32 the vector loops against the
    //! portable ones, bit for bit.
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    fn values_f32(n: usize, seed: u64) -> Vec<f32> {
        values(n, seed).iter().map(|&v| v as f32).collect()
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// In f64 every kernel must match the sum in order to a few ulps.
    fn close(x: f64, y: f64) -> bool {
        (x - y).abs() <= 1e-13 * (1.0 + y.abs())
    }

    #[test]
    fn dot_rows_do_not_depend_on_the_split() {
        // A thread's share of the rows gives the same bits as the whole,
        // whichever rows fall in blocks of ROWS and which alone.
        let (rows, inner) = (19, 40);
        let a = values_f32(rows * inner, 3);
        let w = values_f32(inner, 4);
        let mut whole = vec![0.0f32; rows];
        dot_rows(&mut whole, &a, &w);
        for split in 1..rows {
            let mut part = vec![0.0f32; rows];
            let (c0, c1) = part.split_at_mut(split);
            let (a0, a1) = a.split_at(split * inner);
            dot_rows(c0, a0, &w);
            dot_rows(c1, a1, &w);
            assert_eq!(bits(&whole), bits(&part), "split at row {split}");
        }
    }

    #[test]
    fn the_vector_loops_give_the_portable_loops_bits() {
        if !simd::BUILT {
            return;
        }
        for &(rows, inner) in &[
            (0, 3),
            (4, 0),
            (1, 1),
            (7, 15),
            (13, 16),
            (6, 17),
            (256, 256),
            (5, 300),
        ] {
            let a = values_f32(rows * inner, 7);
            let w = values_f32(inner, 8);
            let mut fast = vec![f32::NAN; rows];
            dot_rows(&mut fast, &a, &w);
            let mut slow = vec![f32::NAN; rows];
            portable_dot_rows(&mut slow, &a, &w);
            assert_eq!(bits(&fast), bits(&slow), "dot_rows {rows}x{inner}");
        }
        for &(rows, stride, width) in &[
            (0, 8, 8),
            (3, 8, 0),
            (9, 37, 37),
            (256, 256, 128),
            (5, 200, 130),
            (3, 64, 1),
        ] {
            let x = values_f32(rows * stride, 9);
            let du = values_f32(rows, 10);
            let mut fast = vec![f32::NAN; width];
            weighted_row_sum(&mut fast, &x, stride, &du);
            let mut slow = vec![f32::NAN; width];
            portable_weighted_row_sum(&mut slow, &x, stride, &du, 0);
            assert_eq!(
                bits(&fast),
                bits(&slow),
                "weighted_row_sum {rows}x{stride} width {width}"
            );
        }
    }

    #[test]
    fn dot_rows_is_the_matrix_vector_product() {
        for &(rows, inner) in &[
            (0, 5),
            (3, 0),
            (1, 1),
            (3, 15),
            (5, 16),
            (7, 17),
            (13, 256),
            (2, 300),
        ] {
            let a = values(rows * inner, 11);
            let w = values(inner, 12);
            let mut c = vec![f64::NAN; rows];
            dot_rows(&mut c, &a, &w);
            for i in 0..rows {
                let want: f64 = (0..inner).map(|k| a[i * inner + k] * w[k]).sum();
                assert!(
                    close(c[i], want),
                    "{rows}x{inner} row {i}: {} vs {want}",
                    c[i]
                );
            }
        }
    }

    #[test]
    fn weighted_row_sum_is_a_block_of_the_weight_gradient() {
        let (rows, stride) = (9, 150);
        let x = values(rows * stride, 13);
        let du = values(rows, 14);
        for (j0, n) in [(0, 150), (5, 70), (149, 1)] {
            let mut g = vec![f64::NAN; n];
            weighted_row_sum(&mut g, &x[j0..], stride, &du[..]);
            for j in 0..n {
                let want: f64 = (0..rows).map(|i| x[i * stride + j0 + j] * du[i]).sum();
                assert!(close(g[j], want), "column {}: {} vs {want}", j0 + j, g[j]);
            }
        }
    }
}
