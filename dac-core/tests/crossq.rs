//! CrossQ's mechanisms beyond one update (the updates themselves are
//! `crossq_official.rs`'s): evaluation acts through the running statistics,
//! no target network is kept, and a snapshot restores the agent exactly,
//! batch statistics and pass counters included. f64, faer.

use dac_core::state::TensorData;
use dac_core::{Agent, AgentState, CrossQ, CrossQConfig};
use dac_nn::Faer;

mod common;
use common::batch::random_batch;

const OBS: usize = 3;
const ACT: usize = 2;
const BATCH: usize = 16;

fn config() -> CrossQConfig {
    let mut c = CrossQConfig::default();
    c.common.actor_hidden = vec![8, 8];
    c.common.critic_hidden = vec![16, 16];
    c.common.batch_size = BATCH;
    c
}

fn agent(seed: u64) -> CrossQ<Faer<f64>> {
    CrossQ::new(Faer::new(1), config().check().unwrap(), OBS, ACT, seed)
}

fn train(a: &mut CrossQ<Faer<f64>>, from: u64, n: u64) {
    for k in from..from + n {
        a.update(&random_batch(k, BATCH, OBS, ACT));
    }
}

fn get<'a>(s: &'a AgentState, name: &str) -> &'a [f64] {
    match &s.tensors[name].data {
        TensorData::F64(v) => v,
        TensorData::F32(_) => panic!("{name} is f32"),
    }
}

/// The actor's deterministic action, computed here from the snapshot with
/// the running statistics: `tanh` of the mean head of
/// `BRN -> [Dense -> ReLU -> BRN] x 2 -> Dense`, each BRN
/// `(x - rm) / sqrt(rv + 0.001) scale + bias`.
fn expected_action(s: &AgentState, obs: &[f64]) -> Vec<f64> {
    let norm = |l: usize, x: &[f64]| -> Vec<f64> {
        let p = |k: &str| get(s, &format!("actor.norm{l}.{k}")).to_vec();
        let (rm, rv, sc, b) = (p("running_mean"), p("running_var"), p("scale"), p("bias"));
        (0..x.len())
            .map(|j| (x[j] - rm[j]) / (rv[j] + 1e-3).sqrt() * sc[j] + b[j])
            .collect()
    };
    let dense = |l: usize, x: &[f64]| -> Vec<f64> {
        let w = get(s, &format!("actor.dense{l}.layer0.weight"));
        let b = get(s, &format!("actor.dense{l}.layer0.bias"));
        (0..b.len())
            .map(|o| b[o] + (0..x.len()).map(|i| x[i] * w[i * b.len() + o]).sum::<f64>())
            .collect()
    };
    let mut x = norm(0, obs);
    for l in 0..2 {
        let h: Vec<f64> = dense(l, &x).iter().map(|v| v.max(0.0)).collect();
        x = norm(l + 1, &h);
    }
    dense(2, &x)[..ACT].iter().map(|m| m.tanh()).collect()
}

/// After training moved the actor's running statistics away from (0, 1),
/// `act` is the running-statistics forward (a one-row batch's own
/// statistics would give every norm's bias instead).
#[test]
fn evaluation_acts_through_the_running_statistics() {
    let mut a = agent(1);
    train(&mut a, 0, 9);
    let s = a.export_state();
    assert!(
        get(&s, "actor.norm0.running_mean")
            .iter()
            .all(|&m| m != 0.0)
    );
    let obs = [0.3f32, -1.2, 0.8];
    let mut action = [0.0f32; ACT];
    a.act(&obs, &mut action);
    let want = expected_action(&s, &obs.map(f64::from));
    for (got, want) in action.iter().zip(&want) {
        assert!(
            (f64::from(*got) - want).abs() < 1e-6,
            "{action:?} vs {want:?}"
        );
    }
    // Acting moves nothing.
    let mut again = [0.0f32; ACT];
    a.act(&obs, &mut again);
    assert_eq!(action, again);
    assert_eq!(a.export_state().tensors, s.tensors);
}

/// No target network: the snapshot holds the critics and the actor only,
/// and the critics' running statistics and pass counters move once per
/// gradient step (one joint pass), the actor's once per actor step.
#[test]
fn no_target_network_and_one_joint_pass_per_step() {
    let mut a = agent(2);
    train(&mut a, 0, 6);
    let s = a.export_state();
    assert!(
        s.tensors.keys().all(|k| !k.contains("target")),
        "{:?}",
        s.tensors.keys()
    );
    for l in 0..3 {
        assert_eq!(
            s.meta.optimizer_steps[&format!("critic0.norm{l}.passes")],
            6
        );
        assert_eq!(s.meta.optimizer_steps[&format!("actor.norm{l}.passes")], 2);
    }
}

/// A snapshot taken mid-training and loaded into an agent of another seed
/// continues bit for bit: updates, exploration and evaluation.
#[test]
fn a_snapshot_restores_the_agent_exactly() {
    let mut a = agent(3);
    train(&mut a, 0, 4);
    let mut b = agent(99);
    b.import_state(&a.export_state()).unwrap();
    train(&mut a, 4, 5);
    train(&mut b, 4, 5);
    assert_eq!(a.export_state().tensors, b.export_state().tensors);
    let (mut x, mut y) = ([0.0f32; ACT], [0.0f32; ACT]);
    a.explore(&[0.1, 0.2, 0.3], &mut x);
    b.explore(&[0.1, 0.2, 0.3], &mut y);
    assert_eq!(x, y);
    let m = a.update(&random_batch(50, BATCH, OBS, ACT)).clone();
    let n = b.update(&random_batch(50, BATCH, OBS, ACT)).clone();
    assert_eq!(m.critic_loss.to_bits(), n.critic_loss.to_bits());
}
