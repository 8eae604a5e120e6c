//! One seed, one backend, one thread count: the same run, bit for bit.

use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::{Agent, Dac, Sac, Trainer};
use dac_core::{DacConfig, SacConfig};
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
/// every network's parameters, the eval log and how many passes ran on
/// worker threads. With `threads > 1` every ensemble pass is forced onto
/// the workers (minimum work 0), whatever its size.
fn dac_run(seed: u64, threads: usize) -> (Vec<f32>, Vec<f64>, u64) {
    let config = DacConfig {
        common: common(),
        copy_schedule: dac_core::CopySchedule::Every { every: 250 },
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    let backend = Faer::<f32>::new(threads).with_min_parallel_macs(0);
    let agent = Dac::new(backend, config, 3, 1, seed);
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
    (params, evals, b.parallel_passes())
}

fn bits(p: &[f32]) -> Vec<u32> {
    p.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn dac_same_seed_is_bitwise_identical_after_1000_updates() {
    let (p1, e1, _) = dac_run(42, 1);
    let (p2, e2, _) = dac_run(42, 1);
    assert_eq!(bits(&p1), bits(&p2));
    assert_eq!(e1, e2);
    let (p3, _, _) = dac_run(43, 1);
    assert_ne!(p1, p3, "a different seed must give a different run");
}

/// The faer backend splits a pass over ensemble members or over row chunks
/// of the batch with every element computed in the same order (dac-nn's
/// docs), so the runs on one and two threads agree bit for bit.
#[test]
fn dac_two_threads_equal_one_thread_bit_for_bit() {
    let (p1, e1, passes1) = dac_run(7, 1);
    let (p2, e2, passes2) = dac_run(7, 2);
    assert_eq!(passes1, 0, "one thread never dispatches to workers");
    // Every update has several critic passes (target, online, actor, pi_o).
    assert!(
        passes2 >= 1000,
        "the parallel path ran only {passes2} times in 1,000 updates"
    );
    assert_eq!(bits(&p1), bits(&p2), "two threads differ from one");
    assert_eq!(e1, e2);
    let (p3, _, _) = dac_run(7, 2);
    assert_eq!(bits(&p2), bits(&p3), "two threads are not deterministic");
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

/// A pendulum run of `agent`: the bits of every exported tensor
/// (parameters, targets, Adam moments, bandit state) and the eval log.
fn run_bits<A: Agent>(agent: A, seed: u64) -> (Vec<u64>, Vec<f64>) {
    let mut t = Trainer::new(
        trainer_config(seed),
        agent,
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap();
    t.run(&mut ()).unwrap();
    let mut bits = Vec::new();
    for tensor in t.agent.export_state().tensors.values() {
        if let dac_core::state::TensorData::F64(v) = &tensor.data {
            bits.extend(v.iter().map(|x| x.to_bits()));
        }
    }
    (bits, t.eval_history().iter().map(|r| r.mean).collect())
}

/// Two runs with one seed are identical; another seed differs.
fn assert_deterministic<A: Agent>(name: &str, make: impl Fn(u64) -> A) {
    let a = run_bits(make(5), 5);
    assert!(
        a == run_bits(make(5), 5),
        "{name}: same seed, different runs"
    );
    assert!(
        a.0 != run_bits(make(6), 6).0,
        "{name}: another seed, same run"
    );
}

fn plain() -> CommonConfig {
    CommonConfig {
        critic_layer_norm: false,
        ..common()
    }
}

#[test]
fn td3_and_top_same_seed_are_bitwise_identical() {
    use dac_core::{Td3, Td3Config};
    for (name, config) in [
        ("TD3", Td3Config::default()),
        ("ND-TOP", Td3Config::nd_top()),
    ] {
        let config = Td3Config {
            common: plain(),
            ..config
        };
        assert_deterministic(name, |seed| {
            Td3::new(
                Faer::<f32>::new(1),
                config.clone().check().unwrap(),
                3,
                1,
                seed,
            )
        });
    }
}

#[test]
fn redq_same_seed_is_bitwise_identical() {
    let config = dac_core::RedqConfig {
        common: CommonConfig {
            num_critics: 10,
            ..plain()
        },
        ..dac_core::RedqConfig::default()
    };
    assert_deterministic("RedQ", |seed| {
        dac_core::Redq::new(
            Faer::<f32>::new(1),
            config.clone().check().unwrap(),
            3,
            1,
            seed,
        )
    });
}

#[test]
fn oac_same_seed_is_bitwise_identical() {
    let config = dac_core::OacConfig {
        common: plain(),
        ..dac_core::OacConfig::default()
    };
    assert_deterministic("OAC", |seed| {
        dac_core::Oac::new(
            Faer::<f32>::new(1),
            config.clone().check().unwrap(),
            3,
            1,
            seed,
        )
    });
}

/// BRO at small sizes (BroNets of width 16, 10 quantiles), its AdamW on.
pub fn small_bro() -> dac_core::BroConfig {
    use dac_core::config::BroNetShape;
    let d = dac_core::BroConfig::default();
    let shape = BroNetShape {
        width: 16,
        blocks: 1,
    };
    dac_core::BroConfig {
        common: CommonConfig {
            critic_bronet: Some(shape),
            actor_bronet: Some(shape),
            batch_size: 32,
            ..d.common
        },
        quantiles: 10,
        optimistic_bronet: shape,
        ..d
    }
}

#[test]
fn bro_same_seed_is_bitwise_identical() {
    assert_deterministic("BRO", |seed| {
        dac_core::Bro::new(
            Faer::<f32>::new(1),
            small_bro().check().unwrap(),
            3,
            1,
            seed,
        )
    });
}

/// BRO's two critic members on two threads (every pass forced onto the
/// workers) give the one-thread run bit for bit.
#[test]
fn bro_two_threads_equal_one_thread_bit_for_bit() {
    let make = |threads: usize| {
        let backend = Faer::<f32>::new(threads).with_min_parallel_macs(0);
        dac_core::Bro::new(backend, small_bro().check().unwrap(), 3, 1, 9)
    };
    let one = run_bits(make(1), 9);
    let agent = make(2);
    let two = run_bits(agent, 9);
    assert!(one == two, "BRO: two threads differ from one");
}
