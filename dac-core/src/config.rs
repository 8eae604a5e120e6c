//! Hyperparameters of the agents and the trainer, with the paper's Table 1
//! defaults. A config is validated once by `check()` into a [`Checked`]
//! config; hot code then trusts it.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// An invalid hyperparameter: names the field, the value and what is allowed.
#[derive(Clone, Debug, Error, PartialEq)]
#[error("invalid config: `{field}` = {value}; allowed: {allowed}")]
pub struct ConfigError {
    /// The offending field.
    pub field: String,
    /// Its value, printed.
    pub value: String,
    /// The allowed values or range.
    pub allowed: String,
}

/// A config that passed validation. Construct with the config's `check()`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Checked<C>(C);

impl<C> std::ops::Deref for Checked<C> {
    type Target = C;
    fn deref(&self) -> &C {
        &self.0
    }
}

impl<C> Checked<C> {
    /// The validated config.
    pub fn into_inner(self) -> C {
        self.0
    }
}

fn err(field: &str, value: impl std::fmt::Display, allowed: &str) -> ConfigError {
    ConfigError {
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

fn positive(field: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(err(field, x, "a finite number > 0"))
    }
}

fn unit_half_open(field: &str, x: f64) -> Result<(), ConfigError> {
    if x > 0.0 && x <= 1.0 {
        Ok(())
    } else {
        Err(err(field, x, "a number in (0, 1]"))
    }
}

fn hidden_sizes(field: &str, h: &[usize]) -> Result<(), ConfigError> {
    if !h.is_empty() && h.iter().all(|&w| w > 0) {
        Ok(())
    } else {
        Err(err(
            field,
            format!("{h:?}"),
            "a non-empty list of positive widths",
        ))
    }
}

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
    pub const ACTOR: BroNetShape = BroNetShape {
        width: 256,
        blocks: 1,
    };

    fn validate(&self, field: &str) -> Result<(), ConfigError> {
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
    pub fn network_adam(&self) -> crate::optim::AdamHyper {
        crate::optim::AdamHyper {
            lr: self.learning_rate,
            weight_decay: self.weight_decay,
            ..crate::optim::AdamHyper::NETWORK
        }
    }

    fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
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

/// When the optimistic actor is reset (Algorithm 1, lines 5-7).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CopySchedule {
    /// The paper: hard-copy pi_c into pi_o at these agent steps
    /// (low replay ratio: 60,000 and 500,000; high: 25k, 125k, 375k, 625k, 875k).
    AtSteps {
        /// Agent steps at which to copy.
        steps: Vec<u64>,
    },
    /// Hard copy every `every` agent steps (DAC+: 20,000).
    Every {
        /// Period in agent steps.
        every: u64,
    },
    /// The released code's behaviour: pi_o is re-initialised at random
    /// (never copied) every `every` agent steps (25,000).
    ReinitEvery {
        /// Period in agent steps.
        every: u64,
    },
    /// Never reset pi_o (the "-copy" ablation).
    Never,
}

/// How pi_o's initial parameters relate to pi_c's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimisticInit {
    /// The paper: identical to pi_c's (phi_0 = eta_0).
    Identical,
    /// The released code: an independent random draw.
    Independent,
}

/// Decoupled Actor-Critic: every Table 1 hyperparameter, paper defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DacConfig {
    /// Shared hyperparameters (critic with LayerNorm).
    pub common: CommonConfig,
    /// Initial optimism beta_ub_0 (paper 0.0; released code -0.5).
    pub init_optimism: f64,
    /// Initial KL penalty weight tau_0 (1.0).
    pub init_kl_weight: f64,
    /// Cap on tau inside the optimistic loss, min(tau, cap) (20).
    pub kl_weight_cap: f64,
    /// Target KL per action dimension KL* (0.5).
    pub target_kl: f64,
    /// Std multiplier f_sigma of the optimistic actor (1.25).
    pub std_multiplier: f64,
    /// Adam learning rate of log(beta_ub + 1) and log(tau) (3e-5).
    pub adjustment_learning_rate: f64,
    /// Adam beta1 of those adjusters (0.5).
    pub adjustment_beta1: f64,
    /// When pi_o is reset to pi_c (paper low replay: at 60k and 500k).
    pub copy_schedule: CopySchedule,
    /// pi_o's initial parameters (paper: identical to pi_c).
    pub optimistic_init: OptimisticInit,
    /// Adjust beta_ub by eq. 9 (false: fixed at `init_optimism`, the
    /// "-beta" ablation).
    pub adjust_optimism: bool,
    /// Adjust tau by eq. 10 (false: fixed at `init_kl_weight`, "-tau").
    pub adjust_kl_weight: bool,
    /// The KL penalty in pi_o's loss (false: no penalty, "-KL"; the KL is
    /// still measured and still drives the adjusters).
    pub kl_penalty: bool,
    /// "+KL" (Fig. 4): the KL penalty `min(tau, cap) KL(pi_o || pi_c)` in
    /// pi_c's loss too, so both actors move towards each other.
    pub kl_on_conservative: bool,
    /// "-pi" (Fig. 4): one actor only. pi_c explores (std times
    /// `std_multiplier`), serves the TD targets and evaluation, and learns
    /// the upper bound `Q_mu + beta_ub Q_sigma` with beta_ub fixed at
    /// `init_optimism`; pi_o, the KL and the adjusters are unused.
    pub single_actor: bool,
    /// "+Det" (Fig. 4): the conservative actor acts deterministically in
    /// the TD target, `a' = tanh(mu_c(s'))` with no entropy term (a hard,
    /// not soft, SARSA target); its own loss stays eq. 2.
    pub deterministic_conservative: bool,
}

