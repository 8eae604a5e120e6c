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

mod kernels;

/// The candle-core this backend is built on, for callers that build
/// devices or tensors of their own (e.g. independent autograd checks).
pub use candle_core;

use std::marker::PhantomData;
use std::sync::Arc;

use candle_core::{CpuStorage, Device, Tensor, Var, WithDType};
use dac_core::backend::LAYER_NORM_EPS;
use dac_core::optim::AdamHyper;
use dac_core::{Backend, MlpSpec, Real};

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

/// Indices of one dense layer's tensors in the canonical list.
#[derive(Clone, Debug, PartialEq, Eq)]
struct LayerIdx {
    fan_in: usize,
    fan_out: usize,
    weight: usize,
    bias: usize,
    /// `(ln_scale, ln_shift)` for hidden layers with LayerNorm.
    ln: Option<(usize, usize)>,
}

#[derive(Clone, Debug, PartialEq, Eq)]
struct Layout {
    spec: MlpSpec,
    /// (offset, shape) of each canonical tensor.
    tensors: Vec<(usize, Vec<usize>)>,
    layers: Vec<LayerIdx>,
}

impl Layout {
    fn new(spec: &MlpSpec) -> Self {
        if let Err(e) = spec.validate() {
            panic!("{e}");
        }
        let infos = spec.tensors();
        let find = |name: String| {
            infos
                .iter()
                .position(|t| t.name == name)
                .expect("canonical tensor")
        };
        let w = spec.widths();
        let layers = (0..spec.layers())
            .map(|l| LayerIdx {
                fan_in: w[l],
                fan_out: w[l + 1],
                weight: find(format!("layer{l}.weight")),
                bias: find(format!("layer{l}.bias")),
                ln: (spec.layer_norm && l + 1 < spec.layers()).then(|| {
                    (
                        find(format!("layer{l}.ln_scale")),
                        find(format!("layer{l}.ln_shift")),
                    )
                }),
            })
            .collect();
        Self {
            spec: spec.clone(),
            tensors: infos.into_iter().map(|t| (t.offset, t.shape)).collect(),
            layers,
        }
    }
}

/// Parameters (or gradients, or Adam moments) of one [`MlpSpec`]: one candle
/// tensor per canonical tensor, in canonical order and shape.
#[derive(Clone, Debug)]
pub struct CandleParams<T> {
    layout: Arc<Layout>,
    tensors: Vec<Tensor>,
    _scalar: PhantomData<fn() -> T>,
}

impl<T> CandleParams<T> {
    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.layout.spec
    }
    /// The tensors, in the order of [`MlpSpec::tensors`].
    pub fn tensors(&self) -> &[Tensor] {
        &self.tensors
    }
}

/// What one forward pass saved for its VJP.
#[derive(Debug)]
pub struct CandleTape<T> {
    layout: Arc<Layout>,
    batch: usize,
    /// How the pass was recorded.
    vjp: Vjp,
    /// The input `[batch, input]` (a `Var` under autograd).
    input: Option<Tensor>,
    /// The output tensor `[ensemble, batch, output]` (the graph root under autograd).
    out: Option<Tensor>,
    /// The output on the host.
    output: Vec<T>,
    /// Post-ReLU activation of each hidden layer `[ensemble, batch, width]`.
    acts: Vec<Tensor>,
    /// Normalised pre-activation of each hidden layer with LayerNorm.
    xhat: Vec<Tensor>,
    /// `1 / sqrt(var + eps)` of each hidden layer with LayerNorm `[ensemble, batch, 1]`.
    rstd: Vec<Tensor>,
}

impl<T: CandleScalar> Candle<T> {
    fn host(&self, t: &Tensor, out: &mut [T]) {
        let v = ok(ok(t.flatten_all()).to_vec1::<T>());
        out.copy_from_slice(&v);
    }

