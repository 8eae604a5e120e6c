//! [`CrossQConfig`]: CrossQ's hyperparameters (the released `train.py`'s
//! `crossq` settings) and its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::AlgoConfig;
use crate::agents::adjusters::{Adjust, Adjusters, Scale};
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError, err, positive};
use crate::nets::{Footprint, NetworkFootprint, RenormHyper};
use crate::optim::AdamHyper;

use super::CrossQ;

/// CrossQ (Bhatt et al., 2024): SAC with batch-renormalised critic and
/// actor, no target network, and the critic's current and next
/// state-action pairs in one joint batch. Defaults are `train.py --algo
/// crossq`'s: critics (2048, 2048), actor (256, 256), Adam lr 1e-3 with
/// beta1 0.5, policy delay 3, batch-renorm momentum 0.99, target entropy
/// `-|A|`, initial temperature 1 with its own Adam (lr 1e-3, beta1 0.9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CrossQConfig {
    /// Shared hyperparameters. CrossQ's networks are its own, so
    /// `critic_layer_norm`, `critic_bronet`, `actor_bronet`, `weight_decay`,
    /// `polyak` (no target network: 1) and `pessimism` (the minimum over the
    /// critics: -1) must keep CrossQ's values.
    pub common: CommonConfig,
    /// Adam beta1 of the actor and the critics (0.5).
    pub adam_beta1: f64,
    /// Critic steps per actor and temperature step (3).
    pub policy_delay: usize,
    /// The batch renormalisation of every network, the actor's included
    /// (`bn_mode = "brn_actor"`, the released default).
    pub batch_renorm: RenormHyper,
    /// The actor's log-std is clipped into `[min, max]` ((-20, 2)).
    pub log_std_range: (f64, f64),
    /// DAC's decoupled optimistic actor on these critics (`dac-crossq`);
    /// none (default): CrossQ's single actor.
    pub optimism: Option<OptimismConfig>,
}

/// DAC's optimistic actor pi_o (paper eqs. 7-10) on another algorithm's
/// critics (`dac-crossq`, `dac-simbav2`): it
/// explores at `std_multiplier` times its std, maximises
/// `Q_mu + beta_ub Q_sigma` over the critics' running statistics with the
/// penalty `min(tau, kl_weight_cap) KL(pi_o || pi_c)`, and `beta_ub` and
/// `tau` follow the KL to `target_kl`. Defaults are DAC's Table 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimismConfig {
    /// Initial optimism beta_ub_0 (0.0).
    pub init_optimism: f64,
    /// Initial KL weight tau_0 (1.0).
    pub init_kl_weight: f64,
    /// Cap on tau inside pi_o's loss (20).
    pub kl_weight_cap: f64,
    /// Target KL per action dimension KL* (0.5).
    pub target_kl: f64,
    /// Std multiplier f_sigma of pi_o's exploration and loss (1.25).
    pub std_multiplier: f64,
    /// Adam learning rate of log(beta_ub + 1) and log(tau) (3e-5).
    pub adjustment_learning_rate: f64,
    /// Adam beta1 of those adjusters (0.5).
    pub adjustment_beta1: f64,
}

impl Default for OptimismConfig {
    fn default() -> Self {
        Self {
            init_optimism: 0.0,
            init_kl_weight: 1.0,
            kl_weight_cap: 20.0,
            target_kl: 0.5,
            std_multiplier: 1.25,
            adjustment_learning_rate: 3e-5,
            adjustment_beta1: 0.5,
        }
    }
}

impl OptimismConfig {
    /// beta_ub and tau at their initial values on DAC's log scale, both
    /// adjusted, with the adjusters' Adam.
    pub(crate) fn adjusters(&self) -> Adjusters {
        Adjusters::new(
            Scale::Log,
            Adjust {
                optimism: true,
                kl_weight: true,
            },
            (self.init_optimism, self.init_kl_weight),
            self.target_kl,
            AdamHyper {
                lr: self.adjustment_learning_rate,
                beta1: self.adjustment_beta1,
                ..AdamHyper::NETWORK
            },
        )
    }