impl Default for DacConfig {
    fn default() -> Self {
        Self {
            common: CommonConfig::default(),
            init_optimism: 0.0,
            init_kl_weight: 1.0,
            kl_weight_cap: 20.0,
            target_kl: 0.5,
            std_multiplier: 1.25,
            adjustment_learning_rate: 3e-5,
            adjustment_beta1: 0.5,
            copy_schedule: CopySchedule::AtSteps {
                steps: vec![60_000, 500_000],
            },
            optimistic_init: OptimisticInit::Identical,
            adjust_optimism: true,
            adjust_kl_weight: true,
            kl_penalty: true,
            kl_on_conservative: false,
            single_actor: false,
            deterministic_conservative: false,
        }
    }
}

impl DacConfig {
    /// The released code's choices where they differ from the paper:
    /// beta_ub_0 = -0.5, independent pi_o initialisation, random
    /// re-initialisation of pi_o every 25,000 steps.
    pub fn released_code() -> Self {
        Self {
            init_optimism: -0.5,
            copy_schedule: CopySchedule::ReinitEvery { every: 25_000 },
            optimistic_init: OptimisticInit::Independent,
            ..Self::default()
        }
    }

    /// Validates every field.
    pub fn check(self) -> Result<Checked<DacConfig>, ConfigError> {
        self.common.validate("")?;
        if !(self.init_optimism.is_finite() && self.init_optimism > -1.0) {
            return Err(err(
                "init_optimism",
                self.init_optimism,
                "a finite number > -1",
            ));
        }
        positive("init_kl_weight", self.init_kl_weight)?;
        positive("kl_weight_cap", self.kl_weight_cap)?;
        positive("target_kl", self.target_kl)?;
        positive("std_multiplier", self.std_multiplier)?;
        positive("adjustment_learning_rate", self.adjustment_learning_rate)?;
        if !(0.0..1.0).contains(&self.adjustment_beta1) {
            return Err(err(
                "adjustment_beta1",
                self.adjustment_beta1,
                "a number in [0, 1)",
            ));
        }
        match &self.copy_schedule {
            CopySchedule::Every { every } | CopySchedule::ReinitEvery { every } if *every == 0 => {
                return Err(err("copy_schedule.every", 0, "an integer >= 1"));
            }
            _ => {}
        }
        if self.single_actor && (self.kl_on_conservative || self.deterministic_conservative) {
            return Err(err(
                "single_actor",
                true,
                "false when kl_on_conservative or deterministic_conservative is true \
                 (with one actor there is no KL and nothing else explores)",
            ));
        }
        Ok(Checked(self))
    }
}

/// When TD3's (and ND-TOP's) target critic and target actor move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetUpdate {
    /// With the delayed actor step, every `policy_delay` gradient steps
    /// (TD3, TOP).
    WithActor,
    /// After every gradient step (the released code's learner).
    EveryStep,
}

/// What TD3's deterministic actor maximises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Td3Objective {
    /// The first critic, `Q1(s, mu(s))` (TD3).
    FirstCritic,
    /// The bound `Q_mu + beta Q_sigma` with the TD target's beta (the
    /// released code's learner; ND-TOP with the bandit's beta).
    Bound,
}