    /// Forward pass over `params` (as given: variables are tracked) and
    /// `x` `[batch, input]`; saves activations into `tape` when `save`.
    fn forward_tensors(
        &self,
        lay: &Layout,
        params: &[Tensor],
        x: &Tensor,
        batch: usize,
        tape: &mut CandleTape<T>,
        save: bool,
    ) -> candle_core::Result<Tensor> {
        let e = lay.spec.ensemble;
        let nl = lay.layers.len();
        tape.acts.clear();
        tape.xhat.clear();
        tape.rstd.clear();
        let mut h = x.broadcast_as((e, batch, lay.spec.input))?;
        // BroNet: the residual stream two layers back, for the skip.
        let (mut prev, mut prev2): (Option<Tensor>, Option<Tensor>) = (None, None);
        for (l, li) in lay.layers.iter().enumerate() {
            let fo = li.fan_out;
            let z = h
                .matmul(&params[li.weight])?
                .broadcast_add(&params[li.bias].reshape((e, 1, fo))?)?;
            if l + 1 == nl {
                return Ok(z);
            }
            h = match li.ln {
                Some((s, t)) => {
                    let c = z.broadcast_sub(&z.mean_keepdim(2)?)?;
                    let rstd = c
                        .sqr()?
                        .mean_keepdim(2)?
                        .affine(1.0, LAYER_NORM_EPS)?
                        .sqrt()?
                        .recip()?;
                    let xhat = c.broadcast_mul(&rstd)?;
                    let y = xhat
                        .broadcast_mul(&params[s].reshape((e, 1, fo))?)?
                        .broadcast_add(&params[t].reshape((e, 1, fo))?)?;
                    let a = if lay.spec.is_block_end(l) {
                        (y + prev2.as_ref().expect("a block's input"))?
                    } else {
                        y.relu()?
                    };
                    if save {
                        tape.xhat.push(xhat);
                        tape.rstd.push(rstd);
                    }
                    a
                }
                None => z.relu()?,
            };
            if save {
                tape.acts.push(h.clone());
            }
            if lay.spec.residual {
                prev2 = prev.replace(h.clone());
            }
        }
        unreachable!("an MLP has an output layer")
    }

    /// The hand-written VJP (see [`Vjp::Manual`]).
    #[allow(clippy::type_complexity)]
    fn manual_backward(
        &self,
        params: &[Tensor],
        tape: &CandleTape<T>,
        gout: Tensor,
        want_params: bool,
        want_input: bool,
    ) -> candle_core::Result<(Vec<Option<Tensor>>, Option<Tensor>)> {
        let lay = &*tape.layout;
        let e = lay.spec.ensemble;
        let batch = tape.batch;
        let x = tape
            .input
            .as_ref()
            .expect("mlp_backward before mlp_forward");
        let mut grads: Vec<Option<Tensor>> = vec![None; params.len()];
        let mut du = gout;
        let mut ln_idx = tape.xhat.len();
        for (l, li) in lay.layers.iter().enumerate().rev() {
            let fi = li.fan_in;
            let w = params[li.weight].detach();
            if want_params {
                let xl = if l == 0 {
                    x.broadcast_as((e, batch, fi))?
                } else {
                    tape.acts[l - 1].clone()
                };
                grads[li.bias] = Some(du.sum(1)?);
                grads[li.weight] = Some(xl.transpose(1, 2)?.matmul(&du)?);
            }
            if l == 0 {
                let gin = if want_input {
                    Some(du.matmul(&w.transpose(1, 2)?)?.sum(0)?)
                } else {
                    None
                };
                return Ok((grads, gin));
            }
            let dx = du.matmul(&w.transpose(1, 2)?)?;
            // Through layer l-1's ReLU (and LayerNorm) to its pre-activation.
            let prev = &lay.layers[l - 1];
            let a = &tape.acts[l - 1];
            let dy = (dx * a.gt(0.0)?.to_dtype(T::DTYPE)?)?;
            du = match prev.ln {
                Some((s, t)) => {
                    ln_idx -= 1;
                    let (xhat, rstd) = (&tape.xhat[ln_idx], &tape.rstd[ln_idx]);
                    if want_params {
                        grads[s] = Some((&dy * xhat)?.sum(1)?);
                        grads[t] = Some(dy.sum(1)?);
                    }
                    let dxh = dy.broadcast_mul(&params[s].detach().reshape((e, 1, fi))?)?;
                    let m1 = dxh.mean_keepdim(2)?;
                    let m2 = (&dxh * xhat)?.mean_keepdim(2)?;
                    dxh.broadcast_sub(&m1)?
                        .sub(&xhat.broadcast_mul(&m2)?)?
                        .broadcast_mul(rstd)?
                }
                None => dy,
            };
        }
        unreachable!("an MLP has an output layer")
    }

