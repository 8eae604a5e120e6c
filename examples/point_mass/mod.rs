//! The examples' own environment: a point mass on a line that must reach
//! and stay at the origin. Observation (position, velocity), action a force
//! in [-1, 1], reward 1 - |position| clipped at 0, 100 steps per episode. It
//! snapshots its state, so a run may checkpoint mid-episode and a resumed
//! run continues bit for bit.

use dac_core::env::EnvSnapshot;
use dac_core::{ActionSpec, Env, EnvError, ObservationSpec, StepOutcome};

/// A point mass on a line, pushed towards the origin.
#[derive(Default)]
pub struct PointMass {
    position: f32,
    velocity: f32,
    t: u64,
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

    /// The whole state (f32 values round-trip exactly through f64).
    fn snapshot(&self) -> Option<EnvSnapshot> {
        let mut s = EnvSnapshot::default();
        s.f64s.insert(
            "point_mass".into(),
            vec![self.position.into(), self.velocity.into()],
        );
        s.u64s.insert("t".into(), vec![self.t]);
        s.u64s.insert("rng_state".into(), vec![self.rng_state]);
        Some(s)
    }

    fn restore(&mut self, s: &EnvSnapshot) -> Result<(), EnvError> {
        let [position, velocity] = s.f64s("point_mass")? else {
            return Err(EnvError::Other(
                "env snapshot: `point_mass` needs 2 values".into(),
            ));
        };
        (self.position, self.velocity) = (*position as f32, *velocity as f32);
        self.t = s.u64("t")?;
        self.rng_state = s.u64("rng_state")?;
        Ok(())
    }
}
