//! A diverging simulation is reported, the environment reset, training
//! goes on, and nothing non-finite reaches the replay buffer.

use dac_core::SacConfig;
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::replay::Batch;
use dac_core::{
    ActionSpec, Env, EnvError, ObservationSpec, Observer, Sac, StepOutcome, TrainError, Trainer,
};
use dac_nn::Faer;
use rand::SeedableRng;

/// The pendulum, except that every `every`th step diverges (37 for the
/// training env): alternately as a reported `Diverged` error and as a
/// silently non-finite observation.
struct Unstable {
    inner: Pendulum,
    steps: u64,
    every: u64,
}

impl Env for Unstable {
    fn observation_spec(&self) -> ObservationSpec {
        self.inner.observation_spec()
    }
    fn action_spec(&self) -> ActionSpec {
        self.inner.action_spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.inner.reset(seed, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        self.steps += 1;
        let out = self.inner.step(action, obs)?;
        if self.steps.is_multiple_of(self.every) {
            if self.steps.is_multiple_of(2 * self.every) {
                return Err(EnvError::Diverged {
                    reason: "MuJoCo warning BADQACC".into(),
                });
            }
            obs[1] = f32::NAN;
        }
        Ok(out)
    }
}

#[derive(Default)]
struct Log {
    divergences: Vec<(u64, String)>,
    updates: usize,
}

impl Observer for Log {
    fn on_divergence(&mut self, step: u64, reason: &str) {
        self.divergences.push((step, reason.to_string()));
    }
    fn on_update(&mut self, _step: u64, _m: &dac_core::UpdateMetrics) {
        self.updates += 1;
    }
}

fn config(total: u64) -> dac_core::Checked<TrainerConfig> {
    TrainerConfig {
        total_steps: total,
        initial_steps: 100,
        replay_ratio: 1,
        eval_every: 1_000_000,
        ..TrainerConfig::default()
    }
    .check()
    .unwrap()
}

fn sac() -> Sac<Faer<f32>> {
    let common = CommonConfig {
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        batch_size: 16,
        critic_layer_norm: false,
        ..CommonConfig::default()
    };
    Sac::new(Faer::new(1), SacConfig { common }.check().unwrap(), 3, 1, 0)
}

#[test]
fn divergence_is_reported_reset_and_never_stored() {
    let env = |every| Unstable {
        inner: Pendulum::new(),
        steps: 0,
        every,
    };
    // A stable evaluation env: the run ends with an evaluation, which an
    // env that diverges in every episode could never finish.
    let mut t = Trainer::new(config(400), sac(), env(37), env(u64::MAX / 2)).unwrap();
    let mut log = Log::default();
    t.run(&mut log).unwrap();
    assert_eq!(t.step_count(), 400);
    assert!(log.divergences.len() >= 10, "{:?}", log.divergences);
    assert!(log.divergences.iter().any(|(_, r)| r.contains("BADQACC")));
    assert!(
        log.divergences
            .iter()
            .any(|(_, r)| r.contains("non-finite"))
    );
    assert_eq!(log.updates, 300);
    // Every stored transition is finite: sample the whole buffer many times.
    let buf = t.buffer();
    assert_eq!(buf.len(), 400);
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    let mut batch = Batch::new(400, 3, 1);
    for _ in 0..20 {
        buf.sample(&mut rng, &mut batch);
        for v in [&batch.obs, &batch.next_obs, &batch.action, &batch.reward] {
            assert!(v.iter().all(|x| x.is_finite()));
        }
    }
}

/// Diverges on every step: the trainer gives up with a clear error instead
/// of looping forever.
struct AlwaysDiverges(Pendulum);

impl Env for AlwaysDiverges {
    fn observation_spec(&self) -> ObservationSpec {
        self.0.observation_spec()
    }
    fn action_spec(&self) -> ActionSpec {
        self.0.action_spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.0.reset(seed, obs)
    }
    fn step(&mut self, _action: &[f32], _obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        Err(EnvError::Diverged {
            reason: "non-finite qacc".into(),
        })
    }
}

#[test]
fn persistent_divergence_is_an_error() {
    let mut t = Trainer::new(
        config(10),
        sac(),
        AlwaysDiverges(Pendulum::new()),
        AlwaysDiverges(Pendulum::new()),
    )
    .unwrap();
    let err = t.run(&mut ()).unwrap_err();
    assert!(matches!(err, TrainError::Diverging { .. }), "{err}");
    assert!(err.to_string().contains("non-finite qacc"), "{err}");
}

#[test]
fn size_mismatch_is_an_error() {
    let common = CommonConfig {
        actor_hidden: vec![8],
        critic_hidden: vec![8],
        ..CommonConfig::default()
    };
    let agent = Sac::new(
        Faer::<f32>::new(1),
        SacConfig { common }.check().unwrap(),
        4,
        1,
        0,
    );
    let err = Trainer::new(config(10), agent, Pendulum::new(), Pendulum::new())
        .err()
        .unwrap();
    assert!(err.to_string().contains("observation size"), "{err}");
}

/// A NaN in the actor's raw log-std (a diverged network) must surface as a
/// training error, not be squashed into a valid log-std by the head's
/// kernels (an `x.min(40)` clamp turns NaN into 40, so tanh = 1).
#[test]
fn nan_log_std_stops_training_with_non_finite_error() {
    let mut agent = sac();
    let b = &agent.core.backend;
    let spec = agent.core.actor.spec.clone();
    let mut values = agent.core.actor.model.to_host(b);
    let last = spec.layers() - 1;
    let bias = spec
        .tensors()
        .into_iter()
        .find(|t| t.name == format!("layer{last}.bias"))
        .unwrap();
    // Output bias = [mean | raw log-std]: poison the log-std half only.
    let dim = spec.output / 2;
    values[bias.offset + dim] = f32::NAN;
    agent.core.actor.model.load(b, &values);
    let mut t = Trainer::new(config(300), agent, Pendulum::new(), Pendulum::new()).unwrap();
    match t.run(&mut ()) {
        Err(TrainError::NonFinite { step, what }) => {
            // Step 100 is the first policy action (100 warm-up steps).
            assert_eq!((step, what), (100, "exploration action"));
            eprintln!("stopped at step {step} on non-finite {what}");
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
}
