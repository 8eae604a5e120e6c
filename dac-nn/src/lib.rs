//! dac-nn: tensor backends for dac-core.
//!
//! [`Faer`] implements [`dac_core::Backend`] on the CPU with faer's GEMMs and
//! hand-derived gradients:
//!
//! * parameters of one [`MlpSpec`] live in one flat vector, member-major
//!   (every member's weights, biases and LayerNorm parameters contiguous), so
//!   Adam, Polyak and zeroing are single loops and ensemble members can be
//!   computed on different threads without sharing cache lines;
//! * a [`FaerTape`] holds every activation and scratch buffer, sized on first
//!   use for a batch size: after warm-up a forward pass, its VJP, Adam and
//!   Polyak allocate nothing;
//! * the members of an ensemble are one call; with `threads >= 2` they run
//!   in parallel on the backend's own threads (member `i` on thread
//!   `i % threads`), each GEMM sequential (`Par::Seq`). Small problems (batch
//!   1 acting) stay on the calling thread. The split is only over members and
//!   the member-sum of the input gradient is taken in a fixed order, so
//!   results are bitwise identical for every thread count.
#![warn(missing_docs)]

mod bronet;
mod kernels;
mod pool;

/// The candle backend ([`Candle`]); see the module docs.
#[cfg(feature = "candle")]
pub mod candle;
#[cfg(feature = "candle")]
pub use candle::{Candle, CandleParams, CandleScalar, CandleTape, Vjp};

use std::marker::PhantomData;
use std::sync::Arc;

use dac_core::backend::LAYER_NORM_EPS;
use dac_core::optim::{AdamHyper, adam_update, polyak_update};
use dac_core::{Backend, MlpSpec, Real};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use pool::Pool;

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
    _scalar: PhantomData<fn() -> T>,
}

impl<T: FaerScalar> Faer<T> {
    /// A backend computing on `threads >= 1` threads (the caller plus
    /// `threads - 1` workers it owns). `1` is fully sequential.
    pub fn new(threads: usize) -> Self {
        assert!(threads >= 1, "Faer::new: threads must be >= 1");
        Self {
            pool: Pool::new(threads),
            min_parallel_macs: PARALLEL_MIN_MACS,
            _scalar: PhantomData,
        }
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

    /// How many passes ran on the worker threads so far: a test's proof
    /// that the parallel path was taken (one per parallel member loop).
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
        }
        self.batch = batch;
    }
}

