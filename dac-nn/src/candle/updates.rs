//! Adam, Polyak and zeroing: fused in-place CPU kernels (one pass, no
//! allocation), or the same arithmetic in candle ops elsewhere.

use std::marker::PhantomData;

use candle_core::{Tensor, Var};
use dac_core::optim::AdamHyper;

use super::layout::CandleParams;
use super::{Candle, CandleScalar, kernels, ok};

impl<T: CandleScalar> Candle<T> {
    /// `t <- new` for a parameter-like tensor: in place for variables (so
    /// they stay graph leaves), a fresh handle otherwise.
    fn assign(t: &mut Tensor, new: Tensor) {
        if t.is_variable() {
            ok(ok(Var::from_tensor(t)).set(&new));
        } else {
            *t = new.detach();
        }
    }

    /// [`dac_core::Backend::adam_step`].
    pub(super) fn adam_pass(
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

    /// [`dac_core::Backend::polyak`].
    pub(super) fn polyak_pass(
        &self,
        source: &CandleParams<T>,
        target: &mut CandleParams<T>,
        rate: T,
    ) {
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

    /// [`dac_core::Backend::fill_zero`].
    pub(super) fn fill_zero_pass(&self, params: &mut CandleParams<T>) {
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
    use dac_core::{Backend, MlpSpec};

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
