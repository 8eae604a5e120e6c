//! The conformance suite every backend passes, written once over
//! [`dac_core::Backend`] and instantiated (by the `conformance!` macro) for
//! `Faer`, `Candle` with its hand-written VJP and `Candle` with candle's
//! autograd.
//!
//! * every VJP (MLP with and without LayerNorm, ensembles, no hidden layer,
//!   batch 1) against a fourth-order central finite difference in f64, with
//!   respect to every parameter and every input coordinate: element-wise
//!   `|analytic - fd| / max(|analytic|, |fd|, 1e-6) < 1e-4`, plus a random
//!   directional derivative;
//! * the same for BroNets ([`MlpSpec::bronet`]: residual blocks with
//!   LayerNorm, no blocks, width >= 16, an ensemble), and a head whose bias
//!   is held at zero gets a zero bias gradient and otherwise the same ones;
//! * skipping a gradient leaves the other unchanged, and gradients
//!   overwrite their buffers; the input gradient of a few columns is those
//!   columns of the whole one; the tape keeps the last forward's output;
//! * the canonical layout round trips exactly, and parameters of one
//!   backend load into another unchanged;
//! * Adam and AdamW are exactly `dac_core::optim::adam_update`, Polyak exactly
//!   `polyak_update`, and zeroing zeroes.
//!
//! Cross-backend parity of forward passes, gradients and whole agents is in
//! `parity.rs`.

mod common;

use common::gradcheck::{
    Problem, assert_grads, checker_rejects_a_perturbed_gradient, skipping_and_overwrite,
};
use common::{Rng, spec};
use dac_core::optim::{AdamHyper, adam_update, polyak_update};
use dac_core::{Backend, MlpSpec};

/// The canonical layout round trips exactly, and tensor by tensor: the
/// value at `offset + ((e * in) + i) * out + o` is `weight[e, i, o]`.
pub fn layout_round_trip<B: Backend<Scalar = f64>>(be: &B) {
    for s in [
        spec(2, 3, &[4, 5], 2, true),
        spec(1, 3, &[4], 6, false),
        spec(3, 2, &[], 1, false),
    ] {
        let v: Vec<f64> = (0..s.num_params()).map(|i| i as f64 * 0.01 - 1.0).collect();
        let p = be.params_from_host(&s, &v);
        assert_eq!(be.spec(&p), &s);
        let mut out = vec![0.0; v.len()];
        be.params_to_host(&p, &mut out);
        assert_eq!(v, out);
        // Only the first layer's weight set: the output is then that
        // layer's product, which pins the weight's orientation.
        let mut probe = vec![0.0; s.num_params()];
        let t0 = &s.tensors()[0];
        for (j, x) in probe[t0.offset..t0.offset + t0.len()]
            .iter_mut()
            .enumerate()
        {
            *x = j as f64;
        }
        if s.hidden.is_empty() {
            let p = be.params_from_host(&s, &probe);
            let mut tape = be.new_tape(&s);
            let x: Vec<f64> = (0..s.input).map(|i| (i + 1) as f64).collect();
            let y = be.mlp_forward(&p, &x, 1, &mut tape).to_vec();
            for e in 0..s.ensemble {
                for o in 0..s.output {
                    let want: f64 = (0..s.input)
                        .map(|i| x[i] * ((e * s.input + i) * s.output + o) as f64)
                        .sum();
                    assert_eq!(y[e * s.output + o], want);
                }
            }
        }
        let z = be.zeros_like(&p);
        be.params_to_host(&z, &mut out);
        assert!(out.iter().all(|&x| x == 0.0));
    }
}