/// A raw pointer that may cross to the worker threads; each task touches a
/// disjoint range. Accessed through [`SyncPtr::get`] so closures capture the
/// wrapper (which is `Sync`), not the raw field.
struct SyncPtr<P>(*mut P);
impl<P> Clone for SyncPtr<P> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<P> Copy for SyncPtr<P> {}
unsafe impl<P> Sync for SyncPtr<P> {}
unsafe impl<P> Send for SyncPtr<P> {}
impl<P> SyncPtr<P> {
    #[inline(always)]
    fn get(self) -> *mut P {
        self.0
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

/// Forward pass of one member.
fn member_forward<T: FaerScalar>(
    lay: &Layout,
    p: &[T],
    input: &[T],
    batch: usize,
    mt: &mut MemberTape<T>,
    out: &mut [T],
) {
    let nl = lay.layers.len();
    let eps = T::of(LAYER_NORM_EPS);
    for (l, lo) in lay.layers.iter().enumerate() {
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        let w = rm(&p[lo.weight..], fi, fo);
        let bias = &p[lo.bias..lo.bias + fo];
        let (done, rest) = mt.act.split_at_mut(l);
        let x = if l == 0 { input } else { &done[l - 1][..] };
        let x = rm(x, batch, fi);
        if l + 1 == nl {
            gemm(rm_mut(out, batch, fo), Accum::Replace, x, w);
            kernels::add_bias(out, bias);
        } else if let Some((s, t)) = lo.ln {
            let z = &mut mt.xhat[l];
            gemm(rm_mut(z, batch, fo), Accum::Replace, x, w);
            kernels::bias_ln_relu(
                z,
                &mut mt.rstd[l],
                &mut rest[0],
                bias,
                &p[s..s + fo],
                &p[t..t + fo],
                eps,
            );
        } else {
            let a = &mut rest[0];
            gemm(rm_mut(a, batch, fo), Accum::Replace, x, w);
            kernels::bias_relu(a, bias);
        }
    }
}

#[allow(clippy::too_many_arguments)]
/// VJP of one member. `grads` is this member's parameter-gradient block,
/// `gin` its input gradient `[batch, input]`.
fn member_backward<T: FaerScalar>(
    lay: &Layout,
    p: &[T],
    input: &[T],
    batch: usize,
    mt: &mut MemberTape<T>,
    gout: &[T],
    mut grads: Option<&mut [T]>,
    gin: Option<&mut [T]>,
) {
    let nl = lay.layers.len();
    let MemberTape {
        act,
        xhat,
        rstd,
        ga,
        gb,
        ..
    } = mt;
    // `cur` holds dL/d(pre-activation) of layer l (for the output layer, the
    // incoming gradient itself); `next` receives dL/d(input of layer l).
    let (mut cur, mut next): (&mut Vec<T>, &mut Vec<T>) = (ga, gb);
    let mut gin = gin;
    for l in (0..nl).rev() {
        let lo = &lay.layers[l];
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        let du: &[T] = if l + 1 == nl {
            &gout[..batch * fo]
        } else {
            &cur[..batch * fo]
        };
        let x = if l == 0 { input } else { &act[l - 1][..] };
        if let Some(g) = grads.as_deref_mut() {
            let gb = &mut g[lo.bias..lo.bias + fo];
            if l + 1 < nl || lay.spec.output_bias {
                kernels::col_sum(du, gb);
            } else {
                gb.fill(T::zero());
            }
            gemm(
                rm_mut(&mut g[lo.weight..], fi, fo),
                Accum::Replace,
                rm(x, batch, fi).transpose(),
                rm(du, batch, fo),
            );
        }
        let w = rm(&p[lo.weight..], fi, fo);
        if l == 0 {
            if let Some(gi) = gin.take() {
                gemm(
                    rm_mut(gi, batch, fi),
                    Accum::Replace,
                    rm(du, batch, fo),
                    w.transpose(),
                );
            }
            break;
        }
        let dx = &mut next[..batch * fi];
        gemm(
            rm_mut(dx, batch, fi),
            Accum::Replace,
            rm(du, batch, fo),
            w.transpose(),
        );
        // Through layer l-1's activation (and LayerNorm) to its pre-activation.
        let prev = &lay.layers[l - 1];
        let a = &act[l - 1][..];
        match prev.ln {
            Some((s, t)) => {
                let dparams = grads.as_deref_mut().map(|g| {
                    let (gs, gt) = g[s..t + fi].split_at_mut(fi);
                    gs.fill(T::zero());
                    gt.fill(T::zero());
                    (gs, gt)
                });
                kernels::ln_relu_backward(
                    dx,
                    a,
                    &xhat[l - 1],
                    &rstd[l - 1],
                    &p[s..s + fi],
                    dparams,
                );
            }
            None => kernels::relu_backward(dx, a),
        }
        std::mem::swap(&mut cur, &mut next);
    }
}

impl<T: FaerScalar> Faer<T> {
    /// Runs `f(member)` for every member, in parallel when worth it.
    fn for_members(&self, members: usize, macs: usize, f: &(dyn Fn(usize) + Sync)) {
        if members > 1 && self.pool.threads() > 1 && macs >= self.min_parallel_macs {
            self.pool.run(members, f);
        } else {
            for e in 0..members {
                f(e);
            }
        }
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
        let members = SyncPtr(tape.members.as_mut_ptr());
        let out = SyncPtr(tape.output.as_mut_ptr());
        let input = &tape.input[..];
        let p = &params.data[..];
        let f = |e: usize| {
            debug_assert!(e < k);
            // SAFETY: task `e` is the only one touching member `e`'s tape and
            // output rows; both outlive the call.
            let (mt, out) = unsafe {
                (
                    &mut *members.get().add(e),
                    std::slice::from_raw_parts_mut(out.get().add(e * out_len), out_len),
                )
            };
            let pm = &p[e * lay.per_member..(e + 1) * lay.per_member];
            if lay.spec.residual {
                bronet::member_forward(lay, pm, input, batch, mt, out);
            } else {
                member_forward(lay, pm, input, batch, mt, out);
            }
        };
        self.for_members(k, k * batch * lay.macs_per_row, &f);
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
            SyncPtr(g.data.as_mut_ptr())
        });
        let has_gin = input_grad.is_some();
        let gin0 = input_grad.map(|g| {
            assert_eq!(
                g.len(),
                batch * spec.input,
                "mlp_backward: input_grad length"
            );
            SyncPtr(g.as_mut_ptr())
        });
        let in_len = batch * spec.input;
        let members = SyncPtr(tape.members.as_mut_ptr());
        let input = &tape.input[..];
        let p = &params.data[..];
        let pm_len = lay.per_member;
        let f = |e: usize| {
            // SAFETY: task `e` alone touches member `e`'s tape, its gradient
            // block and (member 0) the caller's input gradient.
            let mt = unsafe { &mut *members.get().add(e) };
            let g = grads.map(|g| unsafe {
                std::slice::from_raw_parts_mut(g.get().add(e * pm_len), pm_len)
            });
            // Members 1.. write into their own buffer, taken out of the tape
            // for the call (an empty Vec does not allocate).
            let mut own = if has_gin && e > 0 {
                std::mem::take(&mut mt.gin)
            } else {
                Vec::new()
            };
            let gi: Option<&mut [T]> = if !has_gin {
                None
            } else if e == 0 {
                gin0.map(|g| unsafe { std::slice::from_raw_parts_mut(g.get(), in_len) })
            } else {
                Some(&mut own[..])
            };
            let pm = &p[e * pm_len..(e + 1) * pm_len];
            let go = &grad_output[e * out_len..(e + 1) * out_len];
            if lay.spec.residual {
                bronet::member_backward(lay, pm, input, batch, mt, go, g, gi);
            } else {
                member_backward(lay, pm, input, batch, mt, go, g, gi);
            }
            if has_gin && e > 0 {
                mt.gin = own;
            }
        };
        // Without weight gradients roughly one GEMM per layer, with two.
        let macs = k * batch * lay.macs_per_row * if grads.is_some() { 2 } else { 1 };
        self.for_members(k, macs, &f);
        if let Some(g) = gin0 {
            // SAFETY: the tasks are done; this is the caller's exclusive slice.
            let gi = unsafe { std::slice::from_raw_parts_mut(g.get(), in_len) };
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
        adam_update(
            &mut params.data,
            &grads.data,
            &mut m.data,
            &mut v.data,
            hyper,
            t,
        );
    }

    fn polyak(&self, source: &FaerParams<T>, target: &mut FaerParams<T>, rate: T) {
        assert_eq!(source.data.len(), target.data.len(), "polyak: shapes");
        if rate == T::one() {
            target.data.copy_from_slice(&source.data);
        } else {
            polyak_update(&source.data, &mut target.data, rate);
        }
    }

    fn fill_zero(&self, params: &mut FaerParams<T>) {
        params.data.fill(T::zero());
    }
}
