//! The faer backend: [`Faer`] implements [`dac_core::Backend`] on the CPU with faer's GEMMs and
//! hand-derived gradients:
//!
//! * parameters of one [`MlpSpec`] live in one flat vector, member-major
//!   (every member's weights, biases and LayerNorm parameters contiguous), so
//!   Adam, Polyak and zeroing are single loops and ensemble members can be
//!   computed on different threads without sharing cache lines;
//! * a [`FaerTape`] holds every activation and scratch buffer, sized on first
//!   use for a batch size: after warm-up a forward pass, its VJP, Adam and
//!   Polyak allocate nothing;
//! * the members of an ensemble are one call; with `threads >= 2` a pass
//!   runs on the backend's own threads (see `pool`): one member per thread
//!   when the members divide evenly among the threads, otherwise every
//!   member in turn by all threads, each taking whole chunks of the batch's
//!   rows for the row-local steps (the GEMMs `x W` and `du W^T`, bias,
//!   LayerNorm, ReLU) and a share of the reductions over rows (rows of
//!   `x^T du`, bias and LayerNorm columns), with one spinning barrier per
//!   layer of a backward pass. Adam and Polyak split the parameter vector.
//!   Each output element is computed by the same arithmetic in the same
//!   order whatever the split (LayerNorm gradients are summed per fixed row
//!   chunk, then across chunks in order), so results are bitwise identical
//!   for every thread count (`tests/properties.rs`, `tests/determinism.rs`).
//!   Small problems (batch 1 acting) stay on the calling thread. BroNet's
//!   passes are split the same way.

mod bronet;
mod floor;
mod kernels;
mod narrow;
mod pool;

use std::marker::PhantomData;
use std::ops::Range;
use std::sync::Arc;

use dac_core::backend::LAYER_NORM_EPS;
use dac_core::optim::{AdamHyper, adam_update, polyak_update};
use dac_core::{Backend, MlpSpec, Real};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use floor::GemmKind;
use pool::{Pool, ROW_CHUNKS, Team, chunk_rows};

/// Scalars the faer backend computes in (`f32` and `f64`).
pub trait FaerScalar: Real + faer::traits::RealField {}
impl<T: Real + faer::traits::RealField> FaerScalar for T {}

/// Work (multiply-adds over all members) below which a pass stays on the
/// calling thread even when the backend has several.
const PARALLEL_MIN_MACS: usize = 1 << 18;

/// Length from which Adam and Polyak split a parameter vector among the
/// threads.
const PARALLEL_MIN_ELEMENTS: usize = 1 << 15;

/// The faer CPU backend. `T` is `f32` for training, `f64` for gradient checks.
pub struct Faer<T = f32> {
    pool: Pool,
    min_parallel_macs: usize,
    _scalar: PhantomData<fn() -> T>,
}

impl<T: FaerScalar> Faer<T> {
    /// A backend computing on `threads >= 1` threads (the caller plus
    /// `threads - 1` workers it owns). `1` is fully sequential. Panics if
    /// the system refuses a worker thread; [`Faer::try_new`] returns the
    /// error instead.
    pub fn new(threads: usize) -> Self {
        Self::try_new(threads).expect("spawn dac-nn worker")
    }

    /// [`Faer::new`], or the error of a worker thread the system refused
    /// to spawn (no thread is left running then).
    pub fn try_new(threads: usize) -> std::io::Result<Self> {
        assert!(threads >= 1, "Faer::new: threads must be >= 1");
        Ok(Self {
            pool: Pool::try_new(threads)?,
            min_parallel_macs: PARALLEL_MIN_MACS,
            _scalar: PhantomData,
        })
    }

    /// Sets the work (multiply-adds of one pass over all members) from which
    /// ensemble members are spread over the threads; smaller passes run on
    /// the calling thread. `0` parallelises everything (used by the tests).
    pub fn with_min_parallel_macs(mut self, macs: usize) -> Self {
        self.min_parallel_macs = macs;
        self
    }

    /// Number of threads.
    pub fn threads(&self) -> usize {
        self.pool.threads()
    }

    /// How many parallel regions ran on the worker threads so far (a pass
    /// split over members or rows, an Adam or Polyak step split over the
    /// parameters): a test's proof that the parallel path was taken.
    pub fn parallel_passes(&self) -> u64 {
        self.pool.parallel_jobs()
    }
}

impl<T: FaerScalar> Default for Faer<T> {
    /// A single-threaded backend.
    fn default() -> Self {
        Self::new(1)
    }
}

impl<T> std::fmt::Debug for Faer<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Faer")
            .field("threads", &self.pool.threads())
            .field("min_parallel_macs", &self.min_parallel_macs)
            .finish()
    }
}

