//! [`TrainerConfig`], the training loop's schedule, and where and when its
//! full-parameter resets fall ([`ResetInit`], [`ResetTiming`]).

use serde::{Deserialize, Serialize};

use super::checked::err;
use super::{Checked, ConfigError};

/// Where the parameters of a full reset come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetInit {
    /// Restore the exact step-0 parameters (re-run the initialisation from
    /// the agent's seed); the agent's noise streams run on.
    Initial,
    /// Re-run the agent's construction: the step-0 parameters and its noise
    /// streams from their start, as the released DAC and BRO code's
    /// `reset()` (`init_models(self.seeds)`, which returns the initial
    /// parameters and the initial random key) does. The default.
    #[default]
    Rerun,
    /// Draw new parameters from a seed derived from the agent's seed and the
    /// reset step, as Nikishin et al. (2022) do.
    Fresh,
}

impl ResetInit {
    /// Whether a reset also rewinds the agent's noise streams.
    pub fn rewinds_noise(self) -> bool {
        self == ResetInit::Rerun
    }
}

/// Where in an agent step a full-parameter reset falls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetTiming {
    /// After the step's gradient steps and its evaluation, as the DAC
    /// authors' `train_parallel.py` runs it (`agent.update`, then
    /// `evaluate_if_time_to`, then `if i in reset_list_: agent.reset()`):
    /// an evaluation at a reset step scores the pre-reset agent, and the
    /// next step's action is the first of the re-initialised one.
    #[default]
    AfterEvaluation,
    /// After the step's transition is stored and before its gradient steps,
    /// as BRO's released code runs it (`update(batches, i)` re-initialises
    /// before its gradient steps when `i` is in its reset list).
    BeforeUpdates,
}

/// The most episodes one evaluation may run: 10,000 episodes of a DMC
/// task are 10M environment steps, far past any protocol (the paper's 5,
/// BRO's 5 per seed); a larger count would keep one evaluation running
/// for days.
pub const MAX_EVAL_EPISODES: usize = 10_000;

/// The training loop's schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainerConfig {
    /// Agent steps to train for.
    pub total_steps: u64,
    /// Uniform-random steps before learning starts (paper 10,000).
    pub initial_steps: u64,
    /// Gradient steps per agent step (low replay 3, high 15).
    pub replay_ratio: usize,
    /// Replay capacity in transitions (1,000,000).
    pub replay_capacity: usize,
    /// Evaluate every this many agent steps (10,000).
    pub eval_every: u64,
    /// Episodes per evaluation (5).
    pub eval_episodes: usize,
    /// Master seed of the run (agent, replay sampling, envs).
    pub seed: u64,
    /// Agent steps at which every network, target, optimiser state and
    /// scalar of the agent is re-initialised ([`crate::Agent::reset`]); the
    /// replay buffer and the counters are kept. Empty (no resets) in the low
    /// replay regime; [`PAPER_RESET_STEPS`](super::PAPER_RESET_STEPS) for the SR- variants.
    pub reset_steps: Vec<u64>,
    /// Where the reset parameters come from.
    pub reset_init: ResetInit,
    /// Where in the step the reset falls (default: after the step's
    /// updates and evaluation, the DAC authors' loop; BRO's presets: before
    /// the updates).
    pub reset_timing: ResetTiming,
    /// Normalise the agent's observations by their running mean and
    /// variance ([`crate::agents::Normalized`]; SimbaV2's runs: true).
    pub normalize_observations: bool,
    /// Scale the agent's rewards by the running discounted return's spread
    /// ([`crate::agents::Normalized`]; SimbaV2's runs: true).
    pub normalize_rewards: bool,
    /// The reward scale's `g_max`: rewards are divided by at least
    /// `max |G| / g_max` (SimbaV2's `normalized_g_max`, 5).
    pub reward_g_max: f64,
}

impl Default for TrainerConfig {
    fn default() -> Self {
        Self {
            total_steps: 1_000_000,
            initial_steps: 10_000,
            replay_ratio: 3,
            replay_capacity: 1_000_000,
            eval_every: 10_000,
            eval_episodes: 5,
            seed: 0,
            reset_steps: Vec::new(),
            reset_init: ResetInit::Rerun,
            reset_timing: ResetTiming::AfterEvaluation,
            normalize_observations: false,
            normalize_rewards: false,
            reward_g_max: 5.0,
        }
    }
}

impl TrainerConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<TrainerConfig>, ConfigError> {
        if self.total_steps == 0 {
            return Err(err("total_steps", 0, "an integer >= 1"));
        }
        if self.replay_ratio == 0 {
            return Err(err("replay_ratio", 0, "an integer >= 1"));
        }
        if self.replay_capacity == 0 {
            return Err(err("replay_capacity", 0, "an integer >= 1"));
        }
        if self.eval_every == 0 {
            return Err(err("eval_every", 0, "an integer >= 1"));
        }
        if !(1..=MAX_EVAL_EPISODES).contains(&self.eval_episodes) {
            return Err(err(
                "eval_episodes",
                self.eval_episodes,
                "an integer from 1 to 10000",
            ));
        }
        if !(self.reward_g_max.is_finite() && self.reward_g_max > 0.0) {
            return Err(err(
                "reward_g_max",
                self.reward_g_max,
                "a finite number > 0",
            ));
        }
        if self.reset_steps.contains(&0) {
            return Err(err(
                "reset_steps",
                format!("{:?}", self.reset_steps),
                "agent steps >= 1",
            ));
        }
        Ok(Checked(self))
    }
}
