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
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::{AlgoConfig, Checked, ConfigError};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::algorithm::{Algo, Recipe};
pub use crate::backend::BackendKind;
use crate::registry;
use crate::threads::THREADS_ALLOWED;
pub use crate::threads::{Threads, available_cores, share_cores};

/// Every setting of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// Task: `pendulum` (pure Rust gym swing-up), a DMC name, or an
    /// environment of the installed registry.
    pub task: String,
    /// Algorithm.
    pub algo: Algo,
    /// The named preset applied over the algorithm's defaults
    /// ([`crate::preset`]), if any.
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
            metrics_every: 1000,
            checkpoint_every: 50_000,
            keep_checkpoint: false,
            video_every: 0,
            trainer: TrainerConfig::default(),
            agent: algo.defaults(),
        }
    }

    /// Resolves defaults, the preset (`preset` in the file or the
    /// overrides), the TOML text `file` (if any) and `overrides`
    /// (`key.path=value`), in this order, into a config, then checks it.
    pub fn resolve(file: Option<&str>, overrides: &[(String, Value)]) -> Result<Self> {
        let mut user = match file {
            Some(text) => toml::from_str::<Table>(text).map_err(|e| anyhow!("{e}"))?,
            None => Table::new(),
        };
        // The run keys that choose the defaults come first.
        let mut rest = Vec::new();
        for (key, value) in overrides {
            if key == "algo" || key == "task" || key == "preset" {
                set_path(&mut user, key, value.clone())?;
            } else {
                rest.push((key, value));
            }
        }
        let reg = registry::current();
        let preset = match user.get("preset") {
            None => None,
            Some(Value::String(s)) => Some(reg.preset(s)?),
            Some(v) => bail!("invalid config: `preset` = {v}; allowed: a preset name"),
        };
        let algo = match (user.get("algo"), preset) {
            (None, None) => crate::algorithms::DAC,
            (None, Some((a, _))) => a,
            (Some(Value::String(s)), p) => {
                let algo = Algo::parse(s)?;
                if let Some((pa, p)) = p.filter(|(pa, _)| *pa != algo) {
                    bail!(
                        "invalid config: `preset` = {:?} is for `algo` = {:?}, but `algo` = {s:?}; \
                         allowed: `algo` = {:?} or no `algo`",
                        p.name,
                        pa.name(),
                        pa.name()
                    );
                }
                algo
            }
            (Some(v), _) => bail!("invalid config: `algo` = {v}; allowed: {}", Algo::allowed()),
        };
        if let Some(text) = file {
            let others: Vec<&'static str> = Algo::all()
                .iter()
                .map(|a| a.name())
                .filter(|&n| n != algo.name())
                .collect();
            algo.check_file(text, &others).map_err(|e| anyhow!("{e}"))?;
        }
        let task = match user.get("task") {
            None => "cheetah-run".to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(v) => {
                bail!("invalid config: `task` = {v}; allowed: a task name (see `dac tasks`)")
            }
        };
        let other_in = |t: &Table| {
            Algo::all()
                .iter()
                .copied()
                .find(|o| *o != algo && t.contains_key(o.name()))
        };
        if let Some(other) = other_in(&user) {
            bail!("invalid config: {}", other_table(other.name(), algo));
        }
        let mut defaults = Table::try_from(Self::defaults(&task, algo))?;
        if let Some((_, p)) = preset {
            merge(&mut defaults, p.table());
        }
        // One pass over the other overrides: each is checked alone on the
        // defaults (a wrongly typed value is then reported with its key;
        // serde's message names only types), then set in the user's table.
        for (key, value) in rest {
            let key = match key.strip_prefix("agent.") {
                Some(tail) => format!("{}.{tail}", algo.name()),
                None => key.clone(),
            };
            let mut one = Table::new();
            set_path(&mut one, &key, value.clone())?;
            if let Some(other) = other_in(&one) {
                bail!("invalid config: {}", other_table(other.name(), algo));
            }
            let mut t = defaults.clone();
            merge(&mut t, one);
            if let Err(e) = Value::Table(t).try_into::<RunConfig>() {
                bail!("invalid config: `{key}` = {value}: {}", e.message());
            }
            set_path(&mut user, &key, value.clone())?;
        }
        let mut merged = defaults;
        merge(&mut merged, user);
        let config: RunConfig = Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow!("invalid config: {}", e.message()))?;
        config.check()?;
        config.refuse_unused_widths(overrides)?;
        Ok(config)
    }

    /// An MLP width override (`--hidden`, `--set ...critic_hidden=`) on a
    /// network that is a BroNet would change nothing: refused, naming the
    /// field that sets the BroNet's shape.
    fn refuse_unused_widths(&self, overrides: &[(String, Value)]) -> Result<()> {
        let c = self.common();
        for (net, bronet) in [
            ("critic", c.critic_bronet.is_some()),
            ("actor", c.actor_bronet.is_some()),
        ] {
            let hidden = format!("common.{net}_hidden");
            let given = overrides
                .iter()
                .any(|(k, _)| k.ends_with(&hidden) && k.split('.').count() == 3);
            if bronet && given {
                bail!(
                    "invalid config: `{}.{hidden}` has no effect: this config's {net} is a \
                     BroNet; allowed: its shape, e.g. --set agent.common.{net}_bronet={{ width = \
                     64, blocks = 1 }}",
                    self.algo.name()
                );
            }
        }
        Ok(())
    }

    /// Reads and resolves a TOML file.
    pub fn from_file(path: &Path, overrides: &[(String, Value)]) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::resolve(Some(&text), overrides).with_context(|| format!("in {}", path.display()))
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

