//! The agents: DAC (the paper's Algorithm 1) and its baselines SAC, TD3,
//! RedQ and OAC, and BRO (DAC's optimism with a scaled, regularised critic),
//! and the [`Agent`] interface the trainer drives.

pub mod adjusters;
mod algo_config;
mod for_env;
mod metrics;
pub mod normalize;
mod optimistic_core;
pub mod soft_core;

// One line per algorithm: its folder (the agent in `mod.rs`, its config and
// `impl AlgoConfig` in `config.rs`) and the names it exports, which the
// crate root re-exports.
mod bro;
pub use bro::{Bro, BroConfig};
mod crossq;
pub use crossq::{CrossQ, CrossQConfig, OptimismConfig};
mod dac;
pub use dac::{CopySchedule, Dac, DacConfig, OptimisticInit};
mod oac;
pub use oac::{Oac, OacConfig, OacShift};
mod redq;
pub use redq::{Redq, RedqConfig};
mod sac;
pub use sac::{Sac, SacConfig};
mod simbav2;
pub use simbav2::{HyperSize, SimbaV2, SimbaV2Config};
mod td3;
pub use td3::{TargetUpdate, Td3, Td3Config, Td3Objective};

pub use algo_config::AlgoConfig;
pub use metrics::{
    AlgoMetrics, BroMetrics, DacMetrics, Metric, OptimisticStep, Temperature, UpdateMetrics,
};
pub use normalize::{NormalizeConfig, Normalized, RunningMeanStd};

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::config::ResetInit;
use crate::real::Real;
use crate::replay::Batch;
use crate::state::{AgentState, StateError};

/// The RNG an agent draws its initial parameters from: seeded by `seed` at
/// construction and at an [`ResetInit::Initial`] or [`ResetInit::Rerun`] reset (so the parameters
/// repeat bit for bit), by a mix of `seed` and the reset `step` at a
/// [`ResetInit::Fresh`] one.
pub fn init_rng(seed: u64, init: ResetInit, step: u64) -> Xoshiro256PlusPlus {
    match init {
        ResetInit::Initial | ResetInit::Rerun => Xoshiro256PlusPlus::seed_from_u64(seed),
        // A fixed odd multiplier spreads the step over the seed's bits.
        ResetInit::Fresh => Xoshiro256PlusPlus::seed_from_u64(
            seed ^ step.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03),
        ),
    }
}

/// An agent's noise stream: seeded by its seed mixed with a per-algorithm
/// `salt`, so it never repeats the stream its parameters were drawn from.
/// [`ResetInit::Rerun`] rewinds it by calling this again.
pub fn noise_rng(seed: u64, salt: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed ^ salt)
}

/// Fills `buf` with standard-normal draws (as f64, then rounded), so every
/// backend and precision sees the same noise stream.
pub fn fill_noise<T: Real>(rng: &mut Xoshiro256PlusPlus, buf: &mut [T]) {
    for x in buf {
        *x = T::of(rng.sample::<f64, _>(StandardNormal));
    }
}

/// An off-policy agent the [`crate::trainer::Trainer`] can drive.
pub trait Agent {
    /// Algorithm name, e.g. `dac`.
    fn name(&self) -> &'static str;
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Minibatch size one update expects.
    fn batch_size(&self) -> usize;
    /// An exploration action in `[-1, 1]` for one observation.
    fn explore(&mut self, obs: &[f32], action: &mut [f32]);
    /// The evaluation action (deterministic, conservative policy).
    fn act(&mut self, obs: &[f32], action: &mut [f32]);
    /// One gradient step on `batch`.
    fn update(&mut self, batch: &Batch) -> &UpdateMetrics;
    /// Called after every agent (environment) step, once its transition is
    /// stored and before that step's gradient steps (Algorithm 1, lines 4-8),
    /// with the number of agent steps taken so far; runs per-step schedules
    /// such as DAC's copy.
    fn on_agent_step(&mut self, _step: u64) {}
    /// Full-parameter reset (the SR- variants; Nikishin et al., 2022): every
    /// network, target network, optimiser state, temperature and adjuster
    /// is re-initialised as at construction, from the agent's seed
    /// ([`ResetInit::Initial`] and [`ResetInit::Rerun`], bit-identical to
    /// step 0) or from a seed derived from it and `step`
    /// ([`ResetInit::Fresh`]). The noise streams keep running, except under
    /// [`ResetInit::Rerun`], which rewinds them to where construction left
    /// them (the agent is then as if built anew). The trainer calls this at its
    /// `reset_steps`: after that step's gradient steps and evaluation, or
    /// (BRO's loop, [`crate::config::ResetTiming::BeforeUpdates`]) right
    /// before [`Self::on_agent_step`].
    fn reset(&mut self, init: ResetInit, step: u64);
    /// Called after every training environment step, the uniform warm-up's
    /// included, with the step's next observation, reward and end flags
    /// (the [`Normalized`] wrapper's statistics learn from them).
    fn observe(&mut self, _next_obs: &[f32], _reward: f64, _terminated: bool, _truncated: bool) {}
    /// Called when a training episode ends, with its undiscounted return
    /// (ND-TOP's bandit learns from it and picks the next episode's beta).
    fn on_episode_end(&mut self, _episode_return: f64) {}
    /// Everything needed to continue training exactly: parameters, targets,
    /// Adam states, scalars and RNG states.
    fn export_state(&self) -> AgentState;
    /// Restores an [`Self::export_state`] snapshot; refuses one of another
    /// algorithm or network layout, naming what differs.
    fn import_state(&mut self, state: &AgentState) -> Result<(), StateError>;
}

impl<A: Agent + ?Sized> Agent for Box<A> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn obs_dim(&self) -> usize {
        (**self).obs_dim()
    }
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn batch_size(&self) -> usize {
        (**self).batch_size()
    }
    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        (**self).explore(obs, action)
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        (**self).act(obs, action)
    }
    fn update(&mut self, batch: &Batch) -> &UpdateMetrics {
        (**self).update(batch)
    }
    fn on_agent_step(&mut self, step: u64) {
        (**self).on_agent_step(step)
    }
    fn reset(&mut self, init: ResetInit, step: u64) {
        (**self).reset(init, step)
    }
    fn on_episode_end(&mut self, episode_return: f64) {
        (**self).on_episode_end(episode_return)
    }
    fn observe(&mut self, next_obs: &[f32], reward: f64, terminated: bool, truncated: bool) {
        (**self).observe(next_obs, reward, terminated, truncated)
    }
    fn export_state(&self) -> AgentState {
        (**self).export_state()
    }
    fn import_state(&mut self, state: &AgentState) -> Result<(), StateError> {
        (**self).import_state(state)
    }
}
