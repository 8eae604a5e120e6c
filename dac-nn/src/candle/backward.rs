//! The VJP: hand-written in candle ops ([`Vjp::Manual`], the MLP's and
//! BroNet's) or candle's autograd ([`Vjp::Autograd`]), and the gradients
//! written back into the caller's buffers.

use candle_core::Tensor;

use super::layout::{CandleParams, CandleTape};
use super::{Candle, CandleScalar, Vjp, ok};

impl<T: CandleScalar> Candle<T> {
    /// [`dac_core::Backend::mlp_backward`].
    pub(super) fn backward_pass(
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
        let (grads, gin) = self.vjp_tensors(
            params,
            tape,
            gout,
            param_grads.is_some(),
            input_grad.is_some(),
        );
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

    /// The parameter and input gradients (`None`: not computed, or not
    /// depended on) by the VJP the tape was recorded for.
    #[allow(clippy::type_complexity)]
    fn vjp_tensors(
        &self,
        params: &CandleParams<T>,
        tape: &CandleTape<T>,
        gout: Tensor,
        want_params: bool,
        want_input: bool,
    ) -> (Vec<Option<Tensor>>, Option<Tensor>) {
        let spec = &params.layout.spec;
        match tape.vjp {
            Vjp::Manual if spec.residual => ok(self.manual_backward_bronet(
                &params.tensors,
                tape,
                gout,
                want_params,
                want_input,
            )),
            Vjp::Manual => {
                ok(self.manual_backward(&params.tensors, tape, gout, want_params, want_input))
            }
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
        }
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
                    ln_input_grad(&dy, xhat, rstd, &params[s], (e, fi))?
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
            ln_input_grad(&dy, xhat, rstd, &params[s], (e, fo))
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
}

/// LayerNorm's VJP from dL/d(its output) `dy` to dL/d(its input), from the
/// saved normalised input `xhat` and `rstd` and its `scale`, for `(ensemble,
/// width)`.
fn ln_input_grad(
    dy: &Tensor,
    xhat: &Tensor,
    rstd: &Tensor,
    scale: &Tensor,
    (e, width): (usize, usize),
) -> candle_core::Result<Tensor> {
    let dxh = dy.broadcast_mul(&scale.detach().reshape((e, 1, width))?)?;
    let m1 = dxh.mean_keepdim(2)?;
    let m2 = (&dxh * xhat)?.mean_keepdim(2)?;
    dxh.broadcast_sub(&m1)?
        .sub(&xhat.broadcast_mul(&m2)?)?
        .broadcast_mul(rstd)
}
