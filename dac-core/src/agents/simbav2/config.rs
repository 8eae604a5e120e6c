//! [`SimbaV2Config`]: SimbaV2's hyperparameters (the released
//! `configs/agent/simbaV2.yaml` with `configs/online_rl.yaml` and
//! `configs/env/dmc.yaml`) and its [`AlgoConfig`].

use serde::{Deserialize, Serialize};

use crate::agents::{AlgoConfig, OptimismConfig};
use crate::backend::Backend;
use crate::config::{Checked, CommonConfig, ConfigError, err, positive};
use crate::nets::{Footprint, HyperShape, NetworkFootprint};

use super::SimbaV2;

/// One hyperspherical network's size (`*_num_blocks`, `*_hidden_dim`,
/// `*_c_shift`; the scalers' and interpolation's constants follow from them
/// as the released config computes them).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HyperSize {
    /// Hidden width (actor 128, critic 512).
    pub hidden: usize,
    /// LERP blocks (actor 1, critic 2).
    pub blocks: usize,
    /// The constant appended to the input (3).
    pub c_shift: f64,
}

impl HyperSize {
    /// The shape: `scaler_init = scaler_scale = sqrt(2 / hidden)`,
    /// `alpha_init = 1 / (blocks + 1)`, `alpha_scale = 1 / sqrt(hidden)`.
    pub fn shape(&self, input: usize, heads: Vec<usize>) -> HyperShape {
        let h = self.hidden as f64;
        HyperShape {
            input,
            hidden: self.hidden,
            blocks: self.blocks,
            c_shift: self.c_shift,
            scaler_init: (2.0 / h).sqrt(),
            scaler_scale: (2.0 / h).sqrt(),
            alpha_init: 1.0 / (self.blocks as f64 + 1.0),
            alpha_scale: 1.0 / h.sqrt(),
            heads,
        }
    }

    fn check(&self, field: &str) -> Result<(), ConfigError> {
        if self.hidden == 0 {
            return Err(err(&format!("{field}.hidden"), 0, "an integer >= 1"));
        }
        if !self.c_shift.is_finite() {
            return Err(err(
                &format!("{field}.c_shift"),
                self.c_shift,
                "a finite number",
            ));
        }
        Ok(())
    }
}

/// SimbaV2 (Lee et al., 2025): SAC with hyperspherical networks, a
/// categorical critic and linearly decaying learning rates. Defaults are the
/// released DMC settings: actor (128, 1 block), critic (512, 2 blocks),
/// 101 bins on `[-5, 5]`, no clipped double Q (DMC is not episodic), lr
/// 1e-4 to 5e-5 over 1M updates, Polyak 0.005, temperature 0.01 with
/// target entropy `-|A| / 2`, batch 256, gamma 0.99.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimbaV2Config {
    /// Shared hyperparameters: SimbaV2 reads `batch_size`, `discount`,
    /// `init_temperature`, `target_entropy_per_dim` and `polyak`; its
    /// networks, optimisers and schedule are its own, so the other fields
    /// must keep their values here.
    pub common: CommonConfig,
    /// The actor's network.
    pub actor: HyperSize,
    /// Each critic's network.
    pub critic: HyperSize,
    /// Bins of the categorical critic (101).
    pub bins: usize,
    /// The bins span `[-g_max, g_max]` (5, `normalized_g_max`).
    pub g_max: f64,
    /// Clipped double Q: two critics, the target from the one whose value
    /// is smaller, the actor on their minimum (`critic_use_cdq`, the
    /// episodic tasks' setting; DMC: false).
    pub clipped_double_q: bool,
    /// Learning rate of every optimiser at the first update (1e-4).
    pub learning_rate_init: f64,
    /// ... after `learning_rate_decay_steps` updates (5e-5).
    pub learning_rate_end: f64,
    /// Updates of the linear decay (1M: DMC's 500k agent steps at two
    /// updates each).
    pub learning_rate_decay_steps: u64,
    /// DAC's decoupled optimistic actor on these critics (`dac-simbav2`;
    /// needs `clipped_double_q`, whose two critics give the bound its
    /// spread); none (default): SimbaV2's single actor.
    pub optimism: Option<OptimismConfig>,
}

impl Default for SimbaV2Config {
    fn default() -> Self {
        Self {
            common: Self::common_defaults(),
            actor: HyperSize {
                hidden: 128,
                blocks: 1,
                c_shift: 3.0,
            },
            critic: HyperSize {
                hidden: 512,
                blocks: 2,
                c_shift: 3.0,
            },
            bins: 101,
            g_max: 5.0,
            clipped_double_q: false,
            learning_rate_init: 1e-4,
            learning_rate_end: 5e-5,
            learning_rate_decay_steps: 1_000_000,
            optimism: None,
        }
    }
}