    /// Validates every field; errors name it under `optimism.`.
    pub fn check(&self) -> Result<(), ConfigError> {
        if !(self.init_optimism.is_finite() && self.init_optimism > -1.0) {
            return Err(err(
                "optimism.init_optimism",
                self.init_optimism,
                "a finite number > -1",
            ));
        }
        positive("optimism.init_kl_weight", self.init_kl_weight)?;
        positive("optimism.kl_weight_cap", self.kl_weight_cap)?;
        positive("optimism.target_kl", self.target_kl)?;
        positive("optimism.std_multiplier", self.std_multiplier)?;
        positive(
            "optimism.adjustment_learning_rate",
            self.adjustment_learning_rate,
        )?;
        if !(0.0..1.0).contains(&self.adjustment_beta1) {
            return Err(err(
                "optimism.adjustment_beta1",
                self.adjustment_beta1,
                "a number in [0, 1)",
            ));
        }
        Ok(())
    }
}

impl Default for CrossQConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                actor_hidden: vec![256, 256],
                critic_hidden: vec![2048, 2048],
                num_critics: 2,
                critic_layer_norm: false,
                learning_rate: 1e-3,
                batch_size: 256,
                discount: 0.99,
                init_temperature: 1.0,
                temperature_learning_rate: 1e-3,
                target_entropy_per_dim: 1.0,
                polyak: 1.0,
                pessimism: -1.0,
                critic_bronet: None,
                actor_bronet: None,
                weight_decay: 0.0,
                temperature_beta1: 0.9,
            },
            adam_beta1: 0.5,
            policy_delay: 3,
            batch_renorm: RenormHyper::default(),
            log_std_range: (-20.0, 2.0),
            optimism: None,
        }
    }
}

impl CrossQConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<CrossQConfig>, ConfigError> {
        let c = &self.common;
        c.validate("common.")?;
        let own = "CrossQ's (its networks are batch-renormalised MLPs without a target)";
        if c.critic_layer_norm {
            return Err(err(
                "common.critic_layer_norm",
                true,
                &format!("false, {own}"),
            ));
        }
        if c.critic_bronet.is_some() {
            return Err(err(
                "common.critic_bronet",
                "a BroNet",
                &format!("none, {own}"),
            ));
        }
        if c.actor_bronet.is_some() {
            return Err(err(
                "common.actor_bronet",
                "a BroNet",
                &format!("none, {own}"),
            ));
        }
        if c.weight_decay != 0.0 {
            return Err(err(
                "common.weight_decay",
                c.weight_decay,
                "0 (CrossQ's Adam)",
            ));
        }
        if c.polyak != 1.0 {
            return Err(err(
                "common.polyak",
                c.polyak,
                "1.0 (CrossQ has no target network)",
            ));
        }
        if c.pessimism != -1.0 {
            return Err(err(
                "common.pessimism",
                c.pessimism,
                "-1.0 (CrossQ takes the minimum over its critics)",
            ));
        }
        if !(0.0..1.0).contains(&self.adam_beta1) {
            return Err(err("adam_beta1", self.adam_beta1, "a number in [0, 1)"));
        }
        if self.policy_delay == 0 {
            return Err(err("policy_delay", 0, "an integer >= 1"));
        }
        let r = &self.batch_renorm;
        if !(0.0..1.0).contains(&r.momentum) {
            return Err(err(
                "batch_renorm.momentum",
                r.momentum,
                "a number in [0, 1)",
            ));
        }
        positive("batch_renorm.eps", r.eps)?;
        if !(r.r_max.is_finite() && r.r_max >= 1.0) {
            return Err(err("batch_renorm.r_max", r.r_max, "a finite number >= 1"));
        }
        if !(r.d_max.is_finite() && r.d_max >= 0.0) {
            return Err(err("batch_renorm.d_max", r.d_max, "a finite number >= 0"));
        }
        let (lo, hi) = self.log_std_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(err(
                "log_std_range",
                format!("[{lo}, {hi}]"),
                "two finite numbers, the first below the second",
            ));
        }
        if let Some(o) = &self.optimism {
            o.check()?;
        }
        Ok(Checked(self))
    }
}

impl AlgoConfig for CrossQConfig {
    type Agent<B: Backend + 'static> = CrossQ<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        CrossQConfig::check(self)
    }

    fn common(&self) -> &CommonConfig {
        &self.common
    }

    /// The actor and the critic ensemble, neither with a target copy (the
    /// norms' few vectors per layer are left out).
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint {
        let mut f = Footprint::actor_and_critic(&self.common, obs_dim, action_dim, 1);
        for n in &mut f.networks {
            *n = NetworkFootprint {
                target: false,
                ..*n
            };
        }
        f
    }

    fn build<B: Backend + 'static>(
        backend: B,
        config: Checked<Self>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> CrossQ<B> {
        CrossQ::new(backend, config, obs_dim, action_dim, seed)
    }
}
