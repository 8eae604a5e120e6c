//! The classic torque-limited pendulum swing-up, with gym's `Pendulum-v1`
//! dynamics and reward: `g = 10`, `m = l = 1`, `dt = 0.05`, torque in
//! `[-2, 2]`, speed clipped to `[-8, 8]`, reward
//! `-(angle^2 + 0.1 speed^2 + 0.001 torque^2)`, 200 steps then truncation.
//! A random policy scores about -1200 per episode; -200 or better counts
//! as solved.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::env::{ActionSpec, Env, EnvError, EnvSnapshot, ObservationSpec, StepOutcome};

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
/// Seconds per step (gym's `dt`).
pub const DT: f64 = 0.05;
/// Steps of an episode: gym's time limit.
pub const EPISODE_STEPS: usize = 200;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;

/// Mean evaluation return at which the swing-up counts as solved.
pub const SOLVED_RETURN: f64 = -200.0;

/// Pendulum swing-up: observation `[cos th, sin th, th_dot]`, one torque.
#[derive(Clone, Debug)]
pub struct Pendulum {
    theta: f64,
    speed: f64,
    t: usize,
    horizon: usize,
    running: bool,
    rng: Xoshiro256PlusPlus,
}

impl Pendulum {
    /// A pendulum with gym's 200-step time limit.
    pub fn new() -> Self {
        Self {
            theta: 0.0,
            speed: 0.0,
            t: 0,
            horizon: EPISODE_STEPS,
            running: false,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = self.theta.cos() as f32;
        obs[1] = self.theta.sin() as f32;
        obs[2] = self.speed as f32;
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Env for Pendulum {
    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec { dim: 3 }
    }

    fn action_spec(&self) -> ActionSpec {
        ActionSpec {
            low: vec![-MAX_TORQUE as f32],
            high: vec![MAX_TORQUE as f32],
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        }
        self.theta = self
            .rng
            .random_range(-std::f64::consts::PI..std::f64::consts::PI);
        self.speed = self.rng.random_range(-1.0..1.0);
        self.t = 0;
        self.running = true;
        self.write_obs(obs);
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if !self.running {
            return Err(EnvError::NeedsReset);
        }
        if action.len() != 1 || !action[0].is_finite() {
            return Err(EnvError::InvalidAction(format!(
                "pendulum expects 1 finite torque, got {action:?}"
            )));
        }
        let u = (action[0] as f64).clamp(-MAX_TORQUE, MAX_TORQUE);
        let th = self.theta;
        let cost = angle_normalize(th).powi(2) + 0.1 * self.speed.powi(2) + 0.001 * u * u;
        let speed = self.speed + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT;
        self.speed = speed.clamp(-MAX_SPEED, MAX_SPEED);
        self.theta = th + self.speed * DT;
        self.t += 1;
        self.write_obs(obs);
        let truncated = self.t >= self.horizon;
        self.running = !truncated;
        Ok(StepOutcome {
            reward: -cost,
            terminated: false,
            truncated,
        })
    }

    fn snapshot(&self) -> Option<EnvSnapshot> {
        let mut s = EnvSnapshot::default();
        s.f64s.insert("theta".into(), vec![self.theta]);
        s.f64s.insert("speed".into(), vec![self.speed]);
        s.u64s.insert("t".into(), vec![self.t as u64]);
        s.u64s
            .insert("running".into(), vec![u64::from(self.running)]);
        s.rngs.insert("rng".into(), self.rng.clone());
        Some(s)
    }

    fn restore(&mut self, s: &EnvSnapshot) -> Result<(), EnvError> {
        let (theta, speed) = (s.f64("theta")?, s.f64("speed")?);
        let t = s.u64("t")? as usize;
        if t > self.horizon {
            return Err(EnvError::Other(format!(
                "pendulum snapshot: t = {t} is past the horizon {}",
                self.horizon
            )));
        }
        let running = s.u64("running")? != 0;
        self.rng = s.rng("rng")?.clone();
        (self.theta, self.speed, self.t, self.running) = (theta, speed, t, running);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_gym_dynamics_and_truncates_at_200() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset(Some(3), &mut obs).unwrap();
        let (th, sp) = (env.theta, env.speed);
        let out = env.step(&[1.0], &mut obs).unwrap();
        let want_cost = angle_normalize(th).powi(2) + 0.1 * sp * sp + 0.001;
        assert!((out.reward + want_cost).abs() < 1e-12);
        let new_sp = (sp + (15.0 * th.sin() + 3.0) * 0.05).clamp(-8.0, 8.0);
        assert!((env.speed - new_sp).abs() < 1e-12);
        assert!((env.theta - (th + new_sp * 0.05)).abs() < 1e-12);
        let mut n = 1;
        while !env.step(&[0.0], &mut obs).unwrap().truncated {
            n += 1;
        }
        assert_eq!(n + 1, 200);
        assert!(matches!(
            env.step(&[0.0], &mut obs),
            Err(EnvError::NeedsReset)
        ));
    }
}