    /// The hand-written VJP of a BroNet ([`MlpSpec::bronet`]): at each
    /// residual add the gradient goes to the skip and into the branch
    /// (LN, Dense, ReLU + LN, Dense), the two summed at the block's input.
    #[allow(clippy::type_complexity)]
    fn manual_backward_bronet(
        &self,
        params: &[Tensor],
        tape: &CandleTape<T>,
        gout: Tensor,
        want_params: bool,
        want_input: bool,
    ) -> candle_core::Result<(Vec<Option<Tensor>>, Option<Tensor>)> {
        let lay = &*tape.layout;
        let e = lay.spec.ensemble;
        let batch = tape.batch;
        let x = tape
            .input
            .as_ref()
            .expect("mlp_backward before mlp_forward");
        let layers = &lay.layers;
        let nl = layers.len();
        let mut grads: Vec<Option<Tensor>> = vec![None; params.len()];
        // Weight and bias gradients of layer `l` from its input `xl`.
        let mut dense = |l: usize, xl: &Tensor, du: &Tensor| -> candle_core::Result<()> {
            if want_params {
                let li = &layers[l];
                grads[li.bias] = Some(du.sum(1)?);
                grads[li.weight] = Some(xl.transpose(1, 2)?.matmul(du)?);
            }
            Ok(())
        };
        let dx = |l: usize, du: &Tensor| -> candle_core::Result<Tensor> {
            du.matmul(&params[layers[l].weight].detach().transpose(1, 2)?)
        };
        // LayerNorm backward of hidden layer `l` from dL/d(its LN output).
        let mut ln_grads: Vec<(usize, Tensor)> = Vec::new();
        let mut ln = |l: usize, dy: Tensor| -> candle_core::Result<Tensor> {
            let (s, t) = layers[l].ln.expect("a BroNet has LayerNorm everywhere");
            let fo = layers[l].fan_out;
            let (xhat, rstd) = (&tape.xhat[l], &tape.rstd[l]);
            if want_params {
                ln_grads.push((s, (&dy * xhat)?.sum(1)?));
                ln_grads.push((t, dy.sum(1)?));
            }
            let dxh = dy.broadcast_mul(&params[s].detach().reshape((e, 1, fo))?)?;
            let m1 = dxh.mean_keepdim(2)?;
            let m2 = (&dxh * xhat)?.mean_keepdim(2)?;
            dxh.broadcast_sub(&m1)?
                .sub(&xhat.broadcast_mul(&m2)?)?
                .broadcast_mul(rstd)
        };
        let relu = |g: Tensor, l: usize| -> candle_core::Result<Tensor> {
            g * tape.acts[l].gt(0.0)?.to_dtype(T::DTYPE)?
        };
        dense(nl - 1, &tape.acts[nl - 2], &gout)?;
        let mut g = dx(nl - 1, &gout)?;
        let mut l = nl - 2;
        while l >= 2 {
            let du = ln(l, g.clone())?;
            dense(l, &tape.acts[l - 1], &du)?;
            let du1 = ln(l - 1, relu(dx(l, &du)?, l - 1)?)?;
            dense(l - 1, &tape.acts[l - 2], &du1)?;
            g = (dx(l - 1, &du1)? + g)?;
            l -= 2;
        }
        let du0 = ln(0, relu(g, 0)?)?;
        dense(0, &x.broadcast_as((e, batch, layers[0].fan_in))?, &du0)?;
        let gin = if want_input {
            Some(dx(0, &du0)?.sum(0)?)
        } else {
            None
        };
        for (i, t) in ln_grads {
            grads[i] = Some(t);
        }
        Ok((grads, gin))
    }