/// Offsets of one dense layer inside a member's parameter block.
#[derive(Clone, Debug, PartialEq, Eq)]
struct LayerOffsets {
    fan_in: usize,
    fan_out: usize,
    /// `[fan_in, fan_out]` row-major.
    weight: usize,
    bias: usize,
    /// `(scale, shift)` for hidden layers with LayerNorm.
    ln: Option<(usize, usize)>,
}

/// Internal layout: member-major blocks of `per_member` scalars.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Layout {
    spec: MlpSpec,
    per_member: usize,
    layers: Vec<LayerOffsets>,
    max_hidden: usize,
    /// Multiply-adds of one member's forward pass per batch row.
    macs_per_row: usize,
}

impl Layout {
    fn new(spec: &MlpSpec) -> Self {
        if let Err(e) = spec.validate() {
            panic!("{e}");
        }
        let w = spec.widths();
        let mut off = 0;
        let mut layers = Vec::with_capacity(spec.layers());
        for l in 0..spec.layers() {
            let (fan_in, fan_out) = (w[l], w[l + 1]);
            let weight = off;
            off += fan_in * fan_out;
            let bias = off;
            off += fan_out;
            let ln = if spec.layer_norm && l + 1 < spec.layers() {
                let s = off;
                off += 2 * fan_out;
                Some((s, s + fan_out))
            } else {
                None
            };
            layers.push(LayerOffsets {
                fan_in,
                fan_out,
                weight,
                bias,
                ln,
            });
        }
        Self {
            spec: spec.clone(),
            per_member: off,
            layers,
            max_hidden: spec.hidden.iter().copied().max().unwrap_or(0),
            macs_per_row: w.windows(2).map(|p| p[0] * p[1]).sum(),
        }
    }

    fn len(&self) -> usize {
        self.per_member * self.spec.ensemble
    }

    /// For each canonical tensor, per member: (canonical offset, internal
    /// offset, length), in canonical order.
    fn for_each_block(&self, mut f: impl FnMut(usize, usize, usize)) {
        for t in self.spec.tensors() {
            let (layer, kind) = t
                .name
                .strip_prefix("layer")
                .and_then(|s| s.split_once('.'))
                .expect("canonical tensor name");
            let lay = &self.layers[layer.parse::<usize>().expect("layer index")];
            let inner = match kind {
                "weight" => lay.weight,
                "bias" => lay.bias,
                "ln_scale" => lay.ln.expect("ln").0,
                "ln_shift" => lay.ln.expect("ln").1,
                other => panic!("unknown canonical tensor kind {other}"),
            };
            let len = t.len() / self.spec.ensemble;
            for e in 0..self.spec.ensemble {
                f(t.offset + e * len, e * self.per_member + inner, len);
            }
        }
    }
}

/// Parameters (or gradients, or Adam moments) of one [`MlpSpec`]: one flat
/// vector, member-major.
#[derive(Clone, Debug, PartialEq)]
pub struct FaerParams<T> {
    layout: Arc<Layout>,
    data: Vec<T>,
}

impl<T> FaerParams<T> {
    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.layout.spec
    }
    /// Every scalar, in the backend's internal (member-major) order.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }
}

/// Activations of one forward pass plus backward scratch.
#[derive(Debug)]
pub struct FaerTape<T> {
    layout: Arc<Layout>,
    /// Batch size the buffers are sized for (0 before the first forward).
    batch: usize,
    /// Copy of the last forward's input `[batch, input]`.
    input: Vec<T>,
    /// Output `[ensemble, batch, output]`.
    output: Vec<T>,
    /// A raw view of `output` (see [`MemberTape::views`]).
    output_view: RowBuf<T>,
    members: Vec<MemberTape<T>>,
}

#[derive(Debug, Default)]
struct MemberTape<T> {
    /// Per hidden layer: post-ReLU activation `[batch, width]`.
    act: Vec<Vec<T>>,
    /// Per hidden layer with LayerNorm: normalised pre-activation.
    xhat: Vec<Vec<T>>,
    /// Per hidden layer with LayerNorm: `1 / sqrt(var + eps)` per row.
    rstd: Vec<Vec<T>>,
    /// Backward ping-pong buffers `[batch, max_hidden]`.
    ga: Vec<T>,
    gb: Vec<T>,
    /// BroNet only: the skip's share of the gradient at a residual add.
    gc: Vec<T>,
    /// This member's input gradient (members `1..`; member 0 writes straight
    /// into the caller's buffer).
    gin: Vec<T>,
    /// Per hidden layer with LayerNorm: the scale and shift gradients of
    /// each row chunk, `[ROW_CHUNKS, 2, width]`, summed across chunks in
    /// order (so every thread count adds in the same order).
    ln_part: Vec<Vec<T>>,
    /// Raw views of the buffers above for passes the threads share, taken
    /// when the buffers were last sized (they do not move until then).
    views: MemberViews<T>,
}

