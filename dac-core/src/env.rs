//! The environment interface the trainer drives, and the action-repeat wrapper.
//!
//! Observations and actions cross this boundary as `f32` slices written into
//! caller-owned buffers, so a step allocates nothing. `terminated` (a true
//! terminal state: the TD target does not bootstrap) and `truncated` (a time
//! limit: the TD target still bootstraps) are kept apart on purpose.

use std::collections::BTreeMap;

use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Box bounds of a continuous action space, one pair per action dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionSpec {
    /// Lower bound of each action dimension.
    pub low: Vec<f32>,
    /// Upper bound of each action dimension.
    pub high: Vec<f32>,
}

impl ActionSpec {
    /// An action space of `dim` dimensions, each in `[-1, 1]`.
    pub fn symmetric(dim: usize) -> Self {
        Self {
            low: vec![-1.0; dim],
            high: vec![1.0; dim],
        }
    }

    /// Number of action dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Maps an action in `[-1, 1]^d` (what the agents emit) onto the box,
    /// clipping first so out-of-range values never reach the environment.
    pub fn rescale_from_unit(&self, unit: &[f32], out: &mut [f32]) {
        for (i, (o, &u)) in out.iter_mut().zip(unit).enumerate() {
            let u = u.clamp(-1.0, 1.0);
            *o = self.low[i] + 0.5 * (u + 1.0) * (self.high[i] - self.low[i]);
        }
    }
}

/// Shape of the (flat) observation vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObservationSpec {
    /// Length of the flattened observation.
    pub dim: usize,
}

/// What one environment step returns besides the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// Reward for this step.
    pub reward: f64,
    /// A true terminal state was reached: the value of the next state is zero.
    pub terminated: bool,
    /// The episode was cut by a time limit: the next state still has a value.
    pub truncated: bool,
}

impl StepOutcome {
    /// Whether the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Errors an environment can report.
#[derive(Debug, Error)]
pub enum EnvError {
    /// The simulation produced a non-finite state or a physics warning; the
    /// caller should reset. Nothing from this step may be stored.
    #[error("simulation diverged: {reason}")]
    Diverged {
        /// What was detected (e.g. "non-finite qacc" or "MuJoCo warning BADQACC").
        reason: String,
    },
    /// The action has the wrong length or non-finite entries.
    #[error("invalid action: {0}")]
    InvalidAction(String),
    /// `step` was called before `reset` or after the episode ended.
    #[error("step called without a running episode; call reset first")]
    NeedsReset,
    /// Any other failure (model files, library, I/O).
    #[error("{0}")]
    Other(String),
}

/// An environment's complete mid-episode state, opaque to the trainer:
/// named f64 vectors, u64 vectors and RNG states, so that a checkpoint taken
/// mid-episode continues the episode bit for bit (f64 values round-trip
/// exactly through the CLI's JSON metadata). Each environment picks its own
/// names; a wrapper adds its own beside its inner environment's.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnvSnapshot {
    /// Real-valued state (positions, velocities, model edits).
    pub f64s: BTreeMap<String, Vec<f64>>,
    /// Integer state (step counters, flags as 0/1).
    pub u64s: BTreeMap<String, Vec<u64>>,
    /// Random-number generator states.
    pub rngs: BTreeMap<String, Xoshiro256PlusPlus>,
}

impl EnvSnapshot {
    /// The f64 vector `name`, or an error naming it.
    pub fn f64s(&self, name: &str) -> Result<&[f64], EnvError> {
        self.f64s
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| missing("f64", name))
    }

    /// The single f64 `name`, or an error naming it.
    pub fn f64(&self, name: &str) -> Result<f64, EnvError> {
        match self.f64s(name)? {
            [x] => Ok(*x),
            v => Err(EnvError::Other(format!(
                "env snapshot: `{name}` has {} values, expected 1",
                v.len()
            ))),
        }
    }

    /// The single u64 `name`, or an error naming it.
    pub fn u64(&self, name: &str) -> Result<u64, EnvError> {
        match self.u64s.get(name).map(Vec::as_slice) {
            Some([x]) => Ok(*x),
            Some(v) => Err(EnvError::Other(format!(
                "env snapshot: `{name}` has {} values, expected 1",
                v.len()
            ))),
            None => Err(missing("u64", name)),
        }
    }

    /// The RNG state `name`, or an error naming it.
    pub fn rng(&self, name: &str) -> Result<&Xoshiro256PlusPlus, EnvError> {
        self.rngs.get(name).ok_or_else(|| missing("rng", name))
    }
}

fn missing(kind: &str, name: &str) -> EnvError {
    EnvError::Other(format!(
        "env snapshot lacks {kind} entry `{name}` (another task or wrapper?)"
    ))
}

/// A continuous-control environment.
///
/// Implement this for your own task to train it with dac-core's agents; see
/// `examples/custom_env.rs`.
pub trait Env {
    /// Shape of the observation.
    fn observation_spec(&self) -> ObservationSpec;
    /// Bounds of the action.
    fn action_spec(&self) -> ActionSpec;
    /// Starts a new episode and writes the first observation into `obs`.
    /// `Some(seed)` reseeds the environment's random state; `None` continues it.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError>;
    /// Applies `action` (within the action spec's bounds) and writes the next
    /// observation into `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError>;
    /// The complete current state, from which [`Self::restore`] continues
    /// the running episode bit for bit; `None` (the default) when the
    /// environment cannot snapshot itself, and then the trainer checkpoints
    /// only between episodes.
    fn snapshot(&self) -> Option<EnvSnapshot> {
        None
    }
    /// Puts the environment into a [`Self::snapshot`] of the same task;
    /// errors name what does not fit. The default refuses.
    fn restore(&mut self, _snapshot: &EnvSnapshot) -> Result<(), EnvError> {
        Err(EnvError::Other(
            "this environment cannot restore a mid-episode snapshot".into(),
        ))
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn observation_spec(&self) -> ObservationSpec {
        (**self).observation_spec()
    }
    fn action_spec(&self) -> ActionSpec {
        (**self).action_spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        (**self).reset(seed, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        (**self).step(action, obs)
    }
    fn snapshot(&self) -> Option<EnvSnapshot> {
        (**self).snapshot()
    }
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<(), EnvError> {
        (**self).restore(snapshot)
    }
}

/// Repeats each action `repeat` times: rewards are summed, the last
/// observation is returned, and the repetition stops early at episode end.
#[derive(Debug)]
pub struct ActionRepeat<E> {
    inner: E,
    repeat: usize,
}

impl<E: Env> ActionRepeat<E> {
    /// Wraps `inner`; `repeat` must be at least 1.
    pub fn new(inner: E, repeat: usize) -> Result<Self, EnvError> {
        if repeat == 0 {
            return Err(EnvError::Other(
                "action_repeat must be at least 1, got 0".to_string(),
            ));
        }
        Ok(Self { inner, repeat })
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// The wrapped environment, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }
}

impl<E: Env> Env for ActionRepeat<E> {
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
        let mut total = StepOutcome {
            reward: 0.0,
            terminated: false,
            truncated: false,
        };
        for _ in 0..self.repeat {
            let o = self.inner.step(action, obs)?;
            total.reward += o.reward;
            total.terminated = o.terminated;
            total.truncated = o.truncated;
            if o.done() {
                break;
            }
        }
        Ok(total)
    }
    // Stateless itself: a step is either repeated whole or not at all.
    fn snapshot(&self) -> Option<EnvSnapshot> {
        self.inner.snapshot()
    }
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<(), EnvError> {
        self.inner.restore(snapshot)
    }
}
