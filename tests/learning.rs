//! Learning, end to end: SAC and DAC solve the pure-Rust pendulum swing-up
//! (gym `Pendulum-v1` dynamics and reward) on three seeds each.
//!
//! Budget: 10,000 agent steps (1,000 uniform-random), replay ratio 1, batch
//! 256, hidden (64, 64), default hyperparameters otherwise. Criterion: some
//! evaluation (every 1,000 steps, mean of 10 deterministic episodes) reaches
//! the solved level of -200. A random policy scores about -1,200.
//! Release mode only: in debug it would take minutes.

use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::envs::{Pendulum, pendulum::SOLVED_RETURN};
use dac_core::{Agent, AlgoMetrics, Dac, Oac, Observer, Redq, Sac, Td3, Trainer, UpdateMetrics};
use dac_core::{CopySchedule, DacConfig, OacConfig, RedqConfig, SacConfig, Td3Config};
use dac_nn::Faer;

const BUDGET: u64 = 10_000;

fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        ..CommonConfig::default()
    }
}

/// Per gradient step of an agent with an optimistic actor: the agent step,
/// KL / |A|, the optimism (DAC's beta_ub, BRO's beta_o) and the KL weight.
#[derive(Default)]
struct DacTrace(Vec<(u64, f64, f64, f64)>);

impl Observer for DacTrace {
    fn on_update(&mut self, step: u64, m: &UpdateMetrics) {
        let optimism = match &m.own {
            AlgoMetrics::Dac(d) => d.beta_ub,
            AlgoMetrics::Bro(b) => b.beta_o,
            _ => return,
        };
        if let Some(o) = m.optimistic() {
            self.0.push((step, o.kl, optimism, o.tau));
        }
    }
}

/// Trains `agent` and returns every evaluation's mean return, the DAC
/// trace, and the trained agent.
fn learn_traced<A: Agent>(agent: A, seed: u64) -> (Vec<f64>, DacTrace, A) {
    let config = TrainerConfig {
        total_steps: BUDGET,
        initial_steps: 1_000,
        replay_ratio: 1,
        eval_every: 1_000,
        eval_episodes: 10,
        seed,
        ..TrainerConfig::default()
    }
    .check()
    .unwrap();
    let mut t = Trainer::new(config, agent, Pendulum::new(), Pendulum::new()).unwrap();
    let mut trace = DacTrace::default();
    t.run(&mut trace).unwrap();
    let curve = t.eval_history().iter().map(|r| r.mean).collect();
    (curve, trace, t.agent)
}

/// Trains `agent` and returns every evaluation's mean return.
fn learn(agent: impl Agent, seed: u64) -> Vec<f64> {
    learn_traced(agent, seed).0
}

/// [`learn`], also returning the trained agent.
fn learn_keep<A: Agent>(agent: A, seed: u64) -> (Vec<f64>, A) {
    let (curve, _, agent) = learn_traced(agent, seed);
    (curve, agent)
}

fn assert_solves(name: &str, curve: &[f64], seed: u64) {
    let best = curve.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    eprintln!("{name} seed {seed}: best {best:.1}, curve {curve:.0?}");
    assert!(
        best >= SOLVED_RETURN,
        "{name} seed {seed}: best eval {best:.1} < {SOLVED_RETURN} within {BUDGET} steps"
    );
}

#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn sac_solves_pendulum_on_three_seeds() {
    for seed in 0..3 {
        let config = SacConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
        }
        .check()
        .unwrap();
        let curve = learn(Sac::new(Faer::<f32>::new(1), config, 3, 1, seed), seed);
        assert_solves("SAC", &curve, seed);
    }
}

/// DAC on the pendulum with pi_c copied into pi_o at [`COPY_STEP`] and the
/// adjusters' Adam learning rate `adjust_lr`.
fn dac_run(seed: u64, adjust_lr: f64) -> (Vec<f64>, Vec<TraceRow>, Dac<Faer<f32>>) {
    let config = DacConfig {
        common: common(),
        copy_schedule: CopySchedule::AtSteps {
            steps: vec![COPY_STEP],
        },
        adjustment_learning_rate: adjust_lr,
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    let (curve, trace, agent) =
        learn_traced(Dac::new(Faer::<f32>::new(1), config, 3, 1, seed), seed);
    (curve, trace.0, agent)
}

/// `(agent step, KL / |A|, beta_ub, tau)` of one gradient step.
type TraceRow = (u64, f64, f64, f64);

/// The step at which the DAC tests copy pi_c into pi_o, inside the budget.
const COPY_STEP: u64 = 5_000;

#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn dac_solves_pendulum_on_three_seeds() {
    let paper_lr = DacConfig::default().adjustment_learning_rate;
    for seed in 0..3 {
        let (curve, trace, agent) = dac_run(seed, paper_lr);
        assert_solves("DAC", &curve, seed);
        let (kl, excess) = after_copy(&trace, &agent, seed);
        // With the paper's adjuster rate (3e-5) log(beta_ub + 1) moves at
        // most 0.15 in 5,000 steps: the KL is still far under its target and
        // both adjusters must be pushing towards it, beta_ub up, tau down.
        let (_, _, beta, tau) = *trace.last().unwrap();
        assert!(kl < agent.config().target_kl && excess < 0.0);
        assert!(
            beta > 0.0 && tau < 1.0,
            "seed {seed}: KL below target but beta_ub {beta} tau {tau}"
        );
    }
}

