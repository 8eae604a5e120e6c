//! [`OacConfig`]: OAC's hyperparameters (Table 1) and its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError, err, positive};

use super::Oac;

/// How far OAC moves the exploration mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OacShift {
    /// `sqrt(2 delta)` in the covariance's norm, the maximiser of the
    /// linearised bound under `KL <= delta` (OAC's paper and code).
    Sqrt2Delta,
    /// `delta` itself (the released DAC code's OAC learner).
    Linear,
}

/// OAC (Ciosek et al., 2019): SAC, exploring with the mean shifted along
/// the gradient of the upper bound `Q_mu + beta_ub Q_sigma`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OacConfig {
    /// Shared hyperparameters (no LayerNorm), trained exactly as SAC.
    pub common: CommonConfig,
    /// beta_UB of the exploration bound (Table 1: 4.36).
    pub optimism: f64,
    /// The KL bound delta (Table 1: 3.69).
    pub kl_bound: f64,
    /// The shift's length rule (default `sqrt(2 delta)`, A10).
    pub shift: OacShift,
    /// Added to the gradient's norm before dividing (OAC: 1e-5).
    pub norm_eps: f64,
}

impl Default for OacConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                critic_layer_norm: false,
                ..CommonConfig::default()
            },
            optimism: 4.36,
            kl_bound: 3.69,
            shift: OacShift::Sqrt2Delta,
            norm_eps: 1e-5,
        }
    }
}

impl OacConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<OacConfig>, ConfigError> {
        self.common.validate("")?;
        if !self.optimism.is_finite() {
            return Err(err("optimism", self.optimism, "a finite number"));
        }
        if !(self.kl_bound.is_finite() && self.kl_bound >= 0.0) {
            return Err(err("kl_bound", self.kl_bound, "a finite number >= 0"));
        }
        positive("norm_eps", self.norm_eps)?;
        Ok(Checked(self))
    }

    /// The Mahalanobis length of the shift: `sqrt(2 delta)` or `delta`.
    pub fn shift_length(&self) -> f64 {
        match self.shift {
            OacShift::Sqrt2Delta => (2.0 * self.kl_bound).sqrt(),
            OacShift::Linear => self.kl_bound,
        }
    }
}

impl AlgoConfig for OacConfig {
    type Agent<B: Backend + 'static> = Oac<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        OacConfig::check(self)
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
    ) -> Oac<B> {
        Oac::new(backend, config, obs_dim, action_dim, seed)
    }
}