/// One member's pass as its layers see it: the layout, this member's
/// parameters, the pass's input `[batch, input]` and its tape views.
struct MemberPass<'a, T> {
    lay: &'a Layout,
    p: &'a [T],
    input: &'a [T],
    batch: usize,
    mv: &'a MemberViews<T>,
}

impl<'a, T> MemberPass<'a, T> {
    /// Member `e`'s pass: its block of the ensemble's parameters `params`
    /// and its buffers of the tape's `members`.
    fn of(
        lay: &'a Layout,
        params: &'a [T],
        input: &'a [T],
        batch: usize,
        members: &'a [MemberTape<T>],
        e: usize,
    ) -> Self {
        Self {
            lay,
            p: &params[e * lay.per_member..(e + 1) * lay.per_member],
            input,
            batch,
            mv: &members[e].views,
        }
    }
}

impl<T> Clone for MemberPass<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for MemberPass<'_, T> {}

/// What a layer's VJP reads: its input `x` `[batch, fan_in]` and the
/// gradient `du` at its pre-activation `[batch, fan_out]`, both complete.
struct Vjp<'a, T> {
    x: &'a [T],
    du: &'a [T],
    batch: usize,
}

/// Raw views of one member's tape buffers (see [`RowBuf`]).
#[derive(Debug)]
struct MemberViews<T> {
    act: Vec<RowBuf<T>>,
    xhat: Vec<RowBuf<T>>,
    rstd: Vec<RowBuf<T>>,
    ln_part: Vec<RowBuf<T>>,
    ga: RowBuf<T>,
    gb: RowBuf<T>,
    gc: RowBuf<T>,
    gin: RowBuf<T>,
}

impl<T> Default for MemberViews<T> {
    fn default() -> Self {
        Self {
            act: Vec::new(),
            xhat: Vec::new(),
            rstd: Vec::new(),
            ln_part: Vec::new(),
            ga: RowBuf::EMPTY,
            gb: RowBuf::EMPTY,
            gc: RowBuf::EMPTY,
            gin: RowBuf::EMPTY,
        }
    }
}

/// Points `views` at `bufs`, reusing its storage.
fn refill<T>(views: &mut Vec<RowBuf<T>>, bufs: &mut [Vec<T>]) {
    views.clear();
    views.extend(bufs.iter_mut().map(|b| RowBuf::of(b)));
}

/// A `[rows, width]` row-major buffer that the threads of one pass share:
/// each writes only its own rows, and reads all rows only after a barrier
/// that follows the last write.
struct RowBuf<T> {
    ptr: *mut T,
    len: usize,
}

impl<T> Clone for RowBuf<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for RowBuf<T> {}
// SAFETY: see the type's contract; the passes keep it.
unsafe impl<T: Send> Sync for RowBuf<T> {}
unsafe impl<T: Send> Send for RowBuf<T> {}
impl<T> std::fmt::Debug for RowBuf<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RowBuf({})", self.len)
    }
}

impl<T> RowBuf<T> {
    const EMPTY: Self = Self {
        ptr: std::ptr::NonNull::dangling().as_ptr(),
        len: 0,
    };

    /// Elements `start..start + len` as a buffer of their own.
    #[inline(always)]
    fn sub(self, start: usize, len: usize) -> Self {
        assert!(start + len <= self.len, "RowBuf sub");
        // SAFETY: in bounds of the same allocation.
        Self {
            ptr: unsafe { self.ptr.add(start) },
            len,
        }
    }

    fn of(v: &mut [T]) -> Self {
        Self {
            ptr: v.as_mut_ptr(),
            len: v.len(),
        }
    }

    /// Elements `r`.
    ///
    /// # Safety
    /// No thread writes them while the slice lives.
    #[inline(always)]
    unsafe fn range<'a>(self, r: Range<usize>) -> &'a [T] {
        assert!(r.start <= r.end && r.end <= self.len, "RowBuf range");
        unsafe { std::slice::from_raw_parts(self.ptr.add(r.start), r.end - r.start) }
    }

