//! [`AlgoConfig`]: a hyperparameter type that knows the agent it builds, so
//! that code above dac-core (the run machinery's algorithm registry, the
//! benchmarks) names each algorithm once and builds it on any backend.

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError};
use crate::nets::Footprint;

use super::Agent;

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

    /// The networks the agent trains, for the memory check: by default one
    /// Tanh-Normal actor and the critic ensemble of [`Self::common`] (DAC
    /// and BRO add their optimistic actor, BRO's critic has its quantiles).
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint {
        Footprint::actor_and_critic(self.common(), obs_dim, action_dim, 1)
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
