//! The forward pass in candle ops: every dense layer one batched matmul over
//! the ensemble, every LayerNorm one reduction over the last dimension.

use candle_core::{Tensor, Var};
use dac_core::backend::LAYER_NORM_EPS;

use super::layout::{CandleParams, CandleTape, Layout};
use super::{Candle, CandleScalar, Vjp, ok};

impl<T: CandleScalar> Candle<T> {
    /// `t`'s elements into `out`.
    pub(super) fn host(&self, t: &Tensor, out: &mut [T]) {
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

    /// [`dac_core::Backend::mlp_forward`]: the pass recorded for the
    /// backend's VJP mode, its output copied to the host.
    pub(super) fn forward_pass<'t>(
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
}
