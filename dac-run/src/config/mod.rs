//! Run configs: one TOML file with every hyperparameter, defaults from
//! dac-core (the paper's Table 1), command-line overrides on top.
//!
//! ```toml
//! task = "cheetah-run"
//! algo = "dac"            # or "sac", "td3", "redq", "oac", "top", "bro"
//! backend = "faer"        # or "candle"
//! threads = "auto"      # or a count; auto: the cores this process may use
//! action_repeat = 2       # default: 2 on DMC tasks, 1 on pendulum
//! metrics_every = 1000    # gradient steps between metrics.jsonl lines
//! checkpoint_every = 50000 # agent steps between checkpoints (0: never)
//! keep_checkpoint = false # keep checkpoint.safetensors after the run completes
//! video_every = 0         # agent steps between evaluation videos in videos/ (0: none)
//! tensorboard = true      # TensorBoard event files in tensorboard/
//!
//! [trainer]               # dac_core::TrainerConfig
//! total_steps = 1000000
//! replay_ratio = 3
//!
//! [dac]                   # dac_core::DacConfig (`[sac]`, `[td3]`, ... for the others)
//! init_optimism = 0.0
//! copy_schedule = { kind = "at_steps", steps = [60000, 500000] }
//!
//! [dac.common]            # dac_core::config::CommonConfig
//! actor_hidden = [256, 256]
//! learning_rate = 3e-4
//! ```
//!
//! Resolution: the chosen algorithm's defaults, then the file, then the
//! overrides (`path.to.key=value`, the value in TOML syntax; `agent.` is an
//! alias of the algorithm's table). Unknown keys and ill-typed values are
//! refused with the key's name; [`RunConfig::check`] refuses invalid values
//! with the field and the allowed range.

use std::collections::BTreeMap;

use anyhow::{Result, anyhow};
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::{AlgoConfig, Checked, ConfigError};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

pub use crate::backend::BackendKind;
use crate::fnv::fnv1a;
use crate::registry;
use crate::registry::algorithm::{Algo, Recipe};
use crate::threads::THREADS_ALLOWED;
pub use crate::threads::{Threads, available_cores, share_cores};

mod changes;
mod resolve;
mod table;
#[cfg(test)]
mod tests;

pub(crate) use changes::changed_keys;
pub use table::{merge, parse_override};

/// Gradient steps between `metrics.jsonl` lines unless a run sets its own.
pub const DEFAULT_METRICS_EVERY: u64 = 1000;

/// Every setting of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Task: `pendulum` (pure Rust gym swing-up), a DMC name, or an
    /// environment of the installed registry.
    pub task: String,
    /// Algorithm.
    pub algo: Algo,
    /// The named preset applied over the algorithm's defaults
    /// ([`crate::registry::preset`]), if any.
    pub preset: Option<String>,
    /// Tensor backend.
    pub backend: BackendKind,
    /// Threads of the backend.
    pub threads: Threads,
    /// Action repeat of the environments.
    pub action_repeat: usize,
    /// Gradient steps between lines of `metrics.jsonl`.
    pub metrics_every: u64,
    /// Agent steps between checkpoints (taken at the next episode end); 0: never.
    pub checkpoint_every: u64,
    /// Keep `checkpoint.safetensors` once the run is complete (it holds the
    /// replay buffer, so it can be large).
    pub keep_checkpoint: bool,
    /// Agent steps between evaluation-episode videos written to
    /// `videos/step<N>.gif` (0: none; MuJoCo tasks only).
    pub video_every: u64,
    /// Write TensorBoard event files into `tensorboard/` of the run
    /// directory ([`crate::run::tensorboard`]); on by default.
    pub tensorboard: bool,
    /// The training loop's schedule.
    pub trainer: TrainerConfig,
    /// The algorithm's hyperparameters: its table (`[dac]`, `[sac]`, ...),
    /// every key present, in its config type's normal form. Typed access:
    /// [`RunConfig::agent_config`].
    pub agent: Table,
}