/// The input gradient of a few columns (the action's, for an actor's loss
/// through the critic) is those columns of the whole input gradient: to
/// round-off for the plain MLP (two members, and three: a row split on two
/// threads) and BroNet; every column at once, bit for bit. A wrongly offset
/// weight block or a member left out of the sum moves them far past it.
pub fn input_columns_of_the_whole_gradient<B: Backend<Scalar = f64>>(be: &B) {
    for s in [
        spec(2, 23, &[64, 64], 1, true),
        spec(3, 9, &[16], 4, false),
        MlpSpec::bronet(2, 23, 32, 1, 5),
    ] {
        let mut rng = Rng::new(5);
        let theta = common::init_params::<f64>(&s, &mut rng);
        let batch = 37;
        let x: Vec<f64> = rng.vec(batch * s.input, 1.0);
        let r: Vec<f64> = rng.vec(s.ensemble * batch * s.output, 1.0);
        let p = be.params_from_host(&s, &theta);
        let mut tape = be.new_tape(&s);
        be.mlp_forward(&p, &x, batch, &mut tape);
        let mut full = vec![0.0; x.len()];
        be.mlp_backward(&p, &mut tape, &r, None, Some(&mut full));
        for cols in [s.input - 6..s.input, 0..4, 2..3, 0..s.input] {
            let mut got = vec![f64::NAN; batch * cols.len()];
            be.mlp_backward_input_cols(&p, &mut tape, &r, cols.clone(), &mut got);
            let want: Vec<f64> = full
                .chunks_exact(s.input)
                .flat_map(|row| row[cols.clone()].to_vec())
                .collect();
            if cols.len() == s.input {
                assert_eq!(got, want, "{s:?}, every column");
                continue;
            }
            let scale = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let d = got
                .iter()
                .zip(&want)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(d / scale < 1e-12, "{s:?} {cols:?}: {:.2e}", d / scale);
        }
    }
}

/// `tape_output` is the last forward pass's output, as `mlp_forward`
/// returned it, for a tape reused across batch sizes too, and a VJP leaves
/// it as it was.
pub fn tape_output_is_the_last_forward<B: Backend<Scalar = f64>>(be: &B) {
    let s = spec(2, 5, &[7], 3, true);
    let mut rng = Rng::new(9);
    let p = be.params_from_host(&s, &common::init_params::<f64>(&s, &mut rng));
    let mut tape = be.new_tape(&s);
    for batch in [6, 2] {
        let x: Vec<f64> = rng.vec(batch * s.input, 1.0);
        let y = be.mlp_forward(&p, &x, batch, &mut tape).to_vec();
        assert_eq!(be.tape_output(&tape), &y[..], "batch {batch}");
        let r: Vec<f64> = rng.vec(y.len(), 1.0);
        let mut gx = vec![0.0; x.len()];
        be.mlp_backward(&p, &mut tape, &r, None, Some(&mut gx));
        assert_eq!(
            be.tape_output(&tape),
            &y[..],
            "batch {batch}, after the VJP"
        );
    }
}

/// Adam, Polyak and zeroing against dac-core's host formulas, bit for bit.
pub fn updates_match_host_formulas<B: Backend<Scalar = f64>>(be: &B) {
    updates_match_with(
        be,
        &AdamHyper {
            lr: 1e-2,
            ..AdamHyper::NETWORK
        },
    );
    // AdamW (a decay large enough to matter in 5 steps).
    updates_match_with(
        be,
        &AdamHyper {
            lr: 1e-2,
            weight_decay: 0.5,
            ..AdamHyper::NETWORK
        },
    );
}

