//! Snapshots: a run stopped at an episode boundary, or mid-episode on an
//! environment that snapshots itself, and restored into fresh objects
//! continues bit for bit; mismatched snapshots are refused.

use dac_core::config::{CommonConfig, ResetInit, ResetTiming, TrainerConfig};
use dac_core::env::{ActionSpec, EnvError, ObservationSpec, StepOutcome};
use dac_core::envs::Pendulum;
use dac_core::state::StateError;
use dac_core::{Agent, Dac, Env, Observer, Sac, Trainer};
use dac_core::{DacConfig, SacConfig};
use dac_nn::Faer;

mod common;

const TOTAL: u64 = 1_200;

fn common(hidden: usize) -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![hidden, hidden],
        critic_hidden: vec![hidden, hidden],
        batch_size: 32,
        ..CommonConfig::default()
    }
}

fn dac(hidden: usize) -> Dac<Faer<f32>> {
    let config = DacConfig {
        common: common(hidden),
        copy_schedule: dac_core::CopySchedule::Every { every: 500 },
        ..DacConfig::default()
    };
    Dac::new(Faer::new(1), config.check().unwrap(), 3, 1, 11)
}

fn trainer<A: Agent>(agent: A) -> Trainer<A, Pendulum> {
    trainer_with_resets(agent, Vec::new(), ResetInit::Initial)
}

fn trainer_with_resets<A: Agent>(
    agent: A,
    reset_steps: Vec<u64>,
    reset_init: ResetInit,
) -> Trainer<A, Pendulum> {
    let config = TrainerConfig {
        total_steps: TOTAL,
        initial_steps: 200,
        replay_ratio: 1,
        replay_capacity: 700, // smaller than the run: the ring wraps
        eval_every: 300,
        eval_episodes: 2,
        seed: 3,
        reset_steps,
        reset_init,
        reset_timing: ResetTiming::AfterEvaluation,
        ..TrainerConfig::default()
    };
    Trainer::new(
        config.check().unwrap(),
        agent,
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap()
}

fn fingerprint<A: Agent>(t: &Trainer<A, Pendulum>) -> (Vec<u64>, Vec<f64>) {
    let s = t.agent.export_state();
    let mut bits = Vec::new();
    for tensor in s.tensors.values() {
        if let dac_core::state::TensorData::F64(v) = &tensor.data {
            bits.extend(v.iter().map(|x| x.to_bits()));
        }
    }
    (bits, t.eval_history().iter().map(|r| r.mean).collect())
}

#[test]
fn dac_resumed_run_equals_uninterrupted_run() {
    let mut straight = trainer(dac(16));
    straight.run(&mut ()).unwrap();

    let mut first = trainer(dac(16));
    while first.step_count() < 500 || !first.at_episode_boundary() {
        first.advance(&mut ()).unwrap();
    }
    let snapshot = first.state().unwrap();
    drop(first);
    let mut resumed = trainer(dac(16));
    resumed.restore(&snapshot).unwrap();
    assert_eq!(resumed.step_count(), 600);
    resumed.run(&mut ()).unwrap();
    assert_eq!(fingerprint(&straight), fingerprint(&resumed));
    assert_eq!(straight.eval_history().len(), 4);
}

/// Runs `make()` straight through, and again stopped at the first episode
/// boundary after each of `stops`, snapshotted and restored into a fresh
/// trainer: every resumed run must equal the straight one.
fn assert_resumes_exactly<A: Agent>(
    what: &str,
    make: impl Fn() -> Trainer<A, Pendulum>,
    stops: &[u64],
) {
    let mut straight = make();
    straight.run(&mut ()).unwrap();
    for &at in stops {
        let mut first = make();
        while first.step_count() < at || !first.at_episode_boundary() {
            first.advance(&mut ()).unwrap();
        }
        let snapshot = first.state().unwrap();
        let mut resumed = make();
        resumed.restore(&snapshot).unwrap();
        resumed.run(&mut ()).unwrap();
        // Not assert_eq!: the fingerprints are long.
        assert!(
            fingerprint(&straight) == fingerprint(&resumed),
            "{what}, snapshot at {at}: the resumed run differs"
        );
    }
}

/// Resumed before a full-parameter reset (and before a DAC copy at the
/// same step), and again after it: both equal the uninterrupted run.
#[test]
fn resumed_runs_across_a_reset_equal_the_uninterrupted_run() {
    for init in [ResetInit::Initial, ResetInit::Fresh] {
        let make = || trainer_with_resets(dac(16), vec![1_000], init);
        assert_resumes_exactly(&format!("DAC, {init:?}"), make, &[500, 1_000]);
        let mut straight = make();
        straight.run(&mut ()).unwrap();
        // The reset happened: the run differs from one without it.
        let mut plain = trainer(dac(16));
        plain.run(&mut ()).unwrap();
        assert_ne!(fingerprint(&straight).0, fingerprint(&plain).0, "{init:?}");
    }
}

/// TD3 resumed before and after a reset: the policy-delay counter and
/// the target actor come back too.
#[test]
fn td3_resumed_run_across_a_reset_equals_uninterrupted_run() {
    let td3 = || {
        let config = dac_core::Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common(16)
            },
            ..dac_core::Td3Config::default()
        };
        dac_core::Td3::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 5)
    };
    let make = || trainer_with_resets(td3(), vec![700], ResetInit::Initial);
    assert_resumes_exactly("TD3", make, &[300, 700]);
}