impl Serialize for RunConfig {
    /// The run keys, then the algorithm's table under its name.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Out<'a> {
            task: &'a str,
            algo: Algo,
            #[serde(skip_serializing_if = "Option::is_none")]
            preset: Option<&'a String>,
            backend: BackendKind,
            threads: Threads,
            action_repeat: usize,
            metrics_every: u64,
            checkpoint_every: u64,
            keep_checkpoint: bool,
            #[serde(skip_serializing_if = "is_zero")]
            video_every: u64,
            #[serde(skip_serializing_if = "is_true")]
            tensorboard: bool,
            trainer: &'a TrainerConfig,
            #[serde(flatten)]
            agent: BTreeMap<&'static str, &'a Table>,
        }
        Out {
            task: &self.task,
            algo: self.algo,
            preset: self.preset.as_ref(),
            backend: self.backend,
            threads: self.threads,
            action_repeat: self.action_repeat,
            metrics_every: self.metrics_every,
            checkpoint_every: self.checkpoint_every,
            keep_checkpoint: self.keep_checkpoint,
            video_every: self.video_every,
            tensorboard: self.tensorboard,
            trainer: &self.trainer,
            agent: BTreeMap::from([(self.algo.name(), &self.agent)]),
        }
        .serialize(s)
    }
}

/// The run keys of a config (all but the algorithm's table), as stored.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RunKeys {
    task: String,
    algo: Algo,
    #[serde(default)]
    preset: Option<String>,
    backend: BackendKind,
    threads: Threads,
    action_repeat: usize,
    metrics_every: u64,
    checkpoint_every: u64,
    keep_checkpoint: bool,
    #[serde(default)]
    video_every: u64,
    #[serde(default = "yes")]
    tensorboard: bool,
    trainer: TrainerConfig,
}

impl<'de> Deserialize<'de> for RunConfig {
    /// A complete config (what `config.toml` holds): the run keys, and the
    /// table of its algorithm and no other.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut t = Table::deserialize(d)?;
        let algo: Algo = t
            .get("algo")
            .cloned()
            .ok_or_else(|| D::Error::missing_field("algo"))?
            .try_into()
            .map_err(|e: toml::de::Error| D::Error::custom(e.message()))?;
        let agent = match t.remove(algo.name()) {
            None => algo.defaults(),
            Some(Value::Table(a)) => algo.normalize(&a).map_err(D::Error::custom)?,
            Some(v) => {
                return Err(D::Error::custom(format!(
                    "`{}` = {v}: expected a table",
                    algo.name()
                )));
            }
        };
        if let Some(other) = Algo::all().iter().find(|o| t.contains_key(o.name())) {
            return Err(D::Error::custom(other_table(other.name(), algo)));
        }
        let k: RunKeys = Value::Table(t)
            .try_into()
            .map_err(|e: toml::de::Error| D::Error::custom(e.message()))?;
        Ok(RunConfig {
            task: k.task,
            algo: k.algo,
            preset: k.preset,
            backend: k.backend,
            threads: k.threads,
            action_repeat: k.action_repeat,
            metrics_every: k.metrics_every,
            checkpoint_every: k.checkpoint_every,
            keep_checkpoint: k.keep_checkpoint,
            video_every: k.video_every,
            tensorboard: k.tensorboard,
            trainer: k.trainer,
            agent,
        })
    }
}

/// The refusal of a table of another algorithm than the run's.
fn other_table(other: &str, algo: Algo) -> String {
    format!(
        "a `[{other}]` table is given but `algo` = \"{}\"; allowed: the `[{}]` table only",
        algo.name(),
        algo.name()
    )
}

/// For serde: a zero `video_every` is left out of `config.toml`.
fn is_zero(x: &u64) -> bool {
    *x == 0
}

/// For serde: `tensorboard = true`, the default, is left out of
/// `config.toml`, so that the config (and [`RunConfig::key`]) of a run
/// that keeps the default is what it was before the key existed.
fn is_true(x: &bool) -> bool {
    *x
}

