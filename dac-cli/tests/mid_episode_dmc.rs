//! A DMC task checkpointed mid-episode through the trainer: finger-spin
//! (contacts, so the solver's warm start matters; a per-episode damping
//! edit) with reward noise (the variant's own generator) under action
//! repeat, snapshotted mid-episode and restored into a fresh trainer and
//! fresh environments, continues bit for bit. Needs the DMC models.

use dac_core::DacConfig;
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::{ActionRepeat, Agent, Dac, Env, Observer, Trainer};
use dac_nn::Faer;

const TASK: &str = "finger-spin@reward_noise=0.5";
/// Agent steps per episode: 1000 control steps / action repeat 4.
const EPISODE: u64 = 250;

type Task = ActionRepeat<Box<dyn Env + Send>>;

fn env(seed: u64) -> Task {
    ActionRepeat::new(dac_env::make(TASK, seed).unwrap(), 4).unwrap()
}

fn trainer() -> Trainer<Dac<Faer<f32>>, Task> {
    let common = CommonConfig {
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        batch_size: 16,
        ..CommonConfig::default()
    };
    let agent = DacConfig {
        common,
        ..DacConfig::default()
    };
    let (e, eval) = (env(7), env(8));
    let (o, a) = (e.observation_spec().dim, e.action_spec().dim());
    let agent = Dac::new(Faer::new(1), agent.check().unwrap(), o, a, 5);
    let config = TrainerConfig {
        total_steps: 400,
        initial_steps: 100,
        replay_ratio: 1,
        replay_capacity: 1_000,
        eval_every: 400,
        eval_episodes: 1,
        seed: 3,
        ..TrainerConfig::default()
    };
    Trainer::new(config.check().unwrap(), agent, e, eval).unwrap()
}

/// Every training episode's (end step, return), bit for bit.
#[derive(Default)]
struct Episodes(Vec<(u64, u64)>);

impl Observer for Episodes {
    fn on_episode(&mut self, step: u64, episode_return: f64) {
        self.0.push((step, episode_return.to_bits()));
    }
}

fn fingerprint(t: &Trainer<Dac<Faer<f32>>, Task>) -> (Vec<u64>, Vec<u64>) {
    let mut bits = Vec::new();
    for tensor in t.agent.export_state().tensors.values() {
        if let dac_core::state::TensorData::F64(v) = &tensor.data {
            bits.extend(v.iter().map(|x| x.to_bits()));
        }
    }
    let evals = t.eval_history().iter().map(|r| r.mean.to_bits()).collect();
    (bits, evals)
}

#[test]
fn dmc_task_resumed_mid_episode_equals_uninterrupted_run() {
    let mut straight = trainer();
    let mut straight_eps = Episodes::default();
    straight.run(&mut straight_eps).unwrap();
    assert_eq!(straight_eps.0.len(), 1);
    // Before and after the first gradient step, both mid-episode.
    for at in [60, 330] {
        let mut first = trainer();
        let mut eps = Episodes::default();
        while first.step_count() < at {
            first.advance(&mut eps).unwrap();
        }
        let snapshot = first.state().unwrap();
        let episode = snapshot.meta.episode.as_ref().expect("mid-episode state");
        assert_eq!(episode.env.u64("step_count").unwrap(), 4 * (at % EPISODE));
        assert!(episode.env.rng("reward_noise").is_ok());
        drop(first);
        let mut resumed = trainer();
        resumed.restore(&snapshot).unwrap();
        resumed.run(&mut eps).unwrap();
        assert!(
            fingerprint(&straight) == fingerprint(&resumed),
            "snapshot at {at}: the resumed run differs"
        );
        assert_eq!(straight_eps.0, eps.0, "snapshot at {at}: episode returns");
    }
}