fn updates_match_with<B: Backend<Scalar = f64>>(be: &B, hyper: &AdamHyper) {
    let hyper = *hyper;
    let s = spec(2, 3, &[4], 2, true);
    let n = s.num_params();
    let mut rng = Rng::new(5);
    let theta: Vec<f64> = rng.vec(n, 1.0);
    let mut p = be.params_from_host(&s, &theta);
    let (mut m, mut v) = (be.zeros_like(&p), be.zeros_like(&p));
    let mut tgt = be.params_from_host(&s, &rng.vec::<f64>(n, 1.0));
    let mut tgt_host = vec![0.0; n];
    be.params_to_host(&tgt, &mut tgt_host);
    let (mut ph, mut mh, mut vh) = (theta.clone(), vec![0.0; n], vec![0.0; n]);
    for t in 1..=5 {
        let g: Vec<f64> = rng.vec(n, 1.0);
        let gp = be.params_from_host(&s, &g);
        be.adam_step(&mut p, &gp, &mut m, &mut v, &hyper, t);
        adam_update(&mut ph, &g, &mut mh, &mut vh, &hyper, t);
        be.polyak(&p, &mut tgt, 0.3);
        polyak_update(&ph, &mut tgt_host, 0.3);
    }
    let mut out = vec![0.0; n];
    be.params_to_host(&p, &mut out);
    assert_eq!(out, ph, "adam params");
    be.params_to_host(&m, &mut out);
    assert_eq!(out, mh, "adam first moment");
    be.params_to_host(&v, &mut out);
    assert_eq!(out, vh, "adam second moment");
    be.params_to_host(&tgt, &mut out);
    assert_eq!(out, tgt_host, "polyak");
    // A hard copy, then the source moves on: the target keeps the copy.
    be.polyak(&p, &mut tgt, 1.0);
    let gp = be.params_from_host(&s, &vec![1.0; n]);
    be.adam_step(&mut p, &gp, &mut m, &mut v, &hyper, 6);
    be.params_to_host(&tgt, &mut out);
    assert_eq!(out, ph, "hard copy is a copy, not an alias");
    be.fill_zero(&mut m);
    be.params_to_host(&m, &mut out);
    assert!(out.iter().all(|&x| x == 0.0));
}

/// A head whose bias is held at zero (`output_bias = false`): the same
/// gradients as with a bias, except the head bias's, which is zero.
pub fn held_output_bias<B: Backend<Scalar = f64>>(be: &B) {
    let with = MlpSpec::bronet(2, 5, 6, 1, 3);
    let without = MlpSpec {
        output_bias: false,
        ..with.clone()
    };
    let mut pb = Problem::new(with.clone(), 4, 31);
    let bias = with
        .tensors()
        .into_iter()
        .find(|t| t.name == format!("layer{}.bias", with.layers() - 1))
        .unwrap();
    for x in &mut pb.theta[bias.offset..bias.offset + bias.len()] {
        *x = 0.0;
    }
    let (g_with, gx_with) = pb.analytic(be);
    pb.spec = without;
    let (g_without, gx_without) = pb.analytic(be);
    assert_eq!(gx_with, gx_without, "input gradient");
    for (i, (a, b)) in g_with.iter().zip(&g_without).enumerate() {
        if (bias.offset..bias.offset + bias.len()).contains(&i) {
            assert_eq!(*b, 0.0, "held bias gradient");
            assert!(*a != 0.0, "the bias gradient with a bias is not zero");
        } else {
            assert_eq!(a, b, "gradient {i}");
        }
    }
}

/// Loads each backend's parameters into the other through the canonical
/// layout: identical forward outputs on the same input (f64, to round-off).
pub fn forward_agrees<A, B>(a: &A, b: &B)
where
    A: Backend<Scalar = f64>,
    B: Backend<Scalar = f64>,
{
    forward_agrees_on(a, b, spec(2, 5, &[7, 9], 3, true));
}

/// [`forward_agrees`] for a given shape.
pub fn forward_agrees_on<A, B>(a: &A, b: &B, s: MlpSpec)
where
    A: Backend<Scalar = f64>,
    B: Backend<Scalar = f64>,
{
    let pb = Problem::new(s, 4, 21);
    let (pa, pbk) = (
        a.params_from_host(&pb.spec, &pb.theta),
        b.params_from_host(&pb.spec, &pb.theta),
    );
    let (mut ta, mut tb) = (a.new_tape(&pb.spec), b.new_tape(&pb.spec));
    let ya = a.mlp_forward(&pa, &pb.x, pb.batch, &mut ta).to_vec();
    let yb = b.mlp_forward(&pbk, &pb.x, pb.batch, &mut tb).to_vec();
    for (x, y) in ya.iter().zip(&yb) {
        assert!((x - y).abs() < 1e-12, "{x} vs {y}");
    }
}