impl SimbaV2Config {
    fn common_defaults() -> CommonConfig {
        CommonConfig {
            critic_layer_norm: false,
            num_critics: 2,
            init_temperature: 0.01,
            target_entropy_per_dim: 0.5,
            polyak: 0.005,
            batch_size: 256,
            discount: 0.99,
            ..CommonConfig::default()
        }
    }

    /// Validates every field.
    pub fn check(self) -> Result<Checked<SimbaV2Config>, ConfigError> {
        let c = &self.common;
        c.validate("common.")?;
        let d = Self::common_defaults();
        let unused = "SimbaV2's own value (its networks, optimisers and schedule are the `actor`, \
                      `critic` and `learning_rate_*` fields)";
        let same = [
            ("common.actor_hidden", c.actor_hidden == d.actor_hidden),
            ("common.critic_hidden", c.critic_hidden == d.critic_hidden),
            ("common.num_critics", c.num_critics == d.num_critics),
            (
                "common.critic_layer_norm",
                c.critic_layer_norm == d.critic_layer_norm,
            ),
            ("common.learning_rate", c.learning_rate == d.learning_rate),
            (
                "common.temperature_learning_rate",
                c.temperature_learning_rate == d.temperature_learning_rate,
            ),
            ("common.pessimism", c.pessimism == d.pessimism),
            ("common.critic_bronet", c.critic_bronet.is_none()),
            ("common.actor_bronet", c.actor_bronet.is_none()),
            ("common.weight_decay", c.weight_decay == 0.0),
            (
                "common.temperature_beta1",
                c.temperature_beta1 == d.temperature_beta1,
            ),
        ];
        if let Some((field, _)) = same.iter().find(|(_, ok)| !ok) {
            return Err(err(field, "a changed value", unused));
        }
        self.actor.check("actor")?;
        self.critic.check("critic")?;
        if self.bins < 2 {
            return Err(err("bins", self.bins, "an integer >= 2"));
        }
        positive("g_max", self.g_max)?;
        positive("learning_rate_init", self.learning_rate_init)?;
        positive("learning_rate_end", self.learning_rate_end)?;
        if self.learning_rate_decay_steps == 0 {
            return Err(err("learning_rate_decay_steps", 0, "an integer >= 1"));
        }
        if let Some(o) = &self.optimism {
            o.check()?;
            if !self.clipped_double_q {
                return Err(err(
                    "clipped_double_q",
                    false,
                    "true with `optimism` (the optimistic bound needs two critics' spread)",
                ));
            }
        }
        Ok(Checked(self))
    }

    /// The actor's shape: mean and raw log-std branches.
    pub fn actor_shape(&self, obs_dim: usize, action_dim: usize) -> HyperShape {
        self.actor.shape(obs_dim, vec![action_dim, action_dim])
    }

    /// Each critic's shape: the bins' logits.
    pub fn critic_shape(&self, obs_dim: usize, action_dim: usize) -> HyperShape {
        self.critic.shape(obs_dim + action_dim, vec![self.bins])
    }

    /// The learning rate of optimiser update `count` (0 for the first), as
    /// optax's `linear_schedule`: `(init - end) (1 - min(count, steps) /
    /// steps) + end`.
    pub fn learning_rate(&self, count: u64) -> f64 {
        let steps = self.learning_rate_decay_steps;
        let frac = 1.0 - count.min(steps) as f64 / steps as f64;
        (self.learning_rate_init - self.learning_rate_end) * frac + self.learning_rate_end
    }
}

impl AlgoConfig for SimbaV2Config {
    type Agent<B: Backend + 'static> = SimbaV2<B>;

    fn check(self) -> Result<Checked<Self>, ConfigError> {
        SimbaV2Config::check(self)
    }

    fn common(&self) -> &CommonConfig {
        &self.common
    }

    /// The actor, and each critic with its target copy.
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint {
        let of = |shape: HyperShape, target| {
            let specs = shape.dense_specs();
            NetworkFootprint {
                parameters: specs.iter().map(|s| s.parameter_count()).sum(),
                target,
                hidden_units: specs.iter().map(|s| s.output as u128).sum(),
            }
        };
        let critics = if self.clipped_double_q { 2 } else { 1 };
        let mut networks = vec![of(self.actor_shape(obs_dim, action_dim), false)];
        if self.optimism.is_some() {
            networks.push(networks[0]);
        }
        networks.extend((0..critics).map(|_| of(self.critic_shape(obs_dim, action_dim), true)));
        Footprint { networks }
    }

    fn build<B: Backend + 'static>(
        backend: B,
        config: Checked<Self>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> SimbaV2<B> {
        SimbaV2::new(backend, config, obs_dim, action_dim, seed)
    }
}