/// One key whose value differs between two configs.
#[derive(Clone, Debug, PartialEq)]
pub struct Change {
    /// Dotted key, e.g. `dac.common.learning_rate`.
    pub key: String,
    /// The first config's value (`-` when absent).
    pub from: String,
    /// The second config's value (`-` when absent).
    pub to: String,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` {} -> {}", self.key, self.from, self.to)
    }
}

/// Every key whose value differs between `a` and `b`, in key order. An enum
/// table such as `copy_schedule` (it has a `kind`) compares as one value.
pub fn changed_keys(a: &RunConfig, b: &RunConfig) -> Vec<Change> {
    fn walk(prefix: &str, a: Option<&Value>, b: Option<&Value>, out: &mut Vec<Change>) {
        let is_table =
            |v: Option<&Value>| matches!(v, Some(Value::Table(t)) if !t.contains_key("kind"));
        if is_table(a) || is_table(b) {
            let empty = Table::new();
            let ta = a.and_then(Value::as_table).unwrap_or(&empty);
            let tb = b.and_then(Value::as_table).unwrap_or(&empty);
            let keys: std::collections::BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(&key, ta.get(k), tb.get(k), out);
            }
        } else if a != b {
            let show = |v: Option<&Value>| v.map_or("-".to_string(), |v| v.to_string());
            out.push(Change {
                key: prefix.to_string(),
                from: show(a),
                to: show(b),
            });
        }
    }
    let table = |c: &RunConfig| Value::try_from(c).expect("a RunConfig serialises");
    let mut out = Vec::new();
    walk("", Some(&table(a)), Some(&table(b)), &mut out);
    out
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

/// The 64-bit FNV-1a hash (offset basis 0xcbf29ce484222325, prime
/// 0x100000001b3).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Deep-merges `over` into `base` (tables merge key by key, other values
/// replace; a table with a `kind` key, an enum variant such as
/// `copy_schedule`, replaces as a whole).
pub fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if !o.contains_key("kind") => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Sets `a.b.c` in `table`, creating intermediate tables.
pub fn set_path(table: &mut Table, path: &str, value: Value) -> Result<()> {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty());
    let Some(last) = last else {
        bail!("invalid override key {path:?}");
    };
    let mut t = table;
    for p in parts {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        t = match entry {
            Value::Table(inner) => inner,
            _ => bail!("invalid override {path:?}: `{p}` is not a table"),
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Parses `key=value`; the value is TOML (`3e-4`, `[256, 256]`, `true`,
/// `"text"`), and a bare word is taken as a string.
pub fn parse_override(s: &str) -> Result<(String, Value)> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("invalid override {s:?}: expected key=value"))?;
    let key = key.trim().to_string();
    let value = value.trim();
    let parsed = toml::from_str::<Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(value.to_string()));
    Ok((key, parsed))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ov(s: &str) -> (String, Value) {
        parse_override(s).unwrap()
    }

    #[test]
    fn fnv1a_matches_its_reference_values() {
        // The published test vectors of FNV-1a 64.
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn threads_take_a_count_or_auto_and_refuse_the_rest() {
        let c = RunConfig::resolve(None, &[]).unwrap();
        assert_eq!(c.threads, Threads::Auto, "auto is the default");
        assert!(c.to_toml().contains("threads = \"auto\""));
        let ov = |v: &str| vec![parse_override(&format!("threads={v}")).unwrap()];
        let c = RunConfig::resolve(None, &ov("3")).unwrap();
        assert_eq!(c.threads, Threads::Count(3));
        assert_eq!(c.threads.resolve(), 3.min(available_cores()));
        let c = RunConfig::resolve(None, &ov("\"auto\"")).unwrap();
        assert_eq!(c.threads, Threads::Auto);
        let e = format!(
            "{:#}",
            RunConfig::resolve(None, &ov("\"many\"")).unwrap_err()
        );
        assert!(e.contains("threads") && e.contains("\"auto\""), "{e}");
        let e = format!("{:#}", RunConfig::resolve(None, &ov("0")).unwrap_err());
        assert!(e.contains("threads") && e.contains(">= 1"), "{e}");
    }

    #[test]
    fn auto_threads_divide_the_cores_among_concurrent_runs() {
        let cores = available_cores();
        assert_eq!(Threads::Auto.resolve(), cores);
        share_cores(cores * 2);
        assert_eq!(Threads::Auto.resolve(), 1, "never below one thread");
        share_cores(2);
        assert_eq!(Threads::Auto.resolve(), (cores / 2).max(1));
        assert_eq!(Threads::Count(cores).resolve(), cores, "a count is kept");
        assert_eq!(
            Threads::Count(cores + 5).resolve(),
            cores,
            "capped to the cores"
        );
        share_cores(1);
    }

    #[test]
    fn the_key_ignores_threads_only() {
        let a = RunConfig::resolve(None, &[]).unwrap();
        let mut b = a.clone();
        b.threads = Threads::Count(4);
        assert_eq!(a.key(), b.key());
        b.trainer.seed += 1;
        assert_ne!(a.key(), b.key());
        assert_eq!(a.key().len(), 12);
    }

    #[test]
    fn defaults_follow_dac_core() {
        let c = RunConfig::resolve(None, &[]).unwrap();
        assert_eq!(c.task, "cheetah-run");
        assert_eq!(c.algo, crate::algorithms::DAC);
        assert_eq!(c.action_repeat, 2);
        assert_eq!(
            c.agent_config::<dac_core::DacConfig>().unwrap(),
            dac_core::DacConfig::default()
        );
        assert_eq!(c.trainer, TrainerConfig::default());
        // Only the algorithm's own table is written.
        assert!(!c.to_toml().contains("[sac"));
    }

    #[test]
    fn sac_partial_common_keeps_sac_defaults() {
        let text = "algo = \"sac\"\ntask = \"pendulum\"\n[sac.common]\nbatch_size = 64\n";
        let c = RunConfig::resolve(Some(text), &[]).unwrap();
        let common = c.common();
        assert_eq!(common.batch_size, 64);
        assert!(!common.critic_layer_norm, "SAC's default has no LayerNorm");
        assert_eq!(c.action_repeat, 1);
    }

    #[test]
    fn overrides_apply_on_top_and_round_trip() {
        let text = "task = \"pendulum\"\n[trainer]\nreplay_ratio = 15\n";
        let c = RunConfig::resolve(
            Some(text),
            &[
                ov("trainer.replay_ratio=2"),
                ov("agent.common.learning_rate=1e-4"),
                ov("dac.copy_schedule={ kind = \"every\", every = 20000 }"),
            ],
        )
        .unwrap();
        assert_eq!(c.trainer.replay_ratio, 2);
        assert_eq!(c.common().learning_rate, 1e-4);
        let again = RunConfig::resolve(Some(&c.to_toml()), &[]).unwrap();
        assert_eq!(again, c);
    }

    #[test]
    fn changed_keys_names_each_difference() {
        let a = RunConfig::resolve(None, &[ov("task=pendulum")]).unwrap();
        let b = RunConfig::resolve(
            None,
            &[
                ov("task=pendulum"),
                ov("trainer.replay_ratio=15"),
                ov("agent.common.actor_hidden=[64, 64]"),
                ov("dac.copy_schedule={ kind = \"every\", every = 20000 }"),
            ],
        )
        .unwrap();
        assert!(changed_keys(&a, &a).is_empty());
        let keys: Vec<String> = changed_keys(&a, &b).into_iter().map(|c| c.key).collect();
        assert_eq!(
            keys,
            [
                "dac.common.actor_hidden",
                "dac.copy_schedule",
                "trainer.replay_ratio"
            ]
        );
        let c = &changed_keys(&a, &b)[2];
        assert_eq!(c.to_string(), "`trainer.replay_ratio` 3 -> 15");
    }

    #[test]
    fn td3_config_round_trips_with_and_without_the_optional_clip() {
        for extra in [vec![], vec![ov("td3.exploration_noise_clip=0.3")]] {
            let mut o = vec![ov("algo=td3"), ov("task=pendulum")];
            o.extend(extra.clone());
            let c = RunConfig::resolve(None, &o).unwrap();
            let td3 = c.agent_config::<dac_core::Td3Config>().unwrap();
            assert_eq!(td3.exploration_noise_clip, extra.first().map(|_| 0.3));
            assert!(!c.common().critic_layer_norm);
            assert_eq!(RunConfig::resolve(Some(&c.to_toml()), &[]).unwrap(), c);
        }
        let e = RunConfig::resolve(None, &[ov("algo=td3"), ov("td3.policy_delay=0")]);
        assert!(format!("{:#}", e.unwrap_err()).contains("td3.policy_delay"));
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = RunConfig::resolve(Some("[trainer]\nreplay_rato = 3\n"), &[]).unwrap_err();
        assert!(format!("{e:#}").contains("replay_rato"), "{e:#}");
        let e = RunConfig::resolve(None, &[ov("dac.common.learnin_rate=1")]).unwrap_err();
        assert!(format!("{e:#}").contains("learnin_rate"), "{e:#}");
        let e = RunConfig::resolve(None, &[ov("dac.common.discount=1.5")]).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("dac.common.discount") && msg.contains("(0, 1]"),
            "{msg}"
        );
        let e = RunConfig::resolve(None, &[ov("trainer.eval_every=0")]).unwrap_err();
        assert!(format!("{e:#}").contains("trainer.eval_every"), "{e:#}");
        let e = RunConfig::resolve(None, &[ov("task=cheetah-walk")]).unwrap_err();
        assert!(format!("{e:#}").contains("cheetah-run"), "{e:#}");
        let e =
            RunConfig::resolve(Some("algo = \"sac\"\n[dac]\ntarget_kl = 1.0\n"), &[]).unwrap_err();
        assert!(format!("{e:#}").contains("[dac]"), "{e:#}");
        let e = RunConfig::resolve(None, &[ov("dac.common.batch_size=abc")]).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("`dac.common.batch_size` = \"abc\""), "{msg}");
        let e = RunConfig::resolve(None, &[ov("agent.common.actor_hidden=64")]).unwrap_err();
        assert!(
            format!("{e:#}").contains("dac.common.actor_hidden"),
            "{e:#}"
        );
        let e = RunConfig::resolve(None, &[ov("backend=tpu")]).unwrap_err();
        assert!(format!("{e:#}").contains("tpu"), "{e:#}");
    }
}