/// TD3 (Fujimoto et al., 2018): a deterministic tanh actor, clipped double-Q
/// targets with target-policy smoothing, a delayed actor. Table 1 values;
/// `common`'s temperature fields are unused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Td3Config {
    /// Shared hyperparameters (no LayerNorm; `pessimism` is the TD
    /// target's beta, -1 = the min of the two target critics).
    pub common: CommonConfig,
    /// Gradient steps per actor step d (2).
    pub policy_delay: usize,
    /// Std of the Gaussian exploration noise on the post-tanh action
    /// (Table 1: 0.5; TD3's code 0.1).
    pub exploration_std: f64,
    /// Clip of the exploration noise (none: the action alone is clipped to
    /// [-1, 1]; Table 1's "exploration noise clip" is read as the target
    /// noise clip, A2).
    pub exploration_noise_clip: Option<f64>,
    /// Std of the target-policy smoothing noise (0.2).
    pub target_noise_std: f64,
    /// Clip of the target-policy smoothing noise (0.5).
    pub target_noise_clip: f64,
    /// When the targets move (TD3: with the actor).
    pub target_update: TargetUpdate,
    /// The actor's objective (TD3: Q1).
    pub objective: Td3Objective,
    /// ND-TOP: the bandit that picks beta (the TD target's and the
    /// actor's) per episode; none for TD3.
    pub bandit: Option<crate::bandit::BanditConfig>,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            common: CommonConfig {
                critic_layer_norm: false,
                ..CommonConfig::default()
            },
            policy_delay: 2,
            exploration_std: 0.5,
            exploration_noise_clip: None,
            target_noise_std: 0.2,
            target_noise_clip: 0.5,
            target_update: TargetUpdate::WithActor,
            objective: Td3Objective::FirstCritic,
            bandit: None,
        }
    }
}

impl Td3Config {
    /// ND-TOP (App. G.1): TD3 whose beta, in the critic target and in the
    /// actor's bound `Q_mu + beta Q_sigma`, a bandit picks per episode.
    pub fn nd_top() -> Self {
        Self {
            objective: Td3Objective::Bound,
            bandit: Some(crate::bandit::BanditConfig::default()),
            ..Self::default()
        }
    }

    /// Validates every field.
    pub fn check(self) -> Result<Checked<Td3Config>, ConfigError> {
        self.common.validate("")?;
        if let Some(b) = self.common.actor_bronet {
            return Err(err(
                "actor_bronet",
                format!("{b:?}"),
                "none (TD3's deterministic actor is an MLP; use actor_hidden)",
            ));
        }
        if self.policy_delay == 0 {
            return Err(err("policy_delay", 0, "an integer >= 1"));
        }
        let non_negative = |field: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(err(field, x, "a finite number >= 0"))
            }
        };
        non_negative("exploration_std", self.exploration_std)?;
        if let Some(c) = self.exploration_noise_clip {
            non_negative("exploration_noise_clip", c)?;
        }
        non_negative("target_noise_std", self.target_noise_std)?;
        non_negative("target_noise_clip", self.target_noise_clip)?;
        if let Some(b) = &self.bandit {
            if b.arms.is_empty() || !b.arms.iter().all(|a| a.is_finite()) {
                return Err(err(
                    "bandit.arms",
                    format!("{:?}", b.arms),
                    "a non-empty list of finite betas",
                ));
            }
            positive("bandit.learning_rate", b.learning_rate)?;
            if b.window == 0 {
                return Err(err("bandit.window", 0, "an integer >= 1"));
            }
            if !(0.0..=1.0).contains(&b.decay) {
                return Err(err("bandit.decay", b.decay, "a number in [0, 1]"));
            }
        }
        Ok(Checked(self))
    }
}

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

/// BRO's full-parameter reset list at replay ratios other than 2, in agent
/// steps (= env steps at action repeat 1): before the updates of env step
/// 15,001, 50,001, ... (the released code's `i in reset_list`).
pub const BRO_RESET_STEPS: [u64; 5] = [15_001, 50_001, 250_001, 500_001, 750_001];

/// BRO (Fast)'s reset list (replay ratio 2): one reset, at env step 15,001.
pub const BRO_FAST_RESET_STEPS: [u64; 1] = [15_001];

/// The paper's full-parameter reset steps of the high replay regime
/// (App. E: at 50,000 and every 250,000 agent steps after).
pub const PAPER_RESET_STEPS: [u64; 4] = [50_000, 250_000, 500_000, 750_000];

/// The reset list of the authors' training script (`train_parallel.py`),
/// which runs to 3,000,000 agent steps.
pub const RELEASED_RESET_STEPS: [u64; 9] = [
    50_000, 250_000, 500_000, 750_000, 1_000_000, 1_250_000, 1_500_000, 2_000_000, 2_500_000,
];

/// DAC's optimistic-actor copy steps in the high replay regime (App. E).
pub const HIGH_REPLAY_COPY_STEPS: [u64; 5] = [25_000, 125_000, 375_000, 625_000, 875_000];

/// Where the parameters of a full reset come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetInit {
    /// Restore the exact step-0 parameters (re-run the initialisation from
    /// the agent's seed), as the released code and SR-SAC do.
    #[default]
    Initial,
    /// Draw new parameters from a seed derived from the agent's seed and the
    /// reset step, as Nikishin et al. (2022) do.
    Fresh,
}

