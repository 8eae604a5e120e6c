//! The candle backend: [`Candle`] implements [`dac_core::Backend`] on
//! candle-core tensors, on the CPU by default and on a CUDA device with the
//! `cuda` feature (`Candle::cuda`).
//!
//! * Parameters are one candle tensor per canonical tensor
//!   ([`dac_core::MlpSpec::tensors`]), in the canonical shapes (`weight`
//!   `[ensemble, in, out]`, the rest `[ensemble, out]`), so the host layout
//!   round trip is a plain copy. Parameters are candle variables, so a
//!   forward pass can be differentiated by candle's autograd.
//! * An ensemble is one batched computation: every dense layer is one
//!   batched matmul over the leading ensemble dimension (the shared input
//!   is broadcast with a zero stride, not copied), every LayerNorm one
//!   reduction over the last dimension of `[ensemble, batch, width]`.
//! * The VJP is either hand-written in candle ops ([`Vjp::Manual`], the
//!   default: it skips the weight gradients when only the input gradient is
//!   wanted and the input gradient when only the weights' are) or candle's
//!   autograd ([`Vjp::Autograd`]: `Var` leaves, `backward()` on
//!   `sum(output * grad_output)`). Both are checked against finite
//!   differences and against the faer backend; see `docs/backends.md` for
//!   their cost.
//! * Adam, Polyak and zeroing are fused in-place CPU kernels (one pass, no
//!   allocation; see [`Candle::with_fused_updates`]); on other devices they
//!   are candle ops written back into the variables.
//! * The Tanh-Normal head is dac-core's host version (a few dozen columns:
//!   candle's per-op overhead would exceed the arithmetic).
//!
//! All randomness comes from dac-core; nothing here draws from candle's RNG.
//!
//! The modules: `layout` (parameters, tapes), `forward`, `backward` (the
//! VJPs), `updates` (Adam, Polyak, zeroing) and their CPU `kernels`.

mod backward;
mod forward;
mod kernels;
mod layout;
mod updates;

/// The candle-core this backend is built on, for callers that build
/// devices or tensors of their own (e.g. independent autograd checks).
pub use candle_core;

use std::marker::PhantomData;
use std::sync::Arc;

use candle_core::{CpuStorage, Device, Var, WithDType};
use dac_core::optim::AdamHyper;
use dac_core::{Backend, MlpSpec, Real};

use layout::Layout;
pub use layout::{CandleParams, CandleTape};

/// Scalars the candle backend computes in (`f32` and `f64`).
pub trait CandleScalar: Real + WithDType + candle_core::FloatDType {
    /// The elements of a CPU storage of this dtype.
    fn cpu_slice(s: &CpuStorage) -> Option<&[Self]>;
    /// The elements of a CPU storage of this dtype, mutably.
    fn cpu_slice_mut(s: &mut CpuStorage) -> Option<&mut [Self]>;
}

impl CandleScalar for f32 {
    fn cpu_slice(s: &CpuStorage) -> Option<&[f32]> {
        match s {
            CpuStorage::F32(v) => Some(v),
            _ => None,
        }
    }
    fn cpu_slice_mut(s: &mut CpuStorage) -> Option<&mut [f32]> {
        match s {
            CpuStorage::F32(v) => Some(v),
            _ => None,
        }
    }
}

impl CandleScalar for f64 {
    fn cpu_slice(s: &CpuStorage) -> Option<&[f64]> {
        match s {
            CpuStorage::F64(v) => Some(v),
            _ => None,
        }
    }
    fn cpu_slice_mut(s: &mut CpuStorage) -> Option<&mut [f64]> {
        match s {
            CpuStorage::F64(v) => Some(v),
            _ => None,
        }
    }
}

/// How [`Candle`] computes the MLP's vector-Jacobian product.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Vjp {
    /// Hand-written in candle ops from the activations the forward pass
    /// saved; computes only the gradients asked for.
    #[default]
    Manual,
    /// candle's autograd: `backward()` on `sum(output * grad_output)`,
    /// parameters and input as `Var` leaves. Always computes every gradient.
    Autograd,
}

/// The candle backend. `T` is `f32` for training, `f64` for gradient checks.
#[derive(Clone, Debug)]
pub struct Candle<T = f32> {
    device: Device,
    vjp: Vjp,
    fused: bool,
    _scalar: PhantomData<fn() -> T>,
}

/// Panics with the candle error; the Backend interface is infallible, and
/// every failure here is a shape or device bug.
#[track_caller]
fn ok<R>(r: candle_core::Result<R>) -> R {
    match r {
        Ok(v) => v,
        Err(e) => panic!("candle backend: {e}"),
    }
}

impl<T: CandleScalar> Candle<T> {
    /// A backend on `device`, with the default [`Vjp::Manual`] and fused
    /// CPU parameter updates.
    pub fn new(device: Device) -> Self {
        Self {
            device,
            vjp: Vjp::default(),
            fused: true,
            _scalar: PhantomData,
        }
    }

