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

//!
//! The modules, one job each: `layout` (where each parameter sits),
//! `tape` (activations, scratch and the views the threads share),
//! `products` (a layer's products: faer's GEMM or a `narrow` kernel),
//! `layer` (the backward steps of one layer both networks share), `mlp` and
//! `bronet` (one member's passes), `ensemble` (every member's, on the
//! threads of `pool`), `updates` (Adam and Polyak), with the LayerNorm
//! loops of both passes in `layernorm`, the other element-wise `kernels`
//! and the `floor` benchmark's measurements.

mod bronet;
mod ensemble;
mod floor;
mod kernels;
mod layer;
mod layernorm;
mod layout;
mod macs;
mod mlp;
mod narrow;
mod pool;
mod products;
mod tape;
mod updates;

use std::marker::PhantomData;
use std::ops::Range;

use dac_core::optim::AdamHyper;
use dac_core::{Backend, MlpSpec, Real};

pub use layout::FaerParams;
pub use macs::MacCounter;
use pool::Pool;
pub use tape::FaerTape;

/// Scalars the faer backend computes in (`f32` and `f64`).
pub trait FaerScalar: Real + faer::traits::RealField {}
impl<T: Real + faer::traits::RealField> FaerScalar for T {}

/// Work (multiply-adds over all members) below which a pass stays on the
/// calling thread even when the backend has several.
const PARALLEL_MIN_MACS: usize = 1 << 18;

/// The faer CPU backend. `T` is `f32` for training, `f64` for gradient checks.
pub struct Faer<T = f32> {
    pool: Pool,
    min_parallel_macs: usize,
    macs: MacCounter,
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
            macs: MacCounter::default(),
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

    /// The count of multiply-adds of every product this backend runs (the
    /// matrix products of the MLP and BroNet passes and their VJPs), shared:
    /// it keeps counting after the backend has moved into an agent. The
    /// update benchmarks read an update's FLOPs from it.
    pub fn mac_counter(&self) -> MacCounter {
        self.macs.clone()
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

impl<T: FaerScalar> Backend for Faer<T> {
    type Scalar = T;
    type Params = FaerParams<T>;
    type Tape = FaerTape<T>;

    fn name(&self) -> &'static str {
        "faer"
    }

    fn params_from_host(&self, spec: &MlpSpec, values: &[T]) -> FaerParams<T> {
        FaerParams::from_host(spec, values)
    }

    fn params_to_host(&self, params: &FaerParams<T>, out: &mut [T]) {
        params.to_host(out);
    }

    fn params_load_host(&self, params: &mut FaerParams<T>, values: &[T]) {
        params.load_host(values);
    }

    fn spec<'a>(&self, params: &'a FaerParams<T>) -> &'a MlpSpec {
        &params.layout.spec
    }

    fn zeros_like(&self, params: &FaerParams<T>) -> FaerParams<T> {
        params.zeros_like()
    }

    fn new_tape(&self, spec: &MlpSpec) -> FaerTape<T> {
        FaerTape::new(spec)
    }

    fn mlp_forward<'t>(
        &self,
        params: &FaerParams<T>,
        input: &[T],
        batch: usize,
        tape: &'t mut FaerTape<T>,
    ) -> &'t [T] {
        self.macs.add(macs::forward(&params.layout, batch));
        self.ensemble_forward(params, input, batch, tape)
    }

    fn tape_output<'t>(&self, tape: &'t FaerTape<T>) -> &'t [T] {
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
        let spec = &params.layout.spec;
        let batch = grad_output.len() / (spec.ensemble * spec.output).max(1);
        let weights = param_grads.is_some();
        let cols = input_grad.is_some().then_some(spec.input);
        let work = macs::backward(&params.layout, batch, weights, cols);
        self.macs.add(work);
        let input_grad = input_grad.map(|g| (g, 0..spec.input));
        self.ensemble_backward(params, tape, grad_output, param_grads, input_grad);
    }

    fn mlp_backward_input_cols(
        &self,
        params: &FaerParams<T>,
        tape: &mut FaerTape<T>,
        grad_output: &[T],
        cols: Range<usize>,
        input_grad: &mut [T],
    ) {
        let spec = &params.layout.spec;
        let batch = grad_output.len() / (spec.ensemble * spec.output).max(1);
        let work = macs::backward(&params.layout, batch, false, Some(cols.len()));
        self.macs.add(work);
        self.ensemble_backward(params, tape, grad_output, None, Some((input_grad, cols)));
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
        self.adam_split(params, grads, m, v, hyper, t);
    }

    fn polyak(&self, source: &FaerParams<T>, target: &mut FaerParams<T>, rate: T) {
        self.polyak_split(source, target, rate);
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

    /// Turns on (or off) the product clock of every faer backend in the
    /// process: each pass then reads the clock before and after each of its
    /// layers' products (faer's GEMM, packing included, or a narrow kernel)
    /// and adds the time to the calling thread's total, [`product_nanos`].
    /// For benchmarks that split an update's time between its products
    /// and the rest (`benches/floor.rs`); a one-thread backend runs every
    /// product on the calling thread. Off by default.
    pub fn time_products(on: bool) {
        super::products::set_timing(on);
    }

    /// Nanoseconds the calling thread has spent in products while the
    /// clock of [`time_products`] was on.
    pub fn product_nanos() -> u64 {
        super::products::product_nanos()
    }
    pub use super::floor::{FmaPeak, LayerGemm, LayerNormRows, VectorUnit, fma_peak, fma_rate};
    pub use super::products::GemmKind;
}