/// RedQ (10 critics, actor every 2nd step) resumed across a reset: the
/// subset stream and the actor counter come back too.
#[test]
fn redq_resumed_run_across_a_reset_equals_uninterrupted_run() {
    let redq = || {
        let config = dac_core::RedqConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                num_critics: 10,
                ..common(16)
            },
            actor_every: 2,
            ..dac_core::RedqConfig::default()
        };
        dac_core::Redq::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 5)
    };
    let make = || trainer_with_resets(redq(), vec![700], ResetInit::Initial);
    assert_resumes_exactly("RedQ", make, &[300, 700]);
}

/// OAC resumed across a reset: its exploration noise stream comes back too.
#[test]
fn oac_resumed_run_across_a_reset_equals_uninterrupted_run() {
    let oac = || {
        let config = dac_core::OacConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common(16)
            },
            ..dac_core::OacConfig::default()
        };
        dac_core::Oac::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 5)
    };
    let make = || trainer_with_resets(oac(), vec![700], ResetInit::Initial);
    assert_resumes_exactly("OAC", make, &[300, 700]);
}

/// BRO resumed before and after a reset, drawing fresh parameters and
/// restoring the initial ones: critic, target, pi_c, the shift network,
/// every AdamW state, alpha, beta_o, tau and the noise stream come back.
#[test]
fn bro_resumed_run_across_a_reset_equals_uninterrupted_run() {
    let bro = || {
        let config = common::small_bro(16, 1, 32, 10);
        dac_core::Bro::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 5)
    };
    for init in [ResetInit::Initial, ResetInit::Fresh] {
        let make = || trainer_with_resets(bro(), vec![700], init);
        assert_resumes_exactly(&format!("BRO, {init:?}"), make, &[300, 700]);
    }
    let mut with = trainer_with_resets(bro(), vec![700], ResetInit::Fresh);
    with.run(&mut ()).unwrap();
    let mut without = trainer(bro());
    without.run(&mut ()).unwrap();
    assert_ne!(
        fingerprint(&with).0,
        fingerprint(&without).0,
        "the reset happened"
    );
}

/// ND-TOP resumed across a reset and across bandit updates (pendulum
/// episodes end every 200 steps): weights, window, last return, arm and
/// the bandit's RNG come back too.
#[test]
fn top_resumed_run_across_a_reset_and_bandit_updates_equals_uninterrupted_run() {
    let top = || {
        let config = dac_core::Td3Config {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common(16)
            },
            ..dac_core::Td3Config::nd_top()
        };
        dac_core::Td3::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 5)
    };
    let make = || trainer_with_resets(top(), vec![700], ResetInit::Initial);
    assert_resumes_exactly("ND-TOP", make, &[300, 700]);
    let mut t = make();
    t.run(&mut ()).unwrap();
    let b = t.agent.bandit.as_ref().unwrap();
    assert!(
        b.weights().iter().any(|&w| w != 0.0),
        "the bandit never learned"
    );
}

#[test]
fn sac_resumed_run_equals_uninterrupted_run() {
    let sac = || {
        Sac::new(
            Faer::<f32>::new(1),
            SacConfig { common: common(16) }.check().unwrap(),
            3,
            1,
            2,
        )
    };
    assert_resumes_exactly("SAC", || trainer(sac()), &[300]);
}

/// Every training episode's (end step, return), bit for bit.
#[derive(Default)]
struct Episodes(Vec<(u64, u64)>);