    /// `t <- new` for a parameter-like tensor: in place for variables (so
    /// they stay graph leaves), a fresh handle otherwise.
    fn assign(t: &mut Tensor, new: Tensor) {
        if t.is_variable() {
            ok(ok(Var::from_tensor(t)).set(&new));
        } else {
            *t = new.detach();
        }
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
        let lay = &*params.layout;
        assert_eq!(
            tape.layout.spec, lay.spec,
            "mlp_forward: tape/params spec mismatch"
        );
        let spec = &lay.spec;
        assert_eq!(input.len(), batch * spec.input, "mlp_forward: input length");
        tape.vjp = self.vjp;
        tape.batch = batch;
        let out = match self.vjp {
            Vjp::Autograd => {
                let x = ok(Var::from_slice(input, (batch, spec.input), &self.device)).into_inner();
                let out = ok(self.forward_tensors(lay, &params.tensors, &x, batch, tape, false));
                tape.input = Some(x);
                out
            }
            Vjp::Manual => {
                // Detached parameters: no graph is built.
                let p: Vec<Tensor> = params.tensors.iter().map(Tensor::detach).collect();
                let x = ok(Tensor::from_slice(input, (batch, spec.input), &self.device));
                let out = ok(self.forward_tensors(lay, &p, &x, batch, tape, true));
                tape.input = Some(x);
                out
            }
        };
        tape.output
            .resize(spec.ensemble * batch * spec.output, T::zero());
        let host = ok(ok(out.flatten_all()).to_vec1::<T>());
        tape.output.copy_from_slice(&host);
        tape.out = Some(out);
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
        let lay = &*params.layout;
        let spec = &lay.spec;
        let batch = tape.batch;
        assert!(batch > 0, "mlp_backward before mlp_forward");
        assert_eq!(
            tape.layout.spec, *spec,
            "mlp_backward: tape/params spec mismatch"
        );
        assert_eq!(
            grad_output.len(),
            spec.ensemble * batch * spec.output,
            "mlp_backward: grad_output length"
        );
        let gout = ok(Tensor::from_slice(
            grad_output,
            (spec.ensemble, batch, spec.output),
            &self.device,
        ));
        let (grads, gin): (Vec<Option<Tensor>>, Option<Tensor>) = match tape.vjp {
            Vjp::Manual if spec.residual => ok(self.manual_backward_bronet(
                &params.tensors,
                tape,
                gout,
                param_grads.is_some(),
                input_grad.is_some(),
            )),
            Vjp::Manual => ok(self.manual_backward(
                &params.tensors,
                tape,
                gout,
                param_grads.is_some(),
                input_grad.is_some(),
            )),
            Vjp::Autograd => {
                let out = tape.out.as_ref().expect("mlp_backward before mlp_forward");
                let store = ok(ok(ok(out.mul(&gout)).sum_all()).backward());
                let grads = params
                    .tensors
                    .iter()
                    .map(|t| store.get(t).cloned())
                    .collect();
                let x = tape.input.as_ref().expect("recorded input");
                (grads, store.get(x).cloned())
            }
        };
        let mut grads = grads;
        if !spec.output_bias {
            // The head's bias is held at zero (see `MlpSpec::output_bias`).
            grads[lay.layers[lay.layers.len() - 1].bias] = None;
        }
        if let Some(pg) = param_grads {
            assert_eq!(
                pg.layout.spec, *spec,
                "mlp_backward: param_grads spec mismatch"
            );
            for ((dst, g), (_, shape)) in pg.tensors.iter_mut().zip(grads).zip(&lay.tensors) {
                *dst = match g {
                    Some(g) => g.detach(),
                    // A parameter the output does not depend on.
                    None => ok(Tensor::zeros(shape.as_slice(), T::DTYPE, &self.device)),
                };
            }
        }
        if let Some(gi) = input_grad {
            assert_eq!(
                gi.len(),
                batch * spec.input,
                "mlp_backward: input_grad length"
            );
            match gin {
                Some(g) => self.host(&g, gi),
                None => gi.fill(T::zero()),
            }
        }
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
        let n = params.tensors.len();
        assert!(
            grads.tensors.len() == n && m.tensors.len() == n && v.tensors.len() == n,
            "adam_step: shapes"
        );
        let (step, eps_hat) = hyper.corrected(t);
        let (b1, b2) = (T::of(hyper.beta1), T::of(hyper.beta2));
        let (step, eps_hat) = (T::of(step), T::of(eps_hat));
        for i in 0..n {
            let g = &grads.tensors[i];
            if self.use_fused() {
                let g = ok(g.contiguous());
                ok(m.tensors[i].inplace_op2(
                    &g,
                    &kernels::Moment {
                        decay: b1,
                        square: false,
                    },
                ));
                ok(v.tensors[i].inplace_op2(
                    &g,
                    &kernels::Moment {
                        decay: b2,
                        square: true,
                    },
                ));
                ok(params.tensors[i].inplace_op3(
                    &m.tensors[i],
                    &v.tensors[i],
                    &kernels::AdamApply {
                        step,
                        eps_hat,
                        decay: T::of(hyper.lr * hyper.weight_decay),
                    },
                ));
            } else {
                // The same arithmetic in candle ops (adam_update's order).
                let (c1, c2) = (T::one() - b1, T::one() - b2);
                let f = |x: T| x.f64();
                let mi = ok(ok(m.tensors[i].affine(f(b1), 0.0)).add(&ok(g.affine(f(c1), 0.0))));
                let vi =
                    ok(ok(v.tensors[i].affine(f(b2), 0.0))
                        .add(&ok(ok(g.affine(f(c2), 0.0)).mul(g))));
                let upd =
                    ok(ok(mi.affine(f(step), 0.0)).div(&ok(ok(vi.sqrt()).affine(1.0, f(eps_hat)))));
                let p = if hyper.weight_decay != 0.0 {
                    let decay = hyper.lr * hyper.weight_decay;
                    let x = &params.tensors[i];
                    ok(x.sub(&ok(upd.add(&ok(x.affine(decay, 0.0))))))
                } else {
                    ok(params.tensors[i].sub(&upd))
                };
                Self::assign(&mut m.tensors[i], mi);
                Self::assign(&mut v.tensors[i], vi);
                Self::assign(&mut params.tensors[i], p);
            }
        }
    }