    /// Elements `r`, mutably.
    ///
    /// # Safety
    /// No other thread touches them while the slice lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    unsafe fn range_mut<'a>(self, r: Range<usize>) -> &'a mut [T] {
        assert!(r.start <= r.end && r.end <= self.len, "RowBuf range");
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r.start), r.end - r.start) }
    }

    /// Rows `r` of width `w`.
    ///
    /// # Safety
    /// As [`Self::range`].
    #[inline(always)]
    unsafe fn rows<'a>(self, w: usize, r: Range<usize>) -> &'a [T] {
        unsafe { self.range(r.start * w..r.end * w) }
    }

    /// Rows `r` of width `w`, mutably.
    ///
    /// # Safety
    /// As [`Self::range_mut`].
    #[inline(always)]
    unsafe fn rows_mut<'a>(self, w: usize, r: Range<usize>) -> &'a mut [T] {
        unsafe { self.range_mut(r.start * w..r.end * w) }
    }
}

impl<T: FaerScalar> FaerTape<T> {
    fn ensure(&mut self, batch: usize) {
        if self.batch == batch {
            return;
        }
        let lay = &*self.layout;
        let spec = &lay.spec;
        let z = T::zero();
        self.input.resize(batch * spec.input, z);
        self.output.resize(spec.ensemble * batch * spec.output, z);
        let hidden = &spec.hidden;
        for (e, m) in self.members.iter_mut().enumerate() {
            m.act.resize_with(hidden.len(), Vec::new);
            let nln = if spec.layer_norm { hidden.len() } else { 0 };
            m.xhat.resize_with(nln, Vec::new);
            m.rstd.resize_with(nln, Vec::new);
            for (l, &h) in hidden.iter().enumerate() {
                m.act[l].resize(batch * h, z);
                if spec.layer_norm {
                    m.xhat[l].resize(batch * h, z);
                    m.rstd[l].resize(batch, z);
                }
            }
            m.ga.resize(batch * lay.max_hidden, z);
            m.gb.resize(batch * lay.max_hidden, z);
            m.gc.resize(
                if spec.residual {
                    batch * lay.max_hidden
                } else {
                    0
                },
                z,
            );
            m.gin.resize(if e == 0 { 0 } else { batch * spec.input }, z);
            m.ln_part.resize_with(nln, Vec::new);
            for (part, &h) in m.ln_part.iter_mut().zip(hidden) {
                part.resize(ROW_CHUNKS * 2 * h, z);
            }
            // Refilled in place: a batch change (acting vs training) must not
            // allocate once both sizes have been seen.
            let v = &mut m.views;
            refill(&mut v.act, &mut m.act);
            refill(&mut v.xhat, &mut m.xhat);
            refill(&mut v.rstd, &mut m.rstd);
            refill(&mut v.ln_part, &mut m.ln_part);
            v.ga = RowBuf::of(&mut m.ga);
            v.gb = RowBuf::of(&mut m.gb);
            v.gc = RowBuf::of(&mut m.gc);
            v.gin = RowBuf::of(&mut m.gin);
        }
        self.output_view = RowBuf::of(&mut self.output);
        self.batch = batch;
    }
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
fn rm<T>(s: &[T], rows: usize, cols: usize) -> MatRef<'_, T> {
    MatRef::from_row_major_slice(&s[..rows * cols], rows, cols)
}

#[inline(always)]
fn rm_mut<T>(s: &mut [T], rows: usize, cols: usize) -> MatMut<'_, T> {
    MatMut::from_row_major_slice_mut(&mut s[..rows * cols], rows, cols)
}

/// Which code computes a layer's products: the backend's choice per shape,
/// or faer's GEMM always (the floor benchmark compares the two).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Route {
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
fn narrow_shape(kind: GemmKind, fan_out: usize) -> bool {
    match kind {
        GemmKind::Forward | GemmKind::WeightGrad => fan_out == 1,
        GemmKind::InputGrad => false,
    }
}

/// `out = x W` for row-major `x` `[n, fan_in]` and `W` `[fan_in, fan_out]`:
/// a one-output layer (the critic head) by [`narrow::dot_rows`].
fn forward_product<T: FaerScalar>(out: &mut [T], x: MatRef<'_, T>, w: MatRef<'_, T>, route: Route) {
    let (n, fo) = (x.nrows(), w.ncols());
    if route == Route::Backend && narrow_shape(GemmKind::Forward, fo) {
        narrow::dot_rows(out, row_major(x), col(w));
    } else {
        gemm(rm_mut(out, n, fo), Accum::Replace, x, w);
    }
}

/// `dx = du W^T`, the input gradient of the layer of [`forward_product`],
/// by faer's GEMM at every shape ([`narrow_shape`] names none for it).
fn input_product<T: FaerScalar>(dx: &mut [T], du: MatRef<'_, T>, w: MatRef<'_, T>) {
    let (n, fi) = (du.nrows(), w.nrows());
    gemm(rm_mut(dx, n, fi), Accum::Replace, du, w.transpose());
}