/// Where in an agent step a full-parameter reset falls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResetTiming {
    /// After the step's gradient steps and its evaluation, as the DAC
    /// authors' `train_parallel.py` runs it (`agent.update`, then
    /// `evaluate_if_time_to`, then `if i in reset_list_: agent.reset()`):
    /// an evaluation at a reset step scores the pre-reset agent, and the
    /// next step's action is the first of the re-initialised one.
    #[default]
    AfterEvaluation,
    /// After the step's transition is stored and before its gradient steps,
    /// as BRO's released code runs it (`update(batches, i)` re-initialises
    /// before its gradient steps when `i` is in its reset list).
    BeforeUpdates,
}

/// The training loop's schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainerConfig {
    /// Agent steps to train for.
    pub total_steps: u64,
    /// Uniform-random steps before learning starts (paper 10,000).
    pub initial_steps: u64,
    /// Gradient steps per agent step (low replay 3, high 15).
    pub replay_ratio: usize,
    /// Replay capacity in transitions (1,000,000).
    pub replay_capacity: usize,
    /// Evaluate every this many agent steps (10,000).
    pub eval_every: u64,
    /// Episodes per evaluation (5).
    pub eval_episodes: usize,
    /// Master seed of the run (agent, replay sampling, envs).
    pub seed: u64,
    /// Agent steps at which every network, target, optimiser state and
    /// scalar of the agent is re-initialised ([`crate::Agent::reset`]); the
    /// replay buffer and the counters are kept. Empty (no resets) in the low
    /// replay regime; [`PAPER_RESET_STEPS`] for the SR- variants.
    pub reset_steps: Vec<u64>,
    /// Where the reset parameters come from.
    pub reset_init: ResetInit,
    /// Where in the step the reset falls (default: after the step's
    /// updates and evaluation, the DAC authors' loop; BRO's presets: before
    /// the updates).
    pub reset_timing: ResetTiming,
}

impl Default for TrainerConfig {
    fn default() -> Self {
        Self {
            total_steps: 1_000_000,
            initial_steps: 10_000,
            replay_ratio: 3,
            replay_capacity: 1_000_000,
            eval_every: 10_000,
            eval_episodes: 5,
            seed: 0,
            reset_steps: Vec::new(),
            reset_init: ResetInit::Initial,
            reset_timing: ResetTiming::AfterEvaluation,
        }
    }
}

impl TrainerConfig {
    /// Validates every field.
    pub fn check(self) -> Result<Checked<TrainerConfig>, ConfigError> {
        if self.total_steps == 0 {
            return Err(err("total_steps", 0, "an integer >= 1"));
        }
        if self.replay_ratio == 0 {
            return Err(err("replay_ratio", 0, "an integer >= 1"));
        }
        if self.replay_capacity == 0 {
            return Err(err("replay_capacity", 0, "an integer >= 1"));
        }
        if self.eval_every == 0 {
            return Err(err("eval_every", 0, "an integer >= 1"));
        }
        if self.eval_episodes == 0 {
            return Err(err("eval_episodes", 0, "an integer >= 1"));
        }
        if self.reset_steps.contains(&0) {
            return Err(err(
                "reset_steps",
                format!("{:?}", self.reset_steps),
                "agent steps >= 1",
            ));
        }
        Ok(Checked(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_follow_table_1() {
        let d = DacConfig::default().check().unwrap();
        assert_eq!(d.common.actor_hidden, vec![256, 256]);
        assert_eq!(d.common.batch_size, 256);
        assert_eq!(d.common.discount, 0.99);
        assert_eq!(d.common.polyak, 0.005);
        assert_eq!(d.common.pessimism, -1.0);
        assert_eq!(d.init_optimism, 0.0);
        assert_eq!(d.target_kl, 0.5);
        assert_eq!(d.std_multiplier, 1.25);
        assert_eq!(d.adjustment_learning_rate, 3e-5);
        assert!(d.common.critic_layer_norm);
        assert!(
            !SacConfig::default()
                .check()
                .unwrap()
                .common
                .critic_layer_norm
        );
        TrainerConfig::default().check().unwrap();
        DacConfig::released_code().check().unwrap();
    }

    #[test]
    fn invalid_values_name_the_field_and_range() {
        let mut c = DacConfig::default();
        c.common.discount = 1.5;
        let e = c.check().unwrap_err();
        assert_eq!(e.field, "discount");
        assert!(e.to_string().contains("(0, 1]"), "{e}");
        let c = DacConfig {
            init_optimism: -1.0,
            ..DacConfig::default()
        };
        assert_eq!(c.check().unwrap_err().field, "init_optimism");
        let c = DacConfig {
            std_multiplier: f64::NAN,
            ..DacConfig::default()
        };
        assert_eq!(c.check().unwrap_err().field, "std_multiplier");
        let t = TrainerConfig {
            replay_ratio: 0,
            ..TrainerConfig::default()
        };
        assert_eq!(t.check().unwrap_err().field, "replay_ratio");
    }
}
