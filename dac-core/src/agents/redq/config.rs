//! [`RedqConfig`]: RedQ's hyperparameters and its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError, err};

use super::Redq;

/// RedQ (Chen et al., 2021): SAC with an ensemble of N critics, the TD
/// target's bound over a random subset of M target critics drawn per
/// gradient step, the actor on the mean of all N.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RedqConfig {
    /// Shared hyperparameters: `num_critics` is N (10), no LayerNorm;
    /// `pessimism` is the target's beta over the subset (-1: its min).
    pub common: CommonConfig,
    /// Subset size M (2).
    pub target_subset: usize,
    /// beta of the actor's objective `Q_mu + beta Q_sigma` over all N
    /// members (0: their mean).
    pub actor_pessimism: f64,
    /// Gradient steps per actor (and temperature) step. 1: every step, as
    /// the library's SAC; RedQ's own choice, one actor step per agent step
    /// after its critic steps, is this equal to the replay ratio (the
    /// `redq` preset: 15).
    pub actor_every: usize,
}

impl Default for RedqConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                num_critics: 10,
                critic_layer_norm: false,
                ..CommonConfig::default()
            },
            target_subset: 2,
            actor_pessimism: 0.0,
            actor_every: 1,
        }
    }
}

impl RedqConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<RedqConfig>, ConfigError> {
        self.common.validate("")?;
        let n = self.common.num_critics;
        if self.target_subset == 0 || self.target_subset > n {
            return Err(err(
                "target_subset",
                self.target_subset,
                &format!("an integer in [1, num_critics = {n}]"),
            ));
        }
        if !self.actor_pessimism.is_finite() {
            return Err(err(
                "actor_pessimism",
                self.actor_pessimism,
                "a finite number (0 = mean of the critics)",
            ));
        }
        if self.actor_every == 0 {
            return Err(err("actor_every", 0, "an integer >= 1"));
        }
        Ok(Checked(self))
    }
}

impl AlgoConfig for RedqConfig {
    type Agent<B: Backend + 'static> = Redq<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        RedqConfig::check(self)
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
    ) -> Redq<B> {
        Redq::new(backend, config, obs_dim, action_dim, seed)
    }
}