/// `g = x^T du` into row-major `g` `[x.ncols(), du.ncols()]`, `x` a block
/// of columns of a row-major matrix, `du` row-major: a one-output layer's
/// weight gradient by [`narrow::weighted_row_sum`].
fn weight_product<T: FaerScalar>(g: &mut [T], x: MatRef<'_, T>, du: MatRef<'_, T>, route: Route) {
    let (fi, fo) = (x.ncols(), du.ncols());
    if route == Route::Backend && narrow_shape(GemmKind::WeightGrad, fo) {
        let (x, stride) = strided_rows(x);
        narrow::weighted_row_sum(g, x, stride, col(du));
    } else {
        gemm(rm_mut(g, fi, fo), Accum::Replace, x.transpose(), du);
    }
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

/// Forward pass of one member over this thread's rows of the batch (every
/// operation is row-local, so the threads need no barrier).
fn member_forward<T: FaerScalar>(m: MemberPass<'_, T>, out: RowBuf<T>, team: Team<'_>) {
    let MemberPass {
        lay,
        p,
        input,
        batch,
        mv,
    } = m;
    let r = team.rows(batch);
    let n = r.len();
    if n == 0 {
        return;
    }
    let nl = lay.layers.len();
    let eps = T::of(LAYER_NORM_EPS);
    for (l, lo) in lay.layers.iter().enumerate() {
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        let w = rm(&p[lo.weight..], fi, fo);
        let bias = &p[lo.bias..lo.bias + fo];
        // SAFETY (all views below): this thread alone writes rows `r` of
        // this member's buffers during the pass, and reads only those.
        let x = if l == 0 {
            &input[r.start * fi..r.end * fi]
        } else {
            unsafe { mv.act[l - 1].rows(fi, r.clone()) }
        };
        if l + 1 == nl {
            let o = unsafe { out.rows_mut(fo, r.clone()) };
            forward_product(o, rm(x, n, fi), w, Route::Backend);
            kernels::add_bias(o, bias);
        } else if let Some((s, t)) = lo.ln {
            let z = unsafe { mv.xhat[l].rows_mut(fo, r.clone()) };
            forward_product(z, rm(x, n, fi), w, Route::Backend);
            kernels::bias_ln_relu(
                z,
                unsafe { mv.rstd[l].rows_mut(1, r.clone()) },
                unsafe { mv.act[l].rows_mut(fo, r.clone()) },
                kernels::NormedBias {
                    bias,
                    scale: &p[s..s + fo],
                    shift: &p[t..t + fo],
                    eps,
                },
            );
        } else {
            let a = unsafe { mv.act[l].rows_mut(fo, r.clone()) };
            forward_product(a, rm(x, n, fi), w, Route::Backend);
            kernels::bias_relu(a, bias);
        }
    }
}

/// This thread's share of layer `lo`'s gradients: rows of `x^T du` and
/// columns of the bias gradient (zero when the bias is held at zero) and,
/// for a LayerNorm layer, columns of its scale and shift gradients from the
/// chunk partials `part`. `x` and `du` are complete (after a barrier).
fn layer_grads<T: FaerScalar>(
    g: RowBuf<T>,
    lo: &LayerOffsets,
    vjp: Vjp<'_, T>,
    bias_trainable: bool,
    part: Option<RowBuf<T>>,
    team: Team<'_>,
) {
    let Vjp { x, du, batch } = vjp;
    let (fi, fo) = (lo.fan_in, lo.fan_out);
    let c = team.part(fo);
    // SAFETY: this thread's own columns and rows of the gradient block.
    let gb = unsafe { g.range_mut(lo.bias + c.start..lo.bias + c.end) };
    if bias_trainable {
        kernels::col_sum_cols(du, fo, c.start, gb);
    } else {
        gb.fill(T::zero());
    }
    let i = team.part(fi);
    weight_product(
        unsafe { g.range_mut(lo.weight + i.start * fo..lo.weight + i.end * fo) },
        rm(x, batch, fi).subcols(i.start, i.len()),
        rm(du, batch, fo),
        Route::Backend,
    );
    if let (Some(part), Some((s, t))) = (part, lo.ln) {
        let part = unsafe { part.range(0..ROW_CHUNKS * 2 * fo) };
        let gs = unsafe { g.range_mut(s + c.start..s + c.end) };
        let gt = unsafe { g.range_mut(t + c.start..t + c.end) };
        kernels::sum_chunks(part, fo, c.start, gs, gt);
    }
}

/// The LayerNorm (`relu`: with the ReLU after it) VJP of hidden layer `l`
/// on this thread's rows of `g` (starting at row `r0`), chunk by chunk,
/// leaving each chunk's scale and shift gradients in the layer's partials
/// when `with_params`.
fn ln_vjp_rows<T: FaerScalar>(
    g: &mut [T],
    r0: usize,
    m: MemberPass<'_, T>,
    l: usize,
    relu: bool,
    with_params: bool,
    team: Team<'_>,
) {
    let MemberPass { p, batch, mv, .. } = m;
    let lo = &m.lay.layers[l];
    let w = lo.fan_out;
    let s = lo.ln.expect("LayerNorm").0;
    let scale = &p[s..s + w];
    for ch in team.chunks() {
        let rc = chunk_rows(batch, ch);
        let local = (rc.start - r0) * w..(rc.end - r0) * w;
        // SAFETY: this thread's own chunk of the partials and rows.
        let dparams = with_params.then(|| {
            let part = unsafe { mv.ln_part[l].range_mut(ch * 2 * w..(ch + 1) * 2 * w) };
            part.fill(T::zero());
            part.split_at_mut(w)
        });
        let (xhat, rstd) = unsafe {
            (
                mv.xhat[l].rows(w, rc.clone()),
                mv.rstd[l].rows(1, rc.clone()),
            )
        };
        if relu {
            let act = unsafe { mv.act[l].rows(w, rc.clone()) };
            kernels::ln_relu_backward(&mut g[local], act, xhat, rstd, scale, dparams);
        } else {
            kernels::ln_backward(&mut g[local], xhat, rstd, scale, dparams);
        }
    }
}

/// VJP of one member, shared by the team: each thread takes its rows of
/// every row-local step (`dx = du W^T`, the ReLU and LayerNorm backward) and
/// its share of the reductions over rows (weight-gradient rows, bias and
/// LayerNorm columns), with one barrier per layer between the two. `grads`
/// is this member's parameter-gradient block, `gin` its input gradient
/// `[batch, input]`.
fn member_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    gout: &[T],
    grads: Option<RowBuf<T>>,
    gin: Option<RowBuf<T>>,
    team: Team<'_>,
) {
    let MemberPass {
        lay,
        p,
        input,
        batch,
        mv,
    } = m;
    let nl = lay.layers.len();
    let r = team.rows(batch);
    let n = r.len();
    // `cur` holds dL/d(pre-activation) of layer l (for the output layer, the
    // incoming gradient itself); `next` receives dL/d(input of layer l).
    let (mut cur, mut next) = (mv.ga, mv.gb);
    for l in (0..nl).rev() {
        let lo = &lay.layers[l];
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        // SAFETY (all views below): rows of `cur` were written by their
        // threads before the barrier that ended the previous layer; this
        // layer writes only this thread's rows of `next` and its own share
        // of the gradient block.
        let du: &[T] = if l + 1 == nl {
            &gout[..batch * fo]
        } else {
            unsafe { cur.range(0..batch * fo) }
        };
        let x = if l == 0 {
            input
        } else {
            unsafe { mv.act[l - 1].range(0..batch * fi) }
        };
        if let Some(g) = grads {
            let hidden = l + 1 < nl;
            let part = if hidden {
                lo.ln.map(|_| mv.ln_part[l])
            } else {
                None
            };
            let bias_trainable = hidden || lay.spec.output_bias;
            layer_grads(g, lo, Vjp { x, du, batch }, bias_trainable, part, team);
        }
        let w = rm(&p[lo.weight..], fi, fo);
        let du_own = rm(&du[r.start * fo..r.end * fo], n, fo);
        if l == 0 {
            if let Some(gi) = gin {
                let gi = unsafe { gi.rows_mut(fi, r.clone()) };
                input_product(gi, du_own, w);
            }
            break;
        }
        let dx = unsafe { next.rows_mut(fi, r.clone()) };
        input_product(dx, du_own, w);
        // Through layer l-1's activation (and LayerNorm) to its pre-activation.
        let prev = &lay.layers[l - 1];
        match prev.ln {
            Some(_) => {
                let with_params = grads.is_some();
                ln_vjp_rows(dx, r.start, m, l - 1, true, with_params, team);
            }
            None => kernels::relu_backward(dx, unsafe { mv.act[l - 1].rows(fi, r.clone()) }),
        }
        std::mem::swap(&mut cur, &mut next);
        team.sync();
    }
}

