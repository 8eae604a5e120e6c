//! The multiply-adds of the products the backend has run: what the update
//! benchmarks divide by the time to get an update's FLOP/s, counted from
//! the passes themselves so that any algorithm is measured without a
//! formula of its own.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use super::layout::Layout;

/// A shared count of multiply-adds ([`crate::Faer::mac_counter`]): one
/// relaxed atomic add per pass, readable after the backend has moved into
/// an agent.
#[derive(Clone, Debug, Default)]
pub struct MacCounter(Arc<AtomicU64>);

impl MacCounter {
    /// The multiply-adds counted so far.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }

    pub(super) fn add(&self, macs: usize) {
        self.0.fetch_add(macs as u64, Ordering::Relaxed);
    }
}

/// Multiply-adds of a forward pass of `layout`'s network over `batch`
/// rows: every layer's `x W`, all members. Reads the layout's counts, so a
/// pass allocates nothing for it.
pub(super) fn forward(layout: &Layout, batch: usize) -> usize {
    layout.spec.ensemble * batch * layout.macs_per_row
}

/// Multiply-adds of a VJP over `batch` rows: the weight gradients `x^T du`
/// of every layer when asked for, and the input gradients `du W^T` of
/// every layer but the first, whose input gradient is computed only when
/// asked for, and then only for the `input_cols` columns asked for.
pub(super) fn backward(
    layout: &Layout,
    batch: usize,
    weights: bool,
    input_cols: Option<usize>,
) -> usize {
    let all = forward(layout, batch);
    let l0 = &layout.layers[0];
    let first_per_col = layout.spec.ensemble * batch * l0.fan_out;
    let mut macs = all - first_per_col * l0.fan_in;
    if weights {
        macs += all;
    }
    if let Some(cols) = input_cols {
        macs += first_per_col * cols;
    }
    macs
}

#[cfg(test)]
mod tests {
    use dac_core::{Backend, MlpSpec};

    use crate::Faer;

    /// The counter fires on each pass with the products that pass runs:
    /// a forward pass, a VJP into the weights (no input gradient), a VJP
    /// to the input only, and both.
    #[test]
    fn each_pass_adds_its_products() {
        let spec = MlpSpec {
            ensemble: 2,
            input: 5,
            hidden: vec![7, 3],
            output: 1,
            layer_norm: true,
            residual: false,
            output_bias: true,
        };
        let b = Faer::<f64>::new(1);
        let macs = b.mac_counter();
        let params = b.params_from_host(&spec, &vec![0.1; spec.num_params()]);
        let mut grads = b.zeros_like(&params);
        let mut tape = b.new_tape(&spec);
        let batch = 4;
        let input = vec![0.5; batch * spec.input];
        // x W per member: 5*7 + 7*3 + 3*1 = 59 multiply-adds a row.
        let (all, first) = (2 * batch * 59, 2 * batch * 35);
        b.mlp_forward(&params, &input, batch, &mut tape);
        assert_eq!(macs.get(), all as u64);
        let grad_out = vec![1.0; spec.ensemble * batch];
        let mut counted = |weights: bool, input_grad: bool, want: usize| {
            b.mlp_forward(&params, &input, batch, &mut tape);
            let start = macs.get();
            let mut dx = vec![0.0; batch * spec.input];
            b.mlp_backward(
                &params,
                &mut tape,
                &grad_out,
                weights.then_some(&mut grads),
                input_grad.then_some(&mut dx[..]),
            );
            assert_eq!(macs.get() - start, want as u64, "{weights} {input_grad}");
        };
        counted(true, false, 2 * all - first);
        counted(false, true, all);
        counted(true, true, 2 * all);
        // The input gradient's columns 3..5 alone: 2 of the 5 columns of
        // the first layer's `du W^T`.
        b.mlp_forward(&params, &input, batch, &mut tape);
        let start = macs.get();
        let mut dx = vec![0.0; batch * 2];
        b.mlp_backward_input_cols(&params, &mut tape, &grad_out, 3..5, &mut dx);
        assert_eq!(macs.get() - start, (all - first + first / 5 * 2) as u64);
    }
}
