//! One seed, one backend, one thread count: the same run, bit for bit.

use dac_core::config::{CommonConfig, DacConfig, SacConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::{Agent, Dac, Sac, Trainer};
use dac_nn::Faer;

fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        batch_size: 32,
        ..CommonConfig::default()
    }
}

fn trainer_config(seed: u64) -> dac_core::Checked<TrainerConfig> {
    TrainerConfig {
        total_steps: 600,
        initial_steps: 100,
        replay_ratio: 2,
        eval_every: 300,
        eval_episodes: 1,
        seed,
        ..TrainerConfig::default()
    }
    .check()
    .unwrap()
}

/// 1,000 updates (500 learning steps at replay ratio 2) of DAC; returns
/// every network's parameters and the eval log.
fn dac_run(seed: u64, threads: usize) -> (Vec<f32>, Vec<f64>) {
    let config = DacConfig {
        common: common(),
        copy_schedule: dac_core::config::CopySchedule::Every { every: 250 },
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    let agent = Dac::new(Faer::<f32>::new(threads), config, 3, 1, seed);
    let mut t = Trainer::new(
        trainer_config(seed),
        agent,
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap();
    t.run(&mut ()).unwrap();
    let a = &t.agent;
    let b = &a.core.backend;
    let mut params = a.core.critic.model.to_host(b);
    params.extend(a.core.actor.model.to_host(b));
    params.extend(a.optimistic.model.to_host(b));
    params.push(a.beta_ub() as f32);
    params.push(a.tau() as f32);
    params.push(a.core.alpha() as f32);
    let evals = t.eval_history().iter().map(|r| r.mean).collect();
    (params, evals)
}

#[test]
fn dac_same_seed_is_bitwise_identical_after_1000_updates() {
    let (p1, e1) = dac_run(42, 1);
    let (p2, e2) = dac_run(42, 1);
    assert_eq!(
        p1.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        p2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    );
    assert_eq!(e1, e2);
    let (p3, _) = dac_run(43, 1);
    assert_ne!(p1, p3, "a different seed must give a different run");
}

#[test]
fn dac_two_threads_is_deterministic_too() {
    let (p1, _) = dac_run(7, 2);
    let (p2, _) = dac_run(7, 2);
    assert_eq!(p1, p2);
}

#[test]
fn sac_same_seed_is_bitwise_identical() {
    let run = || {
        let config = SacConfig { common: common() }.check().unwrap();
        let agent = Sac::new(Faer::<f32>::new(1), config, 3, 1, 5);
        let mut t =
            Trainer::new(trainer_config(5), agent, Pendulum::new(), Pendulum::new()).unwrap();
        t.run(&mut ()).unwrap();
        let a = &t.agent;
        let mut p = a.core.critic.model.to_host(&a.core.backend);
        p.extend(a.core.actor.model.to_host(&a.core.backend));
        assert_eq!(a.name(), "sac");
        p
    };
    assert_eq!(run(), run());
}

#[test]
fn td3_same_seed_is_bitwise_identical() {
    let run = |seed| {
        let config = dac_core::Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..dac_core::Td3Config::default()
        }
        .check()
        .unwrap();
        let agent = dac_core::Td3::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let mut t = Trainer::new(
            trainer_config(seed),
            agent,
            Pendulum::new(),
            Pendulum::new(),
        )
        .unwrap();
        t.run(&mut ()).unwrap();
        let a = &t.agent;
        let mut p = a.critic.model.to_host(&a.backend);
        p.extend(a.actor.model.to_host(&a.backend));
        let evals: Vec<f64> = t.eval_history().iter().map(|r| r.mean).collect();
        (p.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), evals)
    };
    assert_eq!(run(5), run(5));
    assert_ne!(
        run(5).0,
        run(6).0,
        "a different seed must give a different run"
    );
}

#[test]
fn redq_same_seed_is_bitwise_identical() {
    let run = |seed| {
        let config = dac_core::RedqConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                num_critics: 10,
                ..common()
            },
            ..dac_core::RedqConfig::default()
        }
        .check()
        .unwrap();
        let agent = dac_core::Redq::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let mut t = Trainer::new(
            trainer_config(seed),
            agent,
            Pendulum::new(),
            Pendulum::new(),
        )
        .unwrap();
        t.run(&mut ()).unwrap();
        let c = &t.agent.core;
        let mut p = c.critic.model.to_host(&c.backend);
        p.extend(c.actor.model.to_host(&c.backend));
        p.push(c.alpha() as f32);
        p.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6), "a different seed must give a different run");
}

#[test]
fn oac_same_seed_is_bitwise_identical() {
    let run = |seed| {
        let config = dac_core::OacConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..dac_core::OacConfig::default()
        }
        .check()
        .unwrap();
        let agent = dac_core::Oac::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let mut t = Trainer::new(
            trainer_config(seed),
            agent,
            Pendulum::new(),
            Pendulum::new(),
        )
        .unwrap();
        t.run(&mut ()).unwrap();
        let c = &t.agent.sac.core;
        let mut p = c.critic.model.to_host(&c.backend);
        p.extend(c.actor.model.to_host(&c.backend));
        let evals: Vec<f64> = t.eval_history().iter().map(|r| r.mean).collect();
        (p.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), evals)
    };
    assert_eq!(run(5), run(5));
    assert_ne!(
        run(5).0,
        run(6).0,
        "a different seed must give a different run"
    );
}

#[test]
fn top_same_seed_is_bitwise_identical() {
    let run = |seed| {
        let config = dac_core::Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..dac_core::Td3Config::nd_top()
        }
        .check()
        .unwrap();
        let agent = dac_core::Td3::new(Faer::<f32>::new(1), config, 3, 1, seed);
        let mut t = Trainer::new(
            trainer_config(seed),
            agent,
            Pendulum::new(),
            Pendulum::new(),
        )
        .unwrap();
        t.run(&mut ()).unwrap();
        let a = &t.agent;
        let mut p: Vec<f64> = a
            .critic
            .model
            .to_host(&a.backend)
            .iter()
            .map(|&x| x as f64)
            .collect();
        p.extend(a.bandit.as_ref().unwrap().weights());
        p.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6), "a different seed must give a different run");
}