impl<T: FaerScalar> Faer<T> {
    /// Runs `f(member, team)` for every member: sequentially on the caller
    /// for small passes or one thread; with several threads, one member per
    /// thread when the members divide evenly among them (no barrier at all),
    /// otherwise every member in turn by the whole team (rows split).
    fn spread(&self, members: usize, macs: usize, f: &(dyn Fn(usize, Team<'_>) + Sync)) {
        let threads = self.pool.threads();
        if threads == 1 || macs < self.min_parallel_macs {
            for e in 0..members {
                f(e, Team::SOLO);
            }
        } else if members.is_multiple_of(threads) {
            self.pool.run(members, &|e| f(e, Team::SOLO));
        } else {
            self.pool.run_team(&|team| {
                for e in 0..members {
                    f(e, team);
                }
            });
        }
    }

    /// Runs `f(range)` over `0..n` split among the threads (ranges aligned
    /// to 16 elements) when `n` is large enough to pay for it.
    fn for_ranges(&self, n: usize, f: &(dyn Fn(Range<usize>) + Sync)) {
        if self.pool.threads() == 1 || n < PARALLEL_MIN_ELEMENTS {
            f(0..n);
            return;
        }
        self.pool.run_team(&|team| {
            let edge = |i: usize| {
                if i == team.size {
                    n
                } else {
                    (i * n / team.size) & !15
                }
            };
            f(edge(team.id)..edge(team.id + 1));
        });
    }
}

impl<T: FaerScalar> Backend for Faer<T> {
    type Scalar = T;
    type Params = FaerParams<T>;
    type Tape = FaerTape<T>;

    fn name(&self) -> &'static str {
        "faer"
    }

    fn params_from_host(&self, spec: &MlpSpec, values: &[T]) -> FaerParams<T> {
        let layout = Arc::new(Layout::new(spec));
        assert_eq!(values.len(), spec.num_params(), "params_from_host: length");
        let mut data = vec![T::zero(); layout.len()];
        layout.for_each_block(|c, i, n| data[i..i + n].copy_from_slice(&values[c..c + n]));
        FaerParams { layout, data }
    }

    fn params_to_host(&self, params: &FaerParams<T>, out: &mut [T]) {
        assert_eq!(out.len(), params.data.len(), "params_to_host: length");
        let data = &params.data;
        params
            .layout
            .for_each_block(|c, i, n| out[c..c + n].copy_from_slice(&data[i..i + n]));
    }

    fn spec<'a>(&self, params: &'a FaerParams<T>) -> &'a MlpSpec {
        &params.layout.spec
    }

    fn zeros_like(&self, params: &FaerParams<T>) -> FaerParams<T> {
        FaerParams {
            layout: Arc::clone(&params.layout),
            data: vec![T::zero(); params.data.len()],
        }
    }

    fn new_tape(&self, spec: &MlpSpec) -> FaerTape<T> {
        FaerTape {
            layout: Arc::new(Layout::new(spec)),
            batch: 0,
            input: Vec::new(),
            output: Vec::new(),
            output_view: RowBuf::EMPTY,
            members: (0..spec.ensemble).map(|_| MemberTape::default()).collect(),
        }
    }

    fn mlp_forward<'t>(
        &self,
        params: &FaerParams<T>,
        input: &[T],
        batch: usize,
        tape: &'t mut FaerTape<T>,
    ) -> &'t [T] {
        let lay = &*params.layout;
        assert_eq!(
            tape.layout.spec, lay.spec,
            "mlp_forward: tape/params spec mismatch"
        );
        let spec = &lay.spec;
        assert_eq!(input.len(), batch * spec.input, "mlp_forward: input length");
        tape.ensure(batch);
        tape.input.copy_from_slice(input);
        let k = spec.ensemble;
        let out_len = batch * spec.output;
        let input = &tape.input[..];
        let p = &params.data[..];
        let macs = k * batch * lay.macs_per_row;
        let members = &tape.members;
        let out = tape.output_view;
        let residual = lay.spec.residual;
        self.spread(k, macs, &|e, team| {
            let oe = out.sub(e * out_len, out_len);
            let m = MemberPass::of(lay, p, input, batch, members, e);
            if residual {
                bronet::member_forward(m, oe, team);
            } else {
                member_forward(m, oe, team);
            }
        });
        &tape.output
    }

    fn mlp_backward(
        &self,
        params: &FaerParams<T>,
        tape: &mut FaerTape<T>,
        grad_output: &[T],
        param_grads: Option<&mut FaerParams<T>>,
        input_grad: Option<&mut [T]>,
    ) {
        let lay = &*params.layout;
        let spec = &lay.spec;
        let batch = tape.batch;
        assert!(batch > 0, "mlp_backward before mlp_forward");
        assert_eq!(
            tape.layout.spec, *spec,
            "mlp_backward: tape/params spec mismatch"
        );
        let k = spec.ensemble;
        let out_len = batch * spec.output;
        assert_eq!(
            grad_output.len(),
            k * out_len,
            "mlp_backward: grad_output length"
        );
        let grads = param_grads.map(|g| {
            assert_eq!(
                g.layout.spec, *spec,
                "mlp_backward: param_grads spec mismatch"
            );
            RowBuf::of(&mut g.data)
        });
        let has_gin = input_grad.is_some();
        let in_len = batch * spec.input;
        let gin0 = input_grad.map(|g| {
            assert_eq!(g.len(), in_len, "mlp_backward: input_grad length");
            RowBuf::of(g)
        });
        let input = &tape.input[..];
        let p = &params.data[..];
        let pm_len = lay.per_member;
        // Without weight gradients roughly one GEMM per layer, with two.
        let macs = k * batch * lay.macs_per_row * if grads.is_some() { 2 } else { 1 };
        let member_grads = |e: usize| grads.map(|g| g.sub(e * pm_len, pm_len));
        let members = &tape.members;
        let residual = lay.spec.residual;
        self.spread(k, macs, &|e, team| {
            let gi = match (gin0, e) {
                (None, _) => None,
                (Some(g), 0) => Some(g),
                (Some(_), _) => Some(members[e].views.gin),
            };
            let go = &grad_output[e * out_len..(e + 1) * out_len];
            let m = MemberPass::of(lay, p, input, batch, members, e);
            let g = member_grads(e);
            if residual {
                bronet::member_backward(m, go, g, gi, team);
            } else {
                member_backward(m, go, g, gi, team);
            }
        });
        if has_gin {
            // SAFETY: the passes are done; this is the caller's exclusive slice.
            let gi = unsafe { gin0.expect("input gradient").range_mut(0..in_len) };
            for m in &tape.members[1..] {
                kernels::add_assign(gi, &m.gin);
            }
        }
    }

    fn adam_step(
        &self,
        params: &mut FaerParams<T>,
        grads: &FaerParams<T>,
        m: &mut FaerParams<T>,
        v: &mut FaerParams<T>,
        hyper: &AdamHyper,
        t: u64,
    ) {
        let n = params.data.len();
        assert!(
            grads.data.len() == n && m.data.len() == n && v.data.len() == n,
            "adam_step: shapes"
        );
        let (pb, mb, vb) = (
            RowBuf::of(&mut params.data),
            RowBuf::of(&mut m.data),
            RowBuf::of(&mut v.data),
        );
        let g = &grads.data[..];
        // Element-wise, so any split gives the sequential result bit for bit.
        self.for_ranges(n, &|r| {
            // SAFETY: each thread updates its own disjoint range.
            let (p, m, v) = unsafe {
                (
                    pb.range_mut(r.clone()),
                    mb.range_mut(r.clone()),
                    vb.range_mut(r.clone()),
                )
            };
            adam_update(p, &g[r], m, v, hyper, t);
        });
    }

    fn polyak(&self, source: &FaerParams<T>, target: &mut FaerParams<T>, rate: T) {
        assert_eq!(source.data.len(), target.data.len(), "polyak: shapes");
        if rate == T::one() {
            target.data.copy_from_slice(&source.data);
            return;
        }
        let tb = RowBuf::of(&mut target.data);
        let src = &source.data[..];
        self.for_ranges(src.len(), &|r| {
            // SAFETY: each thread blends its own disjoint range.
            polyak_update(&src[r.clone()], unsafe { tb.range_mut(r) }, rate);
        });
    }

    fn fill_zero(&self, params: &mut FaerParams<T>) {
        params.data.fill(T::zero());
    }
}

