//! The products of a dense layer (`x W`, `du W^T`, `x^T du`) and which code
//! computes each: faer's GEMM, or a kernel of [`narrow`] at the shapes where
//! faer's GEMM is slow; [`GemmKind`] names the three.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::FaerScalar;
use super::narrow;

/// Whether the passes time their products ([`crate::probe::time_products`]):
/// off unless a benchmark asks, and then one clock read before and after
/// each product.
static TIMING: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Nanoseconds this thread has spent in products while [`TIMING`] was on.
    static PRODUCT_NANOS: Cell<u64> = const { Cell::new(0) };
}

/// Turns the product clock on or off for every backend in the process.
pub(super) fn set_timing(on: bool) {
    TIMING.store(on, Ordering::Relaxed);
}

/// This thread's nanoseconds in products so far.
pub(super) fn product_nanos() -> u64 {
    PRODUCT_NANOS.with(Cell::get)
}

/// Runs the product `f`, adding its time to this thread's clock when on.
#[inline(always)]
fn timed(f: impl FnOnce()) {
    if !TIMING.load(Ordering::Relaxed) {
        f();
        return;
    }
    let start = Instant::now();
    f();
    let ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
    PRODUCT_NANOS.with(|c| c.set(c.get().saturating_add(ns)));
}

#[inline(always)]
fn gemm<T: FaerScalar>(dst: MatMut<'_, T>, beta: Accum, lhs: MatRef<'_, T>, rhs: MatRef<'_, T>) {
    matmul(dst, beta, lhs, rhs, T::one(), Par::Seq);
    // faer's x86 kernels run AVX-512 and may return with the upper vector
    // state dirty; clear it so the element-wise AVX2 code that follows pays
    // no transition penalty (one instruction).
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    // SAFETY: the `avx` target feature is statically enabled.
    unsafe {
        std::arch::x86_64::_mm256_zeroupper()
    };
}

#[inline(always)]
pub(super) fn rm<T>(s: &[T], rows: usize, cols: usize) -> MatRef<'_, T> {
    MatRef::from_row_major_slice(&s[..rows * cols], rows, cols)
}

#[inline(always)]
fn rm_mut<T>(s: &mut [T], rows: usize, cols: usize) -> MatMut<'_, T> {
    MatMut::from_row_major_slice_mut(&mut s[..rows * cols], rows, cols)
}

/// Which product of a dense layer `[rows, fan_in] -> [rows, fan_out]` (row
/// major, as the backend stores them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GemmKind {
    /// `out = x W` (the forward pass).
    Forward,
    /// `dx = du W^T` (the VJP to the layer's input).
    InputGrad,
    /// `dW = x^T du` (the VJP to the weights; the batch is the inner dimension).
    WeightGrad,
}

impl GemmKind {
    /// All three.
    pub const ALL: [GemmKind; 3] = [GemmKind::Forward, GemmKind::InputGrad, GemmKind::WeightGrad];

    /// `x W`, `du W^T` or `x^T du`.
    pub fn name(self) -> &'static str {
        match self {
            GemmKind::Forward => "x W",
            GemmKind::InputGrad => "du W^T",
            GemmKind::WeightGrad => "x^T du",
        }
    }
}

/// Which code computes a layer's products: the backend's choice per shape,
/// or faer's GEMM always (the floor benchmark compares the two).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Route {
    /// The narrow kernels where faer's GEMM is slow at the shape, faer's
    /// GEMM elsewhere: what the passes run.
    Backend,
    /// faer's GEMM at every shape.
    Faer,
}

/// Whether the backend computes the product `kind` of a layer with
/// `fan_out` outputs by a kernel of [`narrow`] rather than faer's GEMM:
/// the forward product and the weight gradient of a one-output layer, where
/// the floor benchmark shows faer at a fifth to a third of its
/// large-shape rate. (Its input gradient, an outer product, is faster
/// through faer's GEMM.)
pub(super) fn narrow_shape(kind: GemmKind, fan_out: usize) -> bool {
    match kind {
        GemmKind::Forward | GemmKind::WeightGrad => fan_out == 1,
        GemmKind::InputGrad => false,
    }
}

/// `out = x W` for row-major `x` `[n, fan_in]` and `W` `[fan_in, fan_out]`:
/// a one-output layer (the critic head) by [`narrow::dot_rows`].
pub(super) fn forward_product<T: FaerScalar>(
    out: &mut [T],
    x: MatRef<'_, T>,
    w: MatRef<'_, T>,
    route: Route,
) {
    let (n, fo) = (x.nrows(), w.ncols());
    timed(|| {
        if route == Route::Backend && narrow_shape(GemmKind::Forward, fo) {
            narrow::dot_rows(out, row_major(x), col(w));
        } else {
            gemm(rm_mut(out, n, fo), Accum::Replace, x, w);
        }
    });
}