/// For serde: `tensorboard`'s default.
fn yes() -> bool {
    true
}

impl RunConfig {
    /// Defaults for a task and algorithm: Table 1, action repeat 2 on DMC
    /// tasks (the algorithm's own where it has one: 1 for BRO, which runs
    /// DMC at its native control step, docs/references.md BRO A8), 1 on
    /// pendulum and on the user's environments.
    pub fn defaults(task: &str, algo: Algo) -> Self {
        Self {
            task: task.to_string(),
            algo,
            preset: None,
            backend: BackendKind::Faer,
            threads: Threads::Auto,
            action_repeat: if registry::current().is_dmc(task) {
                algo.action_repeat().unwrap_or(2)
            } else {
                1
            },
            metrics_every: DEFAULT_METRICS_EVERY,
            checkpoint_every: 50_000,
            keep_checkpoint: false,
            video_every: 0,
            tensorboard: true,
            trainer: TrainerConfig::default(),
            agent: algo.defaults(),
        }
    }

    /// The name of the run's arm in sweeps and aggregates: the algorithm,
    /// or `<algo>+<preset>` when a preset is applied (`dac+minus-kl`). The
    /// `+` keeps a preset named like an algorithm (`redq`) apart from that
    /// algorithm's defaults, and preset-less runs keep the plain name.
    pub fn label(&self) -> String {
        match &self.preset {
            None => self.algo.name().to_string(),
            Some(p) => format!("{}+{p}", self.algo.name()),
        }
    }

    /// A key of what the run computes: 12 hex digits of the 64-bit FNV-1a
    /// hash of [`Self::to_toml`] with `threads` set to 1 (a resumed run may
    /// change its threads, see `crate::run::resume::RESUMABLE_CHANGES`). Sweep
    /// files name each cell's directory with it, so that a changed base
    /// config never lands in the directory of an old result. FNV-1a, not
    /// std's hasher: its value is fixed by its definition, so keys stay
    /// valid across Rust releases and machines.
    pub fn key(&self) -> String {
        let mut c = self.clone();
        c.threads = Threads::Count(1);
        format!("{:012x}", fnv1a(c.to_toml().as_bytes()) >> 16)
    }