/// What the faer backend's parallel regions cost on this machine, for
/// `benches/threads.rs` and docs/performance.md (issue 15).
pub mod probe {
    /// Synchronisation costs of the backend's thread pool.
    #[derive(Clone, Copy, Debug)]
    pub struct SyncCosts {
        /// Threads in the pool (the caller included).
        pub threads: usize,
        /// An empty fork-join with the workers spinning (a pass dispatched
        /// while training runs), nanoseconds.
        pub fork_join_ns: f64,
        /// One barrier inside a shared pass (one per layer of a backward
        /// pass split by rows), nanoseconds.
        pub barrier_ns: f64,
        /// An empty fork-join after the workers parked (the first pass after
        /// a pause longer than the spin time), nanoseconds.
        pub wake_after_idle_ns: f64,
    }

    /// Measures [`SyncCosts`] over `iters` repetitions on a fresh pool of
    /// `threads >= 2` threads.
    pub fn sync_costs(threads: usize, iters: usize) -> SyncCosts {
        assert!(threads >= 2, "sync_costs: threads must be >= 2");
        super::pool::probe_costs(threads, iters.max(1))
    }

    /// How long idle workers spin before they park.
    pub fn spin_time() -> std::time::Duration {
        super::pool::SPIN_FOR
    }
    pub use super::floor::{FmaPeak, GemmKind, LayerGemm, VectorUnit, fma_peak, fma_rate};
}