/// Band for the final KL / |A| around its target 0.5 when the adjusters are
/// fast enough to reach it within the budget.
const KL_BAND: (f64, f64) = (0.4, 0.6);

#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn dac_adjusters_hold_the_kl_at_its_target() {
    // Adjusters at Adam lr 1e-3 (the paper's 3e-5 needs ~10^5 steps to get
    // there): the KL of the last 1,000 updates must sit in KL_BAND.
    for seed in 0..3 {
        let (curve, trace, agent) = dac_run(seed, 1e-3);
        assert_solves("DAC (fast adjusters)", &curve, seed);
        let (kl, _) = after_copy(&trace, &agent, seed);
        assert!(
            (KL_BAND.0..=KL_BAND.1).contains(&kl),
            "seed {seed}: KL/|A| {kl} outside {KL_BAND:?} around the target"
        );
    }
}

/// Checks what makes a run DAC rather than SAC with a spare actor, and
/// returns the mean KL / |A| of the last 1,000 updates and the mean of
/// (KL / |A| - target) since the copy:
/// the scheduled copy fired (beta_ub and tau back at (0, 1) at its step:
/// one Adam step away at its first update, further than 30 steps' worth at
/// the last update before it), the two actors differ at the end, and the
/// KL never collapsed after the copy.
fn after_copy(trace: &[TraceRow], agent: &Dac<Faer<f32>>, seed: u64) -> (f64, f64) {
    let target = agent.config().target_kl;
    let lr = agent.config().adjustment_learning_rate;
    let log_beta = |beta: f64| (beta + 1.0).ln();
    let before = trace.iter().rfind(|r| r.0 < COPY_STEP).unwrap();
    let at = trace.iter().find(|r| r.0 == COPY_STEP).unwrap();
    assert!(
        log_beta(at.2).abs() <= 1.01 * lr && at.3.ln().abs() <= 1.01 * lr,
        "seed {seed}: no copy at step {COPY_STEP}: beta_ub {} tau {}",
        at.2,
        at.3
    );
    assert!(
        log_beta(before.2).abs() > 30.0 * lr && before.3.ln().abs() > 30.0 * lr,
        "seed {seed}: adjusters did not move before the copy: beta_ub {} tau {}",
        before.2,
        before.3
    );
    let after: Vec<_> = trace.iter().filter(|r| r.0 >= COPY_STEP).collect();
    let tail = &after[after.len() - 1_000..];
    let tail_kl = tail.iter().map(|r| r.1).sum::<f64>() / tail.len() as f64;
    let excess = after.iter().map(|r| r.1 - target).sum::<f64>() / after.len() as f64;
    let (_, _, beta, tau) = *trace.last().unwrap();
    eprintln!(
        "DAC seed {seed}: final KL/|A| {tail_kl:.3} (target {target}), mean excess {excess:.3}, beta_ub {beta:.4}, tau {tau:.4}"
    );
    let b = &agent.core.backend;
    assert_ne!(
        agent.core.actor.model.to_host(b),
        agent.optimistic.model.to_host(b)
    );
    assert!(
        tail.iter().all(|r| r.1 > 1e-3),
        "seed {seed}: pi_o collapsed onto pi_c"
    );
    (tail_kl, excess)
}

/// TD3 (Table 1 noise: exploration 0.5, target 0.2 clipped at 0.5), and its
/// mechanism: the actor and the targets moved on every 2nd gradient step.
#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn td3_solves_pendulum_on_three_seeds_with_a_delayed_actor() {
    for seed in 0..3 {
        let config = Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..Td3Config::default()
        }
        .check()
        .unwrap();
        let (curve, agent) = learn_keep(Td3::new(Faer::<f32>::new(1), config, 3, 1, seed), seed);
        assert_solves("TD3", &curve, seed);
        let updates = BUDGET - 1_000;
        assert_eq!(agent.critic.model.optimizer_steps(), updates);
        assert_eq!(agent.actor.model.optimizer_steps(), updates / 2);
    }
}

/// RedQ (10 critics, the min over a random pair, actor on the mean of all
/// 10, one actor step per gradient step at this replay ratio of 1), and
/// its mechanism: the target pair changed between gradient steps.
#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn redq_solves_pendulum_on_three_seeds() {
    for seed in 0..3 {
        let config = RedqConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                num_critics: 10,
                ..common()
            },
            ..RedqConfig::default()
        }
        .check()
        .unwrap();
        let agent = Redq::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let (curve, mut agent) = learn_keep(agent, seed);
        assert_solves("RedQ", &curve, seed);
        let before = agent.subset().to_vec();
        let changed = (0..10).any(|_| {
            agent.draw_subset();
            agent.subset() != before.as_slice()
        });
        assert!(changed, "RedQ seed {seed}: the subset never changes");
    }
}

