//! VJPs against central finite differences in f64.
//!
//! Loss `L = sum(output * R)` for a fixed random `R`. Every parameter and
//! every input coordinate is checked element-wise with
//! `|analytic - fd| / max(|analytic|, |fd|, FLOOR) < 1e-4`, `FLOOR = 1e-6`
//! (fourth-order central stencil, step `1e-4`: truncation ~1e-16 and
//! round-off ~1e-12, far below the tolerance even at the floor).
//! On top, a random projection `<grad, v>` is compared against the
//! directional FD of `L` along `v`.
//!
//! The checks are `common::gradcheck`'s (conformance.rs runs them on every
//! backend); here they run on faer with its passes split among threads, the
//! suite the mutation check runs for dac-nn.

mod common;

use common::gradcheck::{
    assert_grads, checker_rejects_a_perturbed_gradient, skipping_and_overwrite,
};
use common::spec;
use dac_core::MlpSpec;
use dac_nn::Faer;

/// [`assert_grads`] on the faer backend with `threads` threads, every pass
/// split among them however small.
fn check(spec: MlpSpec, batch: usize, seed: u64, threads: usize) {
    let be = Faer::<f64>::new(threads).with_min_parallel_macs(0);
    assert_grads(&be, spec, batch, seed);
}

#[test]
fn mlp_without_layer_norm() {
    check(spec(1, 5, &[7, 9], 3, false), 4, 1, 1);
}

#[test]
fn mlp_with_layer_norm() {
    check(spec(1, 5, &[7, 9], 3, true), 4, 2, 1);
}

#[test]
fn ensemble_of_two_with_layer_norm() {
    check(spec(2, 5, &[7, 9], 3, true), 3, 3, 1);
}

#[test]
fn ensemble_of_two_without_layer_norm() {
    check(spec(2, 5, &[7, 9], 3, false), 3, 4, 1);
}

#[test]
fn ensemble_of_three_parallel() {
    // Three members on two threads: member 2 shares thread 0 with member 0.
    check(spec(3, 5, &[7, 9], 3, true), 3, 5, 2);
}

#[test]
fn batch_one_single_hidden_layer() {
    check(spec(2, 4, &[6], 2, true), 1, 6, 1);
}

#[test]
fn scalar_output_wider_layers() {
    // Width >= 16 exercises the multi-accumulator reductions' main loop.
    check(spec(2, 5, &[33, 18], 1, true), 5, 7, 2);
}

#[test]
fn no_hidden_layer() {
    check(spec(2, 5, &[], 3, false), 3, 8, 1);
}

/// The checker itself must reject a wrong gradient.
#[test]
fn checker_rejects_a_perturbed_gradient_on_faer() {
    checker_rejects_a_perturbed_gradient(&Faer::<f64>::new(1));
}

/// Without weight gradients the input gradient is unchanged, and the
/// gradients overwrite (do not accumulate into) their buffers.
#[test]
fn skipping_weight_grads_and_overwrite_semantics() {
    skipping_and_overwrite(&Faer::<f64>::new(1));
}