/// `dx = du W^T`, the input gradient of the layer of [`forward_product`],
/// by faer's GEMM at every shape ([`narrow_shape`] names none for it).
pub(super) fn input_product<T: FaerScalar>(dx: &mut [T], du: MatRef<'_, T>, w: MatRef<'_, T>) {
    let (n, fi) = (du.nrows(), w.nrows());
    timed(|| gemm(rm_mut(dx, n, fi), Accum::Replace, du, w.transpose()));
}

/// `g = x^T du` into row-major `g` `[x.ncols(), du.ncols()]`, `x` a block
/// of columns of a row-major matrix, `du` row-major: a one-output layer's
/// weight gradient by [`narrow::weighted_row_sum`].
pub(super) fn weight_product<T: FaerScalar>(
    g: &mut [T],
    x: MatRef<'_, T>,
    du: MatRef<'_, T>,
    route: Route,
) {
    let (fi, fo) = (x.ncols(), du.ncols());
    timed(|| {
        if route == Route::Backend && narrow_shape(GemmKind::WeightGrad, fo) {
            let (x, stride) = strided_rows(x);
            narrow::weighted_row_sum(g, x, stride, col(du));
        } else {
            gemm(rm_mut(g, fi, fo), Accum::Replace, x.transpose(), du);
        }
    });
}

/// The elements of a row-major matrix with unit column stride and rows
/// `ncols` apart, as one slice.
fn row_major<'a, T>(m: MatRef<'a, T>) -> &'a [T] {
    assert!(
        m.col_stride() == 1 && (m.nrows() <= 1 || m.row_stride() == m.ncols() as isize),
        "row_major: not a contiguous row-major matrix"
    );
    // SAFETY: the checks above make the matrix's elements one contiguous run.
    unsafe { std::slice::from_raw_parts(m.as_ptr(), m.nrows() * m.ncols()) }
}

/// A matrix with unit column stride as the slice from its first to its
/// last element and its row stride.
fn strided_rows<'a, T>(m: MatRef<'a, T>) -> (&'a [T], usize) {
    let stride = if m.nrows() <= 1 {
        m.ncols()
    } else {
        usize::try_from(m.row_stride()).expect("strided_rows: negative row stride")
    };
    assert!(
        m.col_stride() == 1 && stride >= m.ncols(),
        "strided_rows: columns not adjacent"
    );
    let len = if m.nrows() == 0 {
        0
    } else {
        (m.nrows() - 1) * stride + m.ncols()
    };
    // SAFETY: the matrix's elements all lie in this run, which it spans.
    (
        unsafe { std::slice::from_raw_parts(m.as_ptr(), len) },
        stride,
    )
}

/// The one column of a `[n, 1]` matrix with rows adjacent, as a slice.
fn col<'a, T>(m: MatRef<'a, T>) -> &'a [T] {
    assert!(
        m.ncols() == 1 && (m.nrows() <= 1 || m.row_stride() == 1),
        "col: not a contiguous column"
    );
    // SAFETY: the check above makes the column one contiguous run.
    unsafe { std::slice::from_raw_parts(m.as_ptr(), m.nrows()) }
}

#[cfg(test)]
mod tests {
    use dac_core::Backend;
    use dac_core::nets::Critic;

    use crate::Faer;
    use crate::probe::{product_nanos, time_products};

    /// The product clock runs only while on, on the thread that runs the
    /// products, and counts no more than the pass's whole time.
    #[test]
    fn product_clock_runs_only_while_on() {
        // DAC's critic at cheetah-run sizes (17 observations, 6 actions).
        let spec = Critic::<Faer<f32>>::spec(17, 6, &[256, 256], 2, true);
        let be = Faer::<f32>::new(1);
        let p = be.params_from_host(&spec, &vec![0.01; spec.num_params()]);
        let mut tape = be.new_tape(&spec);
        let x = vec![0.5f32; 256 * spec.input];
        let before = product_nanos();
        be.mlp_forward(&p, &x, 256, &mut tape);
        assert_eq!(product_nanos(), before, "the clock ran while off");
        time_products(true);
        let start = std::time::Instant::now();
        be.mlp_forward(&p, &x, 256, &mut tape);
        let wall = start.elapsed().as_nanos() as u64;
        time_products(false);
        let counted = product_nanos() - before;
        assert!(counted > 0, "the clock did not run while on");
        assert!(
            counted <= wall,
            "{counted} ns of products in a {wall} ns pass"
        );
        let after = product_nanos();
        be.mlp_forward(&p, &x, 256, &mut tape);
        assert_eq!(
            product_nanos(),
            after,
            "the clock ran after it was turned off"
        );
    }
}