    fn polyak(&self, source: &CandleParams<T>, target: &mut CandleParams<T>, rate: T) {
        assert_eq!(source.layout.spec, target.layout.spec, "polyak: shapes");
        for (s, t) in source.tensors.iter().zip(target.tensors.iter_mut()) {
            if self.use_fused() {
                ok(t.inplace_op2(&ok(s.contiguous()), &kernels::Polyak { rate }));
            } else {
                let new = if rate == T::one() {
                    ok(s.copy())
                } else {
                    let keep = T::one() - rate;
                    ok(ok(s.affine(rate.f64(), 0.0)).add(&ok(t.affine(keep.f64(), 0.0))))
                };
                Self::assign(t, new);
            }
        }
    }

    fn fill_zero(&self, params: &mut CandleParams<T>) {
        for t in params.tensors.iter_mut() {
            if self.use_fused() {
                ok(t.inplace_op1(&kernels::Zero::<T>(PhantomData)));
            } else {
                let z = ok(t.zeros_like());
                Self::assign(t, z);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_and_op_updates_agree() {
        let spec = MlpSpec {
            ensemble: 2,
            input: 3,
            hidden: vec![4],
            output: 2,
            layer_norm: true,
            residual: false,
            output_bias: true,
        };
        let n = spec.num_params();
        let vals: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
        let gv: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut results = Vec::new();
        for fused in [true, false] {
            let be = Candle::<f32>::cpu().with_fused_updates(fused);
            let mut p = be.params_from_host(&spec, &vals);
            let g = be.params_from_host(&spec, &gv);
            let (mut m, mut v) = (be.zeros_like(&p), be.zeros_like(&p));
            let mut tgt = be.params_from_host(&spec, &gv);
            for t in 1..=3 {
                be.adam_step(&mut p, &g, &mut m, &mut v, &AdamHyper::NETWORK, t);
                be.polyak(&p, &mut tgt, 0.25);
            }
            be.fill_zero(&mut m);
            let mut out = vec![0.0; 3 * n];
            be.params_to_host(&p, &mut out[..n]);
            be.params_to_host(&tgt, &mut out[n..2 * n]);
            be.params_to_host(&m, &mut out[2 * n..]);
            results.push(out);
        }
        assert_eq!(results[0], results[1]);
        assert!(
            results[0][2 * spec.num_params()..]
                .iter()
                .all(|&x| x == 0.0)
        );
    }
}
