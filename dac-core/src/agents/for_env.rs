//! Agents sized from an environment: `Dac::for_env(backend, config, &env,
//! seed)` instead of typing the observation and action widths by hand.

use crate::backend::Backend;
use crate::config::Checked;
use crate::env::Env;

use super::{Dac, DacConfig, Sac, SacConfig};

impl<B: Backend> Dac<B> {
    /// [`Dac::new`] with the observation and action widths of `env`.
    pub fn for_env<E: Env + ?Sized>(
        backend: B,
        config: Checked<DacConfig>,
        env: &E,
        seed: u64,
    ) -> Self {
        let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
        Self::new(backend, config, o, a, seed)
    }
}

impl<B: Backend> Sac<B> {
    /// [`Sac::new`] with the observation and action widths of `env`.
    pub fn for_env<E: Env + ?Sized>(
        backend: B,
        config: Checked<SacConfig>,
        env: &E,
        seed: u64,
    ) -> Self {
        let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
        Self::new(backend, config, o, a, seed)
    }
}
