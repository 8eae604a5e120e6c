//! [`BroConfig`]: BRO's hyperparameters (its authors' released code) and
//! its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::backend::Backend;
use crate::config::{BroNetShape, Checked, CommonConfig, ConfigError, err, positive};
use crate::nets::Footprint;

use super::Bro;

/// BRO (Nauman et al., 2024, "Bigger, Regularized, Optimistic"): SAC with
/// BroNet critics and actors, quantile critics whose target and pi_c
/// objective average the two members, AdamW, and an optimistic mean-shift
/// actor with bounded adjusters. Defaults: the authors' released code
/// (naumix/BiggerRegularizedOptimistic, `configs/bro_default.py` and
/// `jaxrl/bro/bro_learner.py`; docs/references.md, BRO §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BroConfig {
    /// Shared hyperparameters. BRO: critic BroNet 512 x 2 blocks, actor
    /// BroNet 256 x 1, AdamW 1e-4, batch 128, temperature Adam beta1 0.5,
    /// `pessimism` 0 (the members' mean in the target and pi_c's objective;
    /// BRO's pessimism p is `pessimism = -p`).
    pub common: CommonConfig,
    /// Quantiles N per critic member (100, midpoint fractions).
    pub quantiles: usize,
    /// The quantile Huber loss's kappa (1.0).
    pub kappa: f64,
    /// The optimistic actor's std as a multiple of pi_c's (0.75).
    pub std_multiplier: f64,
    /// Target KL per action dimension k* (0.05).
    pub target_kl: f64,
    /// Initial optimism beta_o (1.0).
    pub init_optimism: f64,
    /// Initial KL weight (BRO's "regularizer", 0.25).
    pub init_kl_weight: f64,
    /// Log bounds of both adjusters: value in (e^lo, e^hi) ((-10, 7.5)).
    pub adjuster_log_bounds: (f64, f64),
    /// Adam learning rate of the adjusters (3e-5).
    pub adjustment_learning_rate: f64,
    /// Adam beta1 of the adjusters (0.5).
    pub adjustment_beta1: f64,
    /// The optimistic shift network's shape (BroNet 256 x 1 block).
    pub optimistic_bronet: BroNetShape,
    /// Orthogonal gain of the shift head (0.01).
    pub shift_gain: f64,
}

impl Default for BroConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                critic_bronet: Some(BroNetShape::CRITIC),
                actor_bronet: Some(BroNetShape::ACTOR),
                weight_decay: 1e-4,
                batch_size: 128,
                temperature_beta1: 0.5,
                pessimism: 0.0,
                ..CommonConfig::default()
            },
            quantiles: 100,
            kappa: 1.0,
            std_multiplier: 0.75,
            target_kl: 0.05,
            init_optimism: 1.0,
            init_kl_weight: 0.25,
            adjuster_log_bounds: (-10.0, 7.5),
            adjustment_learning_rate: 3e-5,
            adjustment_beta1: 0.5,
            optimistic_bronet: BroNetShape::ACTOR,
            shift_gain: 0.01,
        }
    }
}

impl BroConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<BroConfig>, ConfigError> {
        self.common.validate("")?;
        if self.quantiles == 0 {
            return Err(err("quantiles", 0, "an integer >= 1"));
        }
        positive("kappa", self.kappa)?;
        positive("std_multiplier", self.std_multiplier)?;
        positive("target_kl", self.target_kl)?;
        positive("adjustment_learning_rate", self.adjustment_learning_rate)?;
        if !(0.0..1.0).contains(&self.adjustment_beta1) {
            return Err(err(
                "adjustment_beta1",
                self.adjustment_beta1,
                "a number in [0, 1)",
            ));
        }
        let (lo, hi) = self.adjuster_log_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(err(
                "adjuster_log_bounds",
                format!("({lo}, {hi})"),
                "two finite numbers lo < hi",
            ));
        }
        let inside = |v: f64| v.is_finite() && v > lo.exp() && v < hi.exp();
        for (field, v) in [
            ("init_optimism", self.init_optimism),
            ("init_kl_weight", self.init_kl_weight),
        ] {
            if !inside(v) {
                return Err(err(
                    field,
                    v,
                    &format!(
                        "a number in (e^lo, e^hi) = ({:e}, {:e})",
                        lo.exp(),
                        hi.exp()
                    ),
                ));
            }
        }
        self.optimistic_bronet.validate("optimistic_bronet")?;
        positive("shift_gain", self.shift_gain)?;
        Ok(Checked(self))
    }
}

impl AlgoConfig for BroConfig {
    type Agent<B: Backend + 'static> = Bro<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        BroConfig::check(self)
    }

    fn common(&self) -> &CommonConfig {
        &self.common
    }

    /// pi_c and the quantile critic (`quantiles` outputs per member), and
    /// the optimistic actor, sized as pi_c.
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint {
        let mut f = Footprint::actor_and_critic(&self.common, obs_dim, action_dim, self.quantiles);
        f.networks
            .push(Footprint::actor(&self.common, obs_dim, action_dim));
        f
    }
    fn build<B: Backend + 'static>(
        backend: B,
        config: Checked<Self>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Bro<B> {
        Bro::new(backend, config, obs_dim, action_dim, seed)
    }
}
