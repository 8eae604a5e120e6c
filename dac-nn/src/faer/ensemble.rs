//! The passes over a whole ensemble: every member's forward pass or VJP
//! spread over the backend's threads (one member per thread, or all threads
//! on each member in turn), the MLP's or BroNet's per member.

use std::ops::Range;

use super::layer::InputGrad;
use super::layout::FaerParams;
use super::pool::Team;
use super::tape::{FaerTape, MemberPass, RowBuf};
use super::{Faer, FaerScalar, bronet, kernels, mlp};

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

    /// [`dac_core::Backend::mlp_forward`]: every member's forward pass of
    /// `input` `[batch, input]` into the tape's output.
    pub(super) fn ensemble_forward<'t>(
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
                mlp::member_forward(m, oe, team);
            }
        });
        &tape.output
    }

    /// [`dac_core::Backend::mlp_backward`]: every member's VJP, the members'
    /// input gradients summed in member order; `input_grad`, when given,
    /// receives the columns `cols` of the input gradient
    /// `[batch, cols.len()]`.
    pub(super) fn ensemble_backward(
        &self,
        params: &FaerParams<T>,
        tape: &mut FaerTape<T>,
        grad_output: &[T],
        param_grads: Option<&mut FaerParams<T>>,
        input_grad: Option<(&mut [T], Range<usize>)>,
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
        let gin0 = input_grad.map(|(g, cols)| {
            assert!(
                cols.end <= spec.input,
                "mlp_backward: input columns past the input"
            );
            assert_eq!(
                g.len(),
                batch * cols.len(),
                "mlp_backward: input_grad length"
            );
            InputGrad {
                buf: RowBuf::of(g),
                first: cols.start,
                cols: cols.len(),
            }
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
                (Some(g), _) => Some(g.into_buf(members[e].views.gin)),
            };
            let go = &grad_output[e * out_len..(e + 1) * out_len];
            let m = MemberPass::of(lay, p, input, batch, members, e);
            let g = member_grads(e);
            if residual {
                bronet::member_backward(m, go, g, gi, team);
            } else {
                mlp::member_backward(m, go, g, gi, team);
            }
        });
        if let Some(g) = gin0 {
            let in_len = batch * g.cols;
            // SAFETY: the passes are done; this is the caller's exclusive slice.
            let gi = unsafe { g.buf.range_mut(0..in_len) };
            for m in &tape.members[1..] {
                kernels::add_assign(gi, &m.gin[..in_len]);
            }
        }
    }
}
