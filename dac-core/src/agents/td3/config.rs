//! [`Td3Config`]: TD3's and ND-TOP's hyperparameters (Table 1) and their
//! [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError, err, positive};

use super::Td3;

/// When TD3's (and ND-TOP's) target critic and target actor move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetUpdate {
    /// With the delayed actor step, every `policy_delay` gradient steps
    /// (TD3, TOP).
    WithActor,
    /// After every gradient step (the released code's learner).
    EveryStep,
}

/// What TD3's deterministic actor maximises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Td3Objective {
    /// The first critic, `Q1(s, mu(s))` (TD3).
    FirstCritic,
    /// The bound `Q_mu + beta Q_sigma` with the TD target's beta (the
    /// released code's learner; ND-TOP with the bandit's beta).
    Bound,
}

/// TD3 (Fujimoto et al., 2018): a deterministic tanh actor, clipped double-Q
/// targets with target-policy smoothing, a delayed actor. Table 1 values;
/// `common`'s temperature fields are unused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Shared hyperparameters (no LayerNorm; `pessimism` is the TD
    /// target's beta, -1 = the min of the two target critics).
    pub common: CommonConfig,
    /// Gradient steps per actor step d (2).
    pub policy_delay: usize,
    /// Std of the Gaussian exploration noise on the post-tanh action
    /// (Table 1: 0.5; TD3's code 0.1).
    pub exploration_std: f64,
    /// Clip of the exploration noise (none: the action alone is clipped to
    /// [-1, 1]; Table 1's "exploration noise clip" is read as the target
    /// noise clip, A2).
    pub exploration_noise_clip: Option<f64>,
    /// Std of the target-policy smoothing noise (0.2).
    pub target_noise_std: f64,
    /// Clip of the target-policy smoothing noise (0.5).
    pub target_noise_clip: f64,
    /// When the targets move (TD3: with the actor).
    pub target_update: TargetUpdate,
    /// The actor's objective (TD3: Q1).
    pub objective: Td3Objective,
    /// ND-TOP: the bandit that picks beta (the TD target's and the
    /// actor's) per episode; none for TD3.
    pub bandit: Option<crate::bandit::BanditConfig>,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                critic_layer_norm: false,
                ..CommonConfig::default()
            },
            policy_delay: 2,
            exploration_std: 0.5,
            exploration_noise_clip: None,
            target_noise_std: 0.2,
            target_noise_clip: 0.5,
            target_update: TargetUpdate::WithActor,
            objective: Td3Objective::FirstCritic,
            bandit: None,
        }
    }
}

impl Td3Config {
    /// ND-TOP (App. G.1): TD3 whose beta, in the critic target and in the
    /// actor's bound `Q_mu + beta Q_sigma`, a bandit picks per episode.
    pub fn nd_top() -> Self {
        Self {
            objective: Td3Objective::Bound,
            bandit: Some(crate::bandit::BanditConfig::default()),
            ..Self::default()
        }
    }

    /// Validates every field.
    pub fn check(self) -> Result<Checked<Td3Config>, ConfigError> {
        self.common.validate("")?;
        if let Some(b) = self.common.actor_bronet {
            return Err(err(
                "actor_bronet",
                format!("{b:?}"),
                "none (TD3's deterministic actor is an MLP; use actor_hidden)",
            ));
        }
        if self.policy_delay == 0 {
            return Err(err("policy_delay", 0, "an integer >= 1"));
        }
        let non_negative = |field: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(err(field, x, "a finite number >= 0"))
            }
        };
        non_negative("exploration_std", self.exploration_std)?;
        if let Some(c) = self.exploration_noise_clip {
            non_negative("exploration_noise_clip", c)?;
        }
        non_negative("target_noise_std", self.target_noise_std)?;
        non_negative("target_noise_clip", self.target_noise_clip)?;
        if let Some(b) = &self.bandit {
            if b.arms.is_empty() || !b.arms.iter().all(|a| a.is_finite()) {
                return Err(err(
                    "bandit.arms",
                    format!("{:?}", b.arms),
                    "a non-empty list of finite betas",
                ));
            }
            positive("bandit.learning_rate", b.learning_rate)?;
            if b.window == 0 {
                return Err(err("bandit.window", 0, "an integer >= 1"));
            }
            if !(0.0..=1.0).contains(&b.decay) {
                return Err(err("bandit.decay", b.decay, "a number in [0, 1]"));
            }
        }
        Ok(Checked(self))
    }
}

/// TD3, and ND-TOP (TD3 with a bandit over beta, [`Td3Config::nd_top`]).
impl AlgoConfig for Td3Config {
    type Agent<B: Backend + 'static> = Td3<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        Td3Config::check(self)
    }

    fn common(&self) -> &CommonConfig {
        &self.common
    }
    fn build<B: Backend + 'static>(
        backend: B,
        config: Checked<Self>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Td3<B> {
        Td3::new(backend, config, obs_dim, action_dim, seed)
    }
}
