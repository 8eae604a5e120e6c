//! Train DAC on your own environment: implement `dac_core::Env`, pick a
//! backend, hand both to the `Trainer`.
//!
//! The task here is a point mass on a line that must reach and stay at the
//! origin: observation (position, velocity), action a force in [-1, 1],
//! reward 1 - |position| clipped at 0, 100 steps per episode.
//!
//! Run: `cargo run --release --example custom_env`

use dac_core::DacConfig;
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::{Dac, EvalRecord, Observer, Trainer};
use dac_nn::Faer;

// The environment: `examples/point_mass/mod.rs` implements `dac_core::Env`
// (observation and action specs, reset, step, and snapshot/restore).
mod point_mass;
use point_mass::PointMass;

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