/// OAC (beta_UB 4.36, delta 3.69), and its mechanism: after training, the
/// exploration mean sits sqrt(2 delta) from pi's mean in the Sigma-norm.
#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn oac_solves_pendulum_on_three_seeds_exploring_optimistically() {
    for seed in 0..3 {
        let config = OacConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..OacConfig::default()
        }
        .check()
        .unwrap();
        let agent = Oac::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let (curve, mut agent) = learn_keep(agent, seed);
        assert_solves("OAC", &curve, seed);
        agent.optimistic_shift(&[0.3, -0.8, 1.2]);
        let maha = (0..1)
            .map(|i| ((agent.shifted_mean[i] - agent.mean[i]) / agent.std[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        // sqrt(2 delta), up to the eps: * ||g||_Sigma / (||g||_Sigma + eps).
        let norm = (agent.grad[0] * agent.std[0]).abs();
        let want = (2.0f64 * 3.69).sqrt() * norm / (norm + 1e-5);
        assert!(
            (maha - want).abs() < 1e-9 * want,
            "OAC seed {seed}: shift {maha} vs {want}"
        );
        assert!(
            (maha - want).abs() < 1e-3 * want,
            "OAC seed {seed}: shift {maha}"
        );
    }
}

/// ND-TOP (TD3 with beta in {-1, 0} chosen per episode by the bandit), and
/// its mechanism: the bandit's arm probabilities moved away from uniform.
#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn top_solves_pendulum_on_three_seeds_with_a_learning_bandit() {
    for seed in 0..3 {
        let config = Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..Td3Config::nd_top()
        }
        .check()
        .unwrap();
        let (curve, agent) = learn_keep(Td3::new(Faer::<f32>::new(1), config, 3, 1, seed), seed);
        assert_solves("ND-TOP", &curve, seed);
        let p = agent.bandit.as_ref().unwrap().probabilities();
        eprintln!("ND-TOP seed {seed}: arm probabilities {p:?}");
        assert!(
            (p[0] - 0.5).abs() > 1e-3,
            "ND-TOP seed {seed}: the bandit never moved"
        );
    }
}

/// BRO (BroNets of width 64 with one block, 25 quantiles, AdamW 1e-4,
/// batch 128, the released adjusters), and its mechanism: pi_o explored
/// away from pi_c (its KL to pi_c, measured every gradient step, stayed
/// positive and its shift network moved from its initial values), and the
/// adjusters moved from their initial values (1.0, 0.25) in the direction
/// the KL against its target k* = 0.05 dictates.
#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn bro_solves_pendulum_on_three_seeds_exploring_with_its_shift() {
    use dac_core::Bro;
    use dac_core::BroConfig;
    use dac_core::config::BroNetShape;
    let shape = BroNetShape {
        width: 64,
        blocks: 1,
    };
    for seed in 0..3 {
        let d = BroConfig::default();
        let config = BroConfig {
            common: CommonConfig {
                critic_bronet: Some(shape),
                actor_bronet: Some(shape),
                ..d.common
            },
            quantiles: 25,
            optimistic_bronet: shape,
            ..d
        }
        .check()
        .unwrap();
        let agent = Bro::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let start = agent.optimistic.model.to_host(&agent.core.backend);
        let (curve, trace, agent) = learn_traced(agent, seed);
        assert_solves("BRO", &curve, seed);
        let rows = &trace.0;
        assert_eq!(
            rows.len() as u64,
            BUDGET - 1_000,
            "one trace row per update"
        );
        assert!(
            rows.iter().all(|r| r.1 > 0.0),
            "BRO seed {seed}: pi_o equals pi_c"
        );
        assert_ne!(agent.optimistic.model.to_host(&agent.core.backend), start);
        let k_star = agent.config().target_kl;
        let below = rows.iter().filter(|r| r.1 < k_star).count() as f64 / rows.len() as f64;
        let (_, kl, beta, tau) = *rows.last().unwrap();
        eprintln!(
            "BRO seed {seed}: final KL/|A| {kl:.4}, {:.0}% of updates below k*, beta_o {beta:.4}, tau {tau:.4}",
            100.0 * below
        );
        // Both adjusters are driven by the same (KL / |A| - k*), with opposite
        // signs: they moved, and in opposite directions.
        assert!(
            beta.ln().abs() > 1e-4 && (tau / 0.25).ln().abs() > 1e-4,
            "seed {seed}: adjusters idle"
        );
        assert!(
            (beta - 1.0) * (tau - 0.25) < 0.0,
            "seed {seed}: beta {beta} tau {tau}"
        );
    }
}
