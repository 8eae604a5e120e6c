//! The update benchmarks' FLOPs are counted by the faer backend as it runs
//! an update (`benches/common::update_flops`, `dac_nn::Faer::mac_counter`),
//! not written per algorithm. The counts must equal the paper-convention
//! closed forms of docs/performance.md for the updates they were written
//! for: a forward pass costs 2 FLOPs per weight and row; a VJP into the
//! weights adds every layer's weight gradient and every layer's input
//! gradient but the first's; a VJP to the input alone costs one pass, less
//! the first layer's input gradient for the columns not asked for (an
//! actor's loss asks the critic for the action's columns alone).

#[path = "../benches/common/mod.rs"]
mod common;

use common::{agent, algorithms, update_flops};
use dac_core::MlpSpec;

/// `(forward FLOPs, forward FLOPs of the first layer)` of `spec` at `batch`.
fn pass(spec: &MlpSpec, batch: u64) -> (u64, u64) {
    let w = spec.widths();
    let e = spec.ensemble as u64;
    let all: u64 = w.windows(2).map(|p| (p[0] * p[1]) as u64).sum();
    (2 * e * batch * all, 2 * e * batch * (w[0] * w[1]) as u64)
}

fn mlp(ensemble: usize, input: usize, output: usize) -> MlpSpec {
    MlpSpec {
        ensemble,
        input,
        hidden: vec![256, 256],
        output,
        layer_norm: false,
        residual: false,
        output_bias: true,
    }
}

/// The closed form of one update of `algo` at batch 256 with (256, 256)
/// networks.
fn closed_form(algo: &str, obs: usize, act: usize) -> u64 {
    let members = if algo == "redq" { 10 } else { 2 };
    let actor_out = if algo == "td3" { act } else { 2 * act };
    let (c, c1) = pass(&mlp(members, obs + act, 1), 256);
    let (a, a1) = pass(&mlp(1, obs, actor_out), 256);
    let into = |f: u64, f1: u64| 2 * f - f1;
    // The VJP to the action alone: the first layer's input gradient for the
    // action's columns of the critic's input only.
    let to_action = c - c1 + c1 / (obs + act) as u64 * act as u64;
    // pi(s') (TD3: the target actor), target Q(s', a'), Q(s, a) and its VJP.
    let critic = a + c + c + into(c, c1);
    // pi(s), Q(s, a), its VJP to a, the VJP into pi.
    let actor = a + c + to_action + into(a, a1);
    // DAC's optimistic actor: pi_c(s) and pi_o(s), then as the actor.
    let optimistic = a + actor;
    match algo {
        "dac" => critic + actor + optimistic,
        "td3" => critic + actor / 2,
        _ => critic + actor,
    }
}

#[test]
fn counted_update_flops_equal_the_closed_forms() {
    for (obs, act) in [(17, 6), (67, 21)] {
        for name in ["dac", "sac", "td3", "redq"] {
            let algo = *algorithms().iter().find(|a| a.name() == name).unwrap();
            let counted = update_flops(|b| agent(b, obs, act, algo), obs, act);
            assert_eq!(
                counted,
                closed_form(name, obs, act),
                "{name} at ({obs}, {act})"
            );
        }
    }
}

#[test]
fn every_registered_algorithm_counts_flops() {
    for (obs, act) in [(17, 6), (67, 21)] {
        for &algo in algorithms() {
            let counted = update_flops(|b| agent(b, obs, act, algo), obs, act);
            // (`--nocapture` prints each update's count.)
            println!("{} at ({obs}, {act}): {counted} FLOP", algo.name());
            // At least one pass of the critic over the batch.
            assert!(counted > 2 * 256 * 256 * 256, "{}: {counted}", algo.name());
        }
    }
}
