//! The environment interface the trainer drives, and the action-repeat wrapper.
//!
//! Observations and actions cross this boundary as `f32` slices written into
//! caller-owned buffers, so a step allocates nothing. `terminated` (a true
//! terminal state: the TD target does not bootstrap) and `truncated` (a time
//! limit: the TD target still bootstraps) are kept apart on purpose.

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
}