    /// The CPU backend. candle's matmuls use `RAYON_NUM_THREADS` threads
    /// (default: all cores); element-wise ops run on the calling thread.
    pub fn cpu() -> Self {
        Self::new(Device::Cpu)
    }

    /// A backend on CUDA device `ordinal` (requires the `cuda` feature).
    #[cfg(feature = "cuda")]
    pub fn cuda(ordinal: usize) -> candle_core::Result<Self> {
        Ok(Self::new(Device::new_cuda(ordinal)?))
    }

    /// Chooses how the MLP VJP is computed.
    pub fn with_vjp(mut self, vjp: Vjp) -> Self {
        self.vjp = vjp;
        self
    }

    /// Whether Adam, Polyak and zeroing use the fused in-place CPU kernels
    /// (default `true`; ignored off the CPU). `false` writes them as candle
    /// ops, for comparison.
    pub fn with_fused_updates(mut self, fused: bool) -> Self {
        self.fused = fused;
        self
    }

    /// The device computed on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The VJP mode.
    pub fn vjp(&self) -> Vjp {
        self.vjp
    }

    fn use_fused(&self) -> bool {
        self.fused && self.device.is_cpu()
    }
}

impl<T: CandleScalar> Default for Candle<T> {
    /// The CPU backend.
    fn default() -> Self {
        Self::cpu()
    }
}

impl<T: CandleScalar> Backend for Candle<T> {
    type Scalar = T;
    type Params = CandleParams<T>;
    type Tape = CandleTape<T>;

    fn name(&self) -> &'static str {
        "candle"
    }

    fn params_from_host(&self, spec: &MlpSpec, values: &[T]) -> CandleParams<T> {
        assert_eq!(values.len(), spec.num_params(), "params_from_host: length");
        let layout = Arc::new(Layout::new(spec));
        let tensors = layout
            .tensors
            .iter()
            .map(|(off, shape)| {
                let n: usize = shape.iter().product();
                ok(Var::from_slice(
                    &values[*off..off + n],
                    shape.as_slice(),
                    &self.device,
                ))
                .into_inner()
            })
            .collect();
        CandleParams {
            layout,
            tensors,
            _scalar: PhantomData,
        }
    }

    fn params_to_host(&self, params: &CandleParams<T>, out: &mut [T]) {
        assert_eq!(
            out.len(),
            params.layout.spec.num_params(),
            "params_to_host: length"
        );
        for (t, (off, shape)) in params.tensors.iter().zip(&params.layout.tensors) {
            let n: usize = shape.iter().product();
            self.host(t, &mut out[*off..off + n]);
        }
    }

    fn spec<'a>(&self, params: &'a CandleParams<T>) -> &'a MlpSpec {
        &params.layout.spec
    }

    fn zeros_like(&self, params: &CandleParams<T>) -> CandleParams<T> {
        CandleParams {
            layout: Arc::clone(&params.layout),
            tensors: params
                .layout
                .tensors
                .iter()
                .map(|(_, shape)| {
                    ok(Var::zeros(shape.as_slice(), T::DTYPE, &self.device)).into_inner()
                })
                .collect(),
            _scalar: PhantomData,
        }
    }

    fn new_tape(&self, spec: &MlpSpec) -> CandleTape<T> {
        CandleTape {
            layout: Arc::new(Layout::new(spec)),
            batch: 0,
            vjp: self.vjp,
            input: None,
            out: None,
            output: Vec::new(),
            acts: Vec::new(),
            xhat: Vec::new(),
            rstd: Vec::new(),
        }
    }

    fn mlp_forward<'t>(
        &self,
        params: &CandleParams<T>,
        input: &[T],
        batch: usize,
        tape: &'t mut CandleTape<T>,
    ) -> &'t [T] {
        self.forward_pass(params, input, batch, tape)
    }

    fn tape_output<'t>(&self, tape: &'t CandleTape<T>) -> &'t [T] {
        &tape.output
    }

    fn mlp_backward(
        &self,
        params: &CandleParams<T>,
        tape: &mut CandleTape<T>,
        grad_output: &[T],
        param_grads: Option<&mut CandleParams<T>>,
        input_grad: Option<&mut [T]>,
    ) {
        self.backward_pass(params, tape, grad_output, param_grads, input_grad);
    }

    fn adam_step(
        &self,
        params: &mut CandleParams<T>,
        grads: &CandleParams<T>,
        m: &mut CandleParams<T>,
        v: &mut CandleParams<T>,
        hyper: &AdamHyper,
        t: u64,
    ) {
        self.adam_pass(params, grads, m, v, hyper, t);
    }

    fn polyak(&self, source: &CandleParams<T>, target: &mut CandleParams<T>, rate: T) {
        self.polyak_pass(source, target, rate);
    }

    fn fill_zero(&self, params: &mut CandleParams<T>) {
        self.fill_zero_pass(params);
    }
}
