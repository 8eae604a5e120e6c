//! [`SacConfig`]: SAC's hyperparameters (the shared ones only, without
//! LayerNorm) and its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError};

use super::Sac;

/// SAC, the paper's baseline: one actor maximising the lower bound, a
/// critic ensemble without LayerNorm by default, auto-tuned temperature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Shared hyperparameters.
    pub common: CommonConfig,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                critic_layer_norm: false,
                ..CommonConfig::default()
            },
        }
    }
}

impl SacConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<SacConfig>, ConfigError> {
        self.common.validate("")?;
        Ok(Checked(self))
    }
}

impl AlgoConfig for SacConfig {
    type Agent<B: Backend + 'static> = Sac<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        SacConfig::check(self)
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
    ) -> Sac<B> {
        Sac::new(backend, config, obs_dim, action_dim, seed)
    }
}
