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
    head_of(s, "actor", obs)[..ACT]
        .iter()
        .map(|m| m.tanh())
        .collect()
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

/// `dac-crossq`: CrossQ with DAC's optimistic actor.
fn dac_config(kl_weight: f64, target_kl: f64) -> CrossQConfig {
    let mut c = config();
    c.optimism = Some(dac_core::OptimismConfig {
        init_kl_weight: kl_weight,
        kl_weight_cap: kl_weight.max(20.0),
        target_kl,
        ..Default::default()
    });
    c
}

fn dac_agent(seed: u64, kl_weight: f64, target_kl: f64) -> CrossQ<Faer<f64>> {
    let c = dac_config(kl_weight, target_kl).check().unwrap();
    CrossQ::new(Faer::new(1), c, OBS, ACT, seed)
}

/// The action `explore` must take: `tanh(mu_o + 1.25 std_o eps)` from the
/// snapshot's `optimistic.*` tensors (running statistics) and the next
/// draws of its noise stream.
fn expected_exploration(s: &AgentState, obs: &[f64]) -> Vec<f64> {
    let head = head_of(s, "optimistic", obs);
    let mut rng = s.meta.rngs["noise"].clone();
    let mut eps = [0.0f64; ACT];
    dac_core::agents::fill_noise(&mut rng, &mut eps);
    (0..ACT)
        .map(|i| (head[i] + 1.25 * head[ACT + i].clamp(-20.0, 2.0).exp() * eps[i]).tanh())
        .collect()
}

/// The head `[mean, raw log-std]` of the snapshot's actor `net` on `obs`.
fn head_of(s: &AgentState, net: &str, obs: &[f64]) -> Vec<f64> {
    let norm = |l: usize, x: &[f64]| -> Vec<f64> {
        let p = |k: &str| get(s, &format!("{net}.norm{l}.{k}")).to_vec();
        let (rm, rv, sc, b) = (p("running_mean"), p("running_var"), p("scale"), p("bias"));
        (0..x.len())
            .map(|j| (x[j] - rm[j]) / (rv[j] + 1e-3).sqrt() * sc[j] + b[j])
            .collect()
    };
    let dense = |l: usize, x: &[f64]| -> Vec<f64> {
        let w = get(s, &format!("{net}.dense{l}.layer0.weight"));
        let b = get(s, &format!("{net}.dense{l}.layer0.bias"));
        (0..b.len())
            .map(|o| b[o] + (0..x.len()).map(|i| x[i] * w[i * b.len() + o]).sum::<f64>())
            .collect()
    };
    let mut x = norm(0, obs);
    for l in 0..2 {
        let h: Vec<f64> = dense(l, &x).iter().map(|v| v.max(0.0)).collect();
        x = norm(l + 1, &h);
    }
    dense(2, &x)
}

/// pi_o starts as pi_c, and exploration samples pi_o at f_sigma = 1.25
/// times its std, before training and after pi_o has moved away from pi_c;
/// evaluation stays pi_c's.
#[test]
fn dac_crossq_explores_with_the_optimistic_actor_at_f_sigma() {
    let mut a = dac_agent(4, 1.0, 0.5);
    let s = a.export_state();
    for (k, t) in &s.tensors {
        if let Some(rest) = k
            .strip_prefix("optimistic.")
            .filter(|r| !r.contains("adam_"))
        {
            assert_eq!(t, &s.tensors[&format!("actor.{rest}")], "{k}");
        }
    }
    let obs = [0.4f32, -0.7, 1.1];
    for round in 0..2 {
        let s = a.export_state();
        let mut action = [0.0f32; ACT];
        a.explore(&obs, &mut action);
        let want = expected_exploration(&s, &obs.map(f64::from));
        for (got, want) in action.iter().zip(&want) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-6,
                "round {round}: {action:?} vs {want:?}"
            );
        }
        train(&mut a, 10 * round, 6);
    }
    let s = a.export_state();
    let (o, c) = (
        get(&s, "optimistic.dense2.layer0.weight"),
        get(&s, "actor.dense2.layer0.weight"),
    );
    assert!(
        o.iter().zip(c).any(|(x, y)| x != y),
        "pi_o never moved from pi_c"
    );
    let mut action = [0.0f32; ACT];
    a.act(&obs, &mut action);
    let mean = expected_action(&s, &obs.map(f64::from));
    for (got, want) in action.iter().zip(&mean) {
        assert!((f64::from(*got) - want).abs() < 1e-6);
    }
}

/// Eqs. 9-10's signs: with the KL below its target beta_ub rises and tau
/// falls after pi_o's first step; with a target below the KL, the reverse.
#[test]
fn dac_crossq_adjusters_follow_the_kl_against_its_target() {
    for (target, rises) in [(1e3, true), (1e-9, false)] {
        let mut a = dac_agent(5, 1.0, target);
        train(&mut a, 0, 3);
        let m = a.update(&random_batch(3, BATCH, OBS, ACT)).clone();
        let dac_core::AlgoMetrics::Dac(d) = &m.own else {
            panic!("{:?}", m.own)
        };
        let step = d.optimistic.as_ref().unwrap();
        assert!(step.kl > 0.0);
        assert_eq!(
            d.beta_ub > 0.0,
            rises,
            "beta_ub {} at target {target}",
            d.beta_ub
        );
        assert_eq!(step.tau < 1.0, rises, "tau {} at target {target}", step.tau);
    }
}

/// The KL penalty anchors pi_o to pi_c: a heavy weight keeps the measured
/// KL far below a negligible one's over the same updates.
#[test]
fn dac_crossq_kl_penalty_pulls_pi_o_towards_pi_c() {
    let kl_after = |weight: f64| {
        let mut a = dac_agent(6, weight, 0.5);
        let mut kl = 0.0;
        for k in 0..30 {
            let m = a.update(&random_batch(100 + k, BATCH, OBS, ACT)).clone();
            if let dac_core::AlgoMetrics::Dac(d) = &m.own {
                kl = d.optimistic.as_ref().unwrap().kl;
            }
        }
        kl
    };
    let (heavy, light) = (kl_after(1e3), kl_after(1e-6));
    assert!(
        heavy < 0.5 * light,
        "KL with a heavy penalty {heavy}, with a negligible one {light}"
    );
}

/// A `dac-crossq` snapshot (pi_o, beta_ub, tau included) restores exactly.
#[test]
fn a_dac_crossq_snapshot_restores_the_agent_exactly() {
    let mut a = dac_agent(7, 1.0, 0.5);
    train(&mut a, 0, 4);
    let mut b = dac_agent(70, 1.0, 0.5);
    b.import_state(&a.export_state()).unwrap();
    train(&mut a, 4, 5);
    train(&mut b, 4, 5);
    assert_eq!(a.export_state().tensors, b.export_state().tensors);
    assert_eq!(a.export_state().meta.scalars, b.export_state().meta.scalars);
    let (mut x, mut y) = ([0.0f32; ACT], [0.0f32; ACT]);
    a.explore(&[0.1, 0.2, 0.3], &mut x);
    b.explore(&[0.1, 0.2, 0.3], &mut y);
    assert_eq!(x, y);
}
