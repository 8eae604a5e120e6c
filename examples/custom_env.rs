//! Train DAC on your own environment: implement `dac_core::Env`, pick a
//! backend, hand both to the `Trainer`.
//!
//! The task here is a point mass on a line that must reach and stay at the
//! origin: observation (position, velocity), action a force in [-1, 1],
//! reward 1 - |position| clipped at 0, 100 steps per episode.
//!
//! Run: `cargo run --release --example custom_env`

use dac_core::config::{CommonConfig, DacConfig, TrainerConfig};
use dac_core::{
    ActionSpec, Dac, Env, EnvError, EvalRecord, ObservationSpec, Observer, StepOutcome, Trainer,
};
use dac_nn::Faer;

/// A point mass on a line, pushed towards the origin.
#[derive(Default)]
struct PointMass {
    position: f32,
    velocity: f32,
    t: usize,
    rng_state: u64,
}

impl Env for PointMass {
    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec { dim: 2 }
    }

    fn action_spec(&self) -> ActionSpec {
        ActionSpec::symmetric(1)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        if let Some(seed) = seed {
            self.rng_state = seed;
        }
        // A tiny LCG is enough for start positions in [-1, 1].
        self.rng_state = self
            .rng_state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.position = ((self.rng_state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0;
        self.velocity = 0.0;
        self.t = 0;
        obs.copy_from_slice(&[self.position, self.velocity]);
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        self.velocity = (self.velocity + 0.1 * action[0]).clamp(-1.0, 1.0);
        self.position += 0.1 * self.velocity;
        self.t += 1;
        obs.copy_from_slice(&[self.position, self.velocity]);
        Ok(StepOutcome {
            reward: (1.0 - self.position.abs() as f64).max(0.0),
            terminated: false,
            truncated: self.t == 100,
        })
    }
}

/// Prints each evaluation as it happens.
struct Print;

impl Observer for Print {
    fn on_eval(&mut self, record: &EvalRecord) {
        println!(
            "step {:>5}: mean eval return {:6.1} (max 100)",
            record.step, record.mean
        );
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let small = CommonConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        ..CommonConfig::default()
    };
    let agent = Dac::new(
        Faer::<f32>::new(1),
        DacConfig {
            common: small,
            ..DacConfig::default()
        }
        .check()?,
        2,
        1,
        0,
    );
    let schedule = TrainerConfig {
        total_steps: 5_000,
        initial_steps: 1_000,
        replay_ratio: 1,
        eval_every: 1_000,
        eval_episodes: 5,
        ..TrainerConfig::default()
    };
    let mut trainer = Trainer::new(
        schedule.check()?,
        agent,
        PointMass::default(),
        PointMass::default(),
    )?;
    trainer.run(&mut Print)?;
    Ok(())
}