impl Observer for Episodes {
    fn on_episode(&mut self, step: u64, episode_return: f64) {
        self.0.push((step, episode_return.to_bits()));
    }
}

/// Stopped mid-episode (pendulum episodes are 200 steps), snapshotted with
/// the pendulum's own state, restored into a fresh trainer and pendulums:
/// the rest of the run, its episode returns included, equals the straight run.
#[test]
fn mid_episode_snapshot_resumes_exactly() {
    let mut straight = trainer(dac(16));
    let mut straight_eps = Episodes::default();
    straight.run(&mut straight_eps).unwrap();
    for at in [550, 1_001] {
        let mut first = trainer(dac(16));
        let mut eps = Episodes::default();
        while first.step_count() < at {
            first.advance(&mut eps).unwrap();
        }
        assert!(!first.at_episode_boundary());
        let snapshot = first.state().unwrap();
        let episode = snapshot.meta.episode.as_ref().expect("mid-episode state");
        assert_eq!(episode.env.u64("t").unwrap(), at % 200);
        drop(first);
        let mut resumed = trainer(dac(16));
        resumed.restore(&snapshot).unwrap();
        assert!(!resumed.at_episode_boundary());
        assert_eq!(resumed.state().unwrap(), snapshot);
        resumed.run(&mut eps).unwrap();
        assert!(
            fingerprint(&straight) == fingerprint(&resumed),
            "snapshot at {at}: the resumed run differs"
        );
        assert_eq!(straight_eps.0, eps.0, "snapshot at {at}: episode returns");
    }
}

/// An environment without [`Env::snapshot`] (the trait's default).
struct Opaque(Pendulum);

impl Env for Opaque {
    fn observation_spec(&self) -> ObservationSpec {
        self.0.observation_spec()
    }
    fn action_spec(&self) -> ActionSpec {
        self.0.action_spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.0.reset(seed, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        self.0.step(action, obs)
    }
}

#[test]
fn envs_without_snapshots_checkpoint_only_between_episodes() {
    let config = TrainerConfig {
        total_steps: 300,
        initial_steps: 100,
        ..TrainerConfig::default()
    };
    let mut t = Trainer::new(
        config.check().unwrap(),
        dac(8),
        Opaque(Pendulum::new()),
        Opaque(Pendulum::new()),
    )
    .unwrap();
    t.advance(&mut ()).unwrap();
    assert_eq!(t.state().unwrap_err(), StateError::NotAtBoundary);
    while !t.at_episode_boundary() {
        t.advance(&mut ()).unwrap();
    }
    assert_eq!(t.state().unwrap().meta.episode, None);
}

#[test]
fn mismatched_snapshots_are_refused_with_the_reason() {
    let state = dac(16).export_state();
    // Another algorithm.
    let mut sac = Sac::new(
        Faer::<f32>::new(1),
        SacConfig { common: common(16) }.check().unwrap(),
        3,
        1,
        2,
    );
    assert!(matches!(
        sac.import_state(&state),
        Err(StateError::Algorithm { .. })
    ));
    // Another network layout.
    let err = dac(8).import_state(&state).unwrap_err();
    assert!(matches!(err, StateError::Shape { .. }), "{err}");
    assert!(err.to_string().contains("shape"), "{err}");
    // Another task (observation size).
    let config = DacConfig {
        common: common(16),
        ..DacConfig::default()
    };
    let mut other = Dac::new(Faer::<f32>::new(1), config.check().unwrap(), 5, 1, 11);
    assert!(matches!(
        other.import_state(&state),
        Err(StateError::Shape { .. })
    ));
    // A truncated snapshot.
    let mut cut = state.clone();
    cut.tensors.remove("optimistic.adam_v.layer2.weight");
    assert_eq!(
        dac(16).import_state(&cut).unwrap_err(),
        StateError::Missing("optimistic.adam_v.layer2.weight".into())
    );
}

#[test]
fn snapshot_loads_across_precisions() {
    // f32 parameters widened to f64 in the snapshot load exactly into an
    // f64 backend and back.
    let a = dac(8);
    let state = a.export_state();
    let config = DacConfig {
        common: common(8),
        ..DacConfig::default()
    };
    let mut wide = Dac::new(Faer::<f64>::new(1), config.check().unwrap(), 3, 1, 0);
    wide.import_state(&state).unwrap();
    assert_eq!(wide.export_state().tensors, state.tensors);
}