macro_rules! conformance {
    ($name:ident, $backend:expr) => {
        mod $name {
            use super::*;

            #[test]
            fn mlp_without_layer_norm() {
                assert_grads(&$backend, spec(1, 5, &[7, 9], 3, false), 4, 1);
            }
            #[test]
            fn mlp_with_layer_norm() {
                assert_grads(&$backend, spec(1, 5, &[7, 9], 3, true), 4, 2);
            }
            #[test]
            fn ensemble_of_two_with_layer_norm() {
                assert_grads(&$backend, spec(2, 5, &[7, 9], 3, true), 3, 3);
            }
            #[test]
            fn ensemble_of_three_without_layer_norm() {
                assert_grads(&$backend, spec(3, 5, &[7, 9], 3, false), 3, 4);
            }
            #[test]
            fn critic_shaped_ensemble_batch_one() {
                assert_grads(&$backend, spec(2, 4, &[6], 1, true), 1, 6);
            }
            #[test]
            fn wider_layers_scalar_output() {
                assert_grads(&$backend, spec(2, 5, &[33, 18], 1, true), 5, 7);
            }
            #[test]
            fn no_hidden_layer() {
                assert_grads(&$backend, spec(2, 5, &[], 3, false), 3, 8);
            }
            #[test]
            fn bronet_two_blocks_ensemble() {
                assert_grads(&$backend, MlpSpec::bronet(2, 5, 8, 2, 3), 3, 41);
            }
            #[test]
            fn bronet_no_block_batch_one() {
                assert_grads(&$backend, MlpSpec::bronet(1, 4, 6, 0, 2), 1, 42);
            }
            #[test]
            fn bronet_wide_one_block() {
                assert_grads(&$backend, MlpSpec::bronet(2, 5, 20, 1, 1), 5, 43);
            }
            #[test]
            fn bronet_held_output_bias() {
                held_output_bias(&$backend);
            }
            #[test]
            fn bronet_forward_agrees_with_faer() {
                forward_agrees_on(
                    &dac_nn::Faer::<f64>::new(1),
                    &$backend,
                    MlpSpec::bronet(2, 5, 7, 2, 3),
                );
            }
            #[test]
            fn checker_rejects_a_wrong_gradient() {
                checker_rejects_a_perturbed_gradient(&$backend);
            }
            #[test]
            fn skipping_gradients_and_overwriting() {
                skipping_and_overwrite(&$backend);
            }
            #[test]
            fn input_columns_are_the_whole_gradients_columns() {
                input_columns_of_the_whole_gradient(&$backend);
            }
            #[test]
            fn tape_output_is_the_last_forwards() {
                tape_output_is_the_last_forward(&$backend);
            }
            #[test]
            fn canonical_layout_round_trips() {
                layout_round_trip(&$backend);
            }
            #[test]
            fn adam_polyak_zero_match_host_formulas() {
                updates_match_host_formulas(&$backend);
            }
            #[test]
            fn forward_agrees_with_faer() {
                forward_agrees(&dac_nn::Faer::<f64>::new(1), &$backend);
            }
        }
    };
}

conformance!(faer, dac_nn::Faer::<f64>::new(1));
conformance!(
    faer_two_threads,
    dac_nn::Faer::<f64>::new(2).with_min_parallel_macs(0)
);
conformance!(candle_manual, dac_nn::Candle::<f64>::cpu());
conformance!(
    candle_autograd,
    dac_nn::Candle::<f64>::cpu().with_vjp(dac_nn::Vjp::Autograd)
);
conformance!(
    candle_unfused_updates,
    dac_nn::Candle::<f64>::cpu().with_fused_updates(false)
);
