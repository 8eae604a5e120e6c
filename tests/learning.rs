//! Learning, end to end: SAC, DAC, TD3, RedQ and OAC solve the pure-Rust pendulum swing-up
//! (gym `Pendulum-v1` dynamics and reward) on three seeds each.
//!
//! Budget: 10,000 agent steps (1,000 uniform-random), replay ratio 1, batch
//! 256, hidden (64, 64), default hyperparameters otherwise. Criterion: some
//! evaluation (every 1,000 steps, mean of 10 deterministic episodes) reaches
//! the solved level of -200. A random policy scores about -1,200.
//! Release mode only: in debug it would take minutes.

use dac_core::config::{
    CommonConfig, DacConfig, OacConfig, RedqConfig, SacConfig, Td3Config, TrainerConfig,
};
use dac_core::envs::{Pendulum, pendulum::SOLVED_RETURN};
use dac_core::{Agent, Dac, Oac, Redq, Sac, Td3, Trainer};
use dac_nn::Faer;

const BUDGET: u64 = 10_000;

fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        ..CommonConfig::default()
    }
}

/// Trains `agent` and returns every evaluation's mean return.
fn learn(agent: impl Agent, seed: u64) -> Vec<f64> {
    learn_keep(agent, seed).0
}

/// [`learn`], also returning the trained agent.
fn learn_keep<A: Agent>(agent: A, seed: u64) -> (Vec<f64>, A) {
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
    t.run(&mut ()).unwrap();
    let curve = t.eval_history().iter().map(|r| r.mean).collect();
    (curve, t.agent)
}

fn assert_solves(name: &str, curve: &[f64], seed: u64) {
    let best = curve.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    eprintln!("{name} seed {seed}: best {best:.1}, curve {curve:.0?}");
    assert!(
        curve[0] < -600.0,
        "{name} seed {seed}: the first evaluation should still be poor"
    );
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

#[test]
#[cfg_attr(debug_assertions, ignore = "trains agents: run with --release")]
fn dac_solves_pendulum_on_three_seeds() {
    for seed in 0..3 {
        let config = DacConfig {
            common: common(),
            ..DacConfig::default()
        }
        .check()
        .unwrap();
        let curve = learn(Dac::new(Faer::<f32>::new(1), config, 3, 1, seed), seed);
        assert_solves("DAC", &curve, seed);
    }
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