    /// The resolved config as TOML (what `config.toml` in a run directory holds).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a RunConfig serialises")
    }

    /// Validates every value; the error names the field and what is allowed.
    pub fn check(&self) -> Result<(), ConfigError> {
        let err = |field: &str, value: String, allowed: &str| ConfigError {
            field: field.to_string(),
            value,
            allowed: allowed.to_string(),
        };
        if let Err(allowed) = registry::current().check_task(&self.task) {
            return Err(err("task", format!("{:?}", self.task), &allowed));
        }
        if self.threads == Threads::Count(0) {
            return Err(err("threads", "0".into(), THREADS_ALLOWED));
        }
        if self.action_repeat == 0 {
            return Err(err("action_repeat", "0".into(), "an integer >= 1"));
        }
        if self.video_every > 0 && !registry::current().is_dmc(&self.task) {
            return Err(err(
                "video_every",
                self.video_every.to_string(),
                "0 on tasks without a renderer (only the DMC tasks render; DMC's \
                 pendulum-swingup has one, the pure-Rust pendulum does not)",
            ));
        }
        if self.metrics_every == 0 {
            return Err(err("metrics_every", "0".into(), "an integer >= 1"));
        }
        self.trainer
            .clone()
            .check()
            .map_err(|e| prefixed(e, "trainer."))?;
        let t = &self.trainer;
        if t.initial_steps >= t.total_steps {
            // The warm-up would fill the whole run: no gradient step, an
            // untrained agent, and a run that looks like it worked.
            return Err(err(
                "trainer.initial_steps",
                t.initial_steps.to_string(),
                &format!(
                    "an integer below trainer.total_steps = {} (with {} uniform-random \
                     warm-up steps out of {} no gradient step would run; lower \
                     --initial-steps or raise --steps)",
                    t.total_steps, t.initial_steps, t.total_steps
                ),
            ));
        }
        self.recipe().map(|_| ())
    }

    /// Settings the run can never act on, one sentence each: resets after
    /// its end (a preset's list on a shortened run) and a metrics period set
    /// beyond its gradient steps (the default period is not reported: a
    /// short run with it simply writes no metrics line). Said, not refused:
    /// `dac train`, `dac sweep` and the Python package print them.
    pub fn unreached(&self) -> Vec<String> {
        let mut out = Vec::new();
        let t = &self.trainer;
        let late: Vec<String> = t
            .reset_steps
            .iter()
            .filter(|&&r| r > t.total_steps)
            .map(u64::to_string)
            .collect();
        if !late.is_empty() {
            out.push(format!(
                "trainer.reset_steps {} are after the run's end (trainer.total_steps = {}): \
                 those resets never happen",
                late.join(", "),
                t.total_steps
            ));
        }
        if self.metrics_every != DEFAULT_METRICS_EVERY
            && self.metrics_every as u128 > self.gradient_steps()
        {
            out.push(format!(
                "metrics_every = {} is beyond the run's {} gradient steps: \
                 metrics.jsonl will hold no line",
                self.metrics_every,
                self.gradient_steps()
            ));
        }
        out
    }

    /// Gradient steps the run takes: `(total_steps - initial_steps) x
    /// replay_ratio`.
    pub fn gradient_steps(&self) -> u128 {
        let t = &self.trainer;
        u128::from(t.total_steps.saturating_sub(t.initial_steps)) * t.replay_ratio as u128
    }

    /// The checked recipe of the agent (its hyperparameters, ready to
    /// build); an error names the field with its table's prefix.
    pub fn recipe(&self) -> Result<Box<dyn Recipe>, ConfigError> {
        let name = self.algo.name();
        self.algo.recipe(&self.agent).map_err(|e| {
            let head = e.field.split('.').next().unwrap_or_default();
            if e.field.is_empty() {
                prefixed(e, name)
            } else if common_keys().iter().any(|k| k == head) {
                prefixed(e, &format!("{name}.common."))
            } else {
                prefixed(e, &format!("{name}."))
            }
        })
    }

    /// The agent's hyperparameters as their own type `C` (`DacConfig` for
    /// a DAC run); an error if the run's algorithm has another type.
    pub fn agent_config<C: AlgoConfig>(&self) -> Result<C> {
        Value::Table(self.agent.clone())
            .try_into()
            .map_err(|e: toml::de::Error| {
                anyhow!(
                    "the `[{}]` table is not a {}: {}",
                    self.algo.name(),
                    std::any::type_name::<C>(),
                    e.message()
                )
            })
    }

    /// Replaces the agent's hyperparameters by `config` (of the run's
    /// algorithm's type).
    pub fn set_agent_config<C: AlgoConfig>(&mut self, config: &C) -> Result<()> {
        let table = Table::try_from(config)?;
        self.agent = self.algo.normalize(&table).map_err(|e| anyhow!("{e}"))?;
        Ok(())
    }

    /// The checked trainer config.
    pub fn trainer_checked(&self) -> Result<Checked<TrainerConfig>, ConfigError> {
        self.trainer
            .clone()
            .check()
            .map_err(|e| prefixed(e, "trainer."))
    }

    /// The common hyperparameters of the chosen agent.
    pub fn common(&self) -> CommonConfig {
        self.algo.common(&self.agent)
    }
}

fn common_keys() -> Vec<String> {
    // BRO's defaults set every optional field, so every key appears.
    match Value::try_from(dac_core::BroConfig::default().common) {
        Ok(Value::Table(t)) => t.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

fn prefixed(mut e: ConfigError, prefix: &str) -> ConfigError {
    e.field = format!("{prefix}{}", e.field);
    e
}
