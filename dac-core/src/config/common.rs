//! [`CommonConfig`], the hyperparameters every agent shares (networks,
//! optimiser, batch, temperature), and [`BroNetShape`], a BroNet's shape.

use serde::{Deserialize, Serialize};

use super::ConfigError;
use super::checked::{err, hidden_sizes, positive, unit_half_open};

/// A BroNet's shape (Nauman et al., 2024; see [`crate::MlpSpec::bronet`]):
/// a `width`-wide input layer, `blocks` residual blocks, then the head.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BroNetShape {
    /// Width of every hidden layer (BRO: critic 512, actors 256).
    pub width: usize,
    /// Residual blocks (BRO: critic 2, actors 1).
    pub blocks: usize,
}

impl BroNetShape {
    /// BRO's critic: width 512, 2 blocks.
    pub const CRITIC: BroNetShape = BroNetShape {
        width: 512,
        blocks: 2,
    };
    /// BRO's actors: width 256, 1 block.
    pub(crate) const ACTOR: BroNetShape = BroNetShape {
        width: 256,
        blocks: 1,
    };

    pub(crate) fn validate(&self, field: &str) -> Result<(), ConfigError> {
        if self.width == 0 {
            return Err(err(&format!("{field}.width"), 0, "an integer >= 1"));
        }
        Ok(())
    }
}

/// What SAC and DAC share: critic ensemble, conservative actor, temperature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommonConfig {
    /// Hidden widths of each actor (Table 1 "network size": (256, 256)).
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of each critic member (Table 1: (256, 256)).
    pub critic_hidden: Vec<usize>,
    /// Number of critics k in the ensemble (2).
    pub num_critics: usize,
    /// LayerNorm before each critic hidden activation (DAC: true; SAC: false).
    pub critic_layer_norm: bool,
    /// Adam learning rate of every network (3e-4).
    pub learning_rate: f64,
    /// Minibatch size B (256).
    pub batch_size: usize,
    /// Discount gamma (0.99).
    pub discount: f64,
    /// Initial entropy temperature alpha_0 (1.0).
    pub init_temperature: f64,
    /// Adam learning rate of log(alpha) (3e-4).
    pub temperature_learning_rate: f64,
    /// Target entropy H* per action dimension: H* = -`target_entropy_per_dim`
    /// * |A| (0.5, i.e. Table 1's |A|/2 as a target log-prob).
    pub target_entropy_per_dim: f64,
    /// Polyak weight of the target critic (Table 1 "tau", 0.005).
    pub polyak: f64,
    /// Pessimism beta_lb, paper convention: Q_lb = Q_mu + beta_lb * Q_sigma.
    /// The default -1.0 is, for two critics, the minimum of the two.
    pub pessimism: f64,
    /// Each critic member as a BroNet of this shape instead of the MLP of
    /// `critic_hidden` (which, and `critic_layer_norm`, are then unused).
    /// None (default): the MLP.
    pub critic_bronet: Option<BroNetShape>,
    /// The Tanh-Normal actors as BroNets of this shape instead of the MLP
    /// of `actor_hidden` (SAC, DAC, RedQ, OAC, BRO; not TD3 and ND-TOP).
    pub actor_bronet: Option<BroNetShape>,
    /// Decoupled weight decay of every network's optimiser: 0 (default) is
    /// Adam, > 0 AdamW with that decay (BRO: 1e-4), on every parameter.
    pub weight_decay: f64,
    /// Adam beta1 of log(alpha) (0.9; BRO: 0.5).
    pub temperature_beta1: f64,
}

impl Default for CommonConfig {
    fn default() -> Self {
        Self {
            actor_hidden: vec![256, 256],
            critic_hidden: vec![256, 256],
            num_critics: 2,
            critic_layer_norm: true,
            learning_rate: 3e-4,
            batch_size: 256,
            discount: 0.99,
            init_temperature: 1.0,
            temperature_learning_rate: 3e-4,
            target_entropy_per_dim: 0.5,
            polyak: 0.005,
            pessimism: -1.0,
            critic_bronet: None,
            actor_bronet: None,
            weight_decay: 0.0,
            temperature_beta1: 0.9,
        }
    }
}

impl CommonConfig {
    /// The networks' optimiser: Adam at `learning_rate`, AdamW when
    /// `weight_decay > 0`.
    pub(crate) fn network_adam(&self) -> crate::optim::AdamHyper {
        crate::optim::AdamHyper {
            lr: self.learning_rate,
            weight_decay: self.weight_decay,
            ..crate::optim::AdamHyper::NETWORK
        }
    }

    /// Checks every shared field; an error names the field with `prefix`
    /// before it (`"common."` where the table nests it). An algorithm's
    /// own config calls it from its `check`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let f = |name: &str| format!("{prefix}{name}");
        hidden_sizes(&f("actor_hidden"), &self.actor_hidden)?;
        hidden_sizes(&f("critic_hidden"), &self.critic_hidden)?;
        if self.num_critics < 2 {
            return Err(err(&f("num_critics"), self.num_critics, "an integer >= 2"));
        }
        positive(&f("learning_rate"), self.learning_rate)?;
        if self.batch_size == 0 {
            return Err(err(&f("batch_size"), 0, "an integer >= 1"));
        }
        unit_half_open(&f("discount"), self.discount)?;
        positive(&f("init_temperature"), self.init_temperature)?;
        positive(
            &f("temperature_learning_rate"),
            self.temperature_learning_rate,
        )?;
        if !self.target_entropy_per_dim.is_finite() {
            return Err(err(
                &f("target_entropy_per_dim"),
                self.target_entropy_per_dim,
                "a finite number",
            ));
        }
        unit_half_open(&f("polyak"), self.polyak)?;
        if !self.pessimism.is_finite() {
            return Err(err(
                &f("pessimism"),
                self.pessimism,
                "a finite number (-1.0 = min of two critics)",
            ));
        }
        if let Some(b) = &self.critic_bronet {
            b.validate(&f("critic_bronet"))?;
        }
        if let Some(b) = &self.actor_bronet {
            b.validate(&f("actor_bronet"))?;
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(err(
                &f("weight_decay"),
                self.weight_decay,
                "a finite number >= 0 (0 = Adam, > 0 = AdamW)",
            ));
        }
        if !(0.0..1.0).contains(&self.temperature_beta1) {
            return Err(err(
                &f("temperature_beta1"),
                self.temperature_beta1,
                "a number in [0, 1)",
            ));
        }
        Ok(())
    }
}
