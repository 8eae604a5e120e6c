//! [`AlgoConfig`]: a hyperparameter type that knows the agent it builds, so
//! that code above dac-core (the run machinery's algorithm registry, the
//! benchmarks) names each algorithm once and builds it on any backend.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::backend::Backend;
use crate::config::{
    BroConfig, Checked, CommonConfig, ConfigError, DacConfig, OacConfig, RedqConfig, SacConfig,
    Td3Config,
};

use super::{Agent, Bro, Dac, Oac, Redq, Sac, Td3};

/// One algorithm's hyperparameters: validated by [`Self::check`], turned
/// into its agent by [`Self::build`] on any [`Backend`].
pub trait AlgoConfig:
    Clone + std::fmt::Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync + 'static
{
    /// The agent these hyperparameters configure.
    type Agent<B: Backend + 'static>: Agent + 'static;

    /// Validates every value; the error names the field and what is allowed.
    fn check(self) -> Result<Checked<Self>, ConfigError>;

    /// The hyperparameters every agent shares (networks, optimiser, batch).
    fn common(&self) -> &CommonConfig;

    /// Actors the agent trains (DAC and BRO: a conservative and an
    /// optimistic one), for memory estimates.
    fn actors(&self) -> usize {
        1
    }

    /// Outputs of each critic member (BRO: its quantiles), for memory
    /// estimates.
    fn critic_outputs(&self) -> usize {
        1
    }

    /// The agent, with its initial parameters drawn from `seed`.
    fn build<B: Backend + 'static>(
        backend: B,
        config: Checked<Self>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Self::Agent<B>;
}

/// The `check` and `common` of a config type whose inherent `check` and
/// `common` field exist.
macro_rules! algo_config {
    ($config:ty, $agent:ident) => {
        fn check(self) -> Result<Checked<Self>, ConfigError> {
            <$config>::check(self)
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
        ) -> $agent<B> {
            $agent::new(backend, config, obs_dim, action_dim, seed)
        }
    };
}

impl AlgoConfig for DacConfig {
    type Agent<B: Backend + 'static> = Dac<B>;
    algo_config!(DacConfig, Dac);
    fn actors(&self) -> usize {
        2
    }
}

impl AlgoConfig for SacConfig {
    type Agent<B: Backend + 'static> = Sac<B>;
    algo_config!(SacConfig, Sac);
}

/// TD3, and ND-TOP (TD3 with a bandit over beta, `Td3Config::nd_top`).
impl AlgoConfig for Td3Config {
    type Agent<B: Backend + 'static> = Td3<B>;
    algo_config!(Td3Config, Td3);
}

impl AlgoConfig for RedqConfig {
    type Agent<B: Backend + 'static> = Redq<B>;
    algo_config!(RedqConfig, Redq);
}

impl AlgoConfig for OacConfig {
    type Agent<B: Backend + 'static> = Oac<B>;
    algo_config!(OacConfig, Oac);
}

impl AlgoConfig for BroConfig {
    type Agent<B: Backend + 'static> = Bro<B>;
    algo_config!(BroConfig, Bro);
    fn actors(&self) -> usize {
        2
    }
    fn critic_outputs(&self) -> usize {
        self.quantiles
    }
}
