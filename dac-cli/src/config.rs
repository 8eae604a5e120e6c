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

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use dac_core::config::{
    BroConfig, CommonConfig, DacConfig, OacConfig, RedqConfig, SacConfig, Td3Config, TrainerConfig,
};
use dac_core::{Checked, ConfigError};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::presets;

/// The algorithm of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Decoupled Actor-Critic.
    Dac,
    /// Soft Actor-Critic.
    Sac,
    /// TD3 (Fujimoto et al., 2018).
    Td3,
    /// RedQ (Chen et al., 2021).
    Redq,
    /// OAC (Ciosek et al., 2019).
    Oac,
    /// ND-TOP: TD3 with a per-episode bandit over beta (Moskovitz et al., 2021).
    Top,
    /// BRO: Bigger, Regularized, Optimistic (Nauman et al., 2024).
    Bro,
}

impl Algo {
    /// Every algorithm.
    pub const ALL: [Algo; 7] = [
        Algo::Dac,
        Algo::Sac,
        Algo::Td3,
        Algo::Redq,
        Algo::Oac,
        Algo::Top,
        Algo::Bro,
    ];

    /// `dac`, `sac`, `td3`, `redq`, `oac`, `top`, `bro`: also the name of its config table.
    pub fn name(self) -> &'static str {
        match self {
            Algo::Dac => "dac",
            Algo::Sac => "sac",
            Algo::Td3 => "td3",
            Algo::Redq => "redq",
            Algo::Oac => "oac",
            Algo::Top => "top",
            Algo::Bro => "bro",
        }
    }

    /// Parses an algorithm name.
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| {
                anyhow!(
                    "invalid config: `algo` = {s:?}; allowed: {}",
                    Self::allowed()
                )
            })
    }

    /// The allowed names, quoted, for error messages.
    pub fn allowed() -> String {
        let names: Vec<_> = Self::ALL
            .iter()
            .map(|a| format!("{:?}", a.name()))
            .collect();
        names.join(", ")
    }
}

/// The backend's threads: a count, or `auto`, the cores this process may
/// run on ([`available_cores`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Threads {
    /// As many as [`available_cores`].
    Auto,
    /// Exactly this many (>= 1).
    Count(usize),
}

impl Threads {
    /// The thread count to build the backend with: `auto` is this process's
    /// cores divided among the runs it trains at once ([`share_cores`]).
    pub fn resolve(self) -> usize {
        match self {
            Threads::Auto => (available_cores() / CONCURRENT_RUNS.load(Ordering::Relaxed)).max(1),
            Threads::Count(n) => n,
        }
    }
}

/// Runs this process trains at once (`dac sweep --workers`), which divide
/// the cores that `threads = "auto"` gives each run.
static CONCURRENT_RUNS: AtomicUsize = AtomicUsize::new(1);

/// Declares that `runs` runs train at once in this process from now on, so
/// that `auto` threads give each `cores / runs` (at least 1) and `runs`
/// runs on a `runs`-core node never oversubscribe it.
pub fn share_cores(runs: usize) {
    CONCURRENT_RUNS.store(runs.max(1), Ordering::Relaxed);
}

impl std::str::FromStr for Threads {
    type Err = String;

    /// `auto` or a count (a count of 0 is refused by [`RunConfig::check`],
    /// naming the field).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(Threads::Auto),
            _ => s
                .parse()
                .map(Threads::Count)
                .map_err(|_| format!("threads: got {s:?}, expected {THREADS_ALLOWED}")),
        }
    }
}

/// The values `threads` takes, as errors name them.
const THREADS_ALLOWED: &str = "an integer >= 1 or \"auto\"";

/// The cores this process may run on: its CPU affinity mask and, on Linux,
/// its cgroup's CPU quota (what `std::thread::available_parallelism`
/// reads); 1 if neither can be read.
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Serialize for Threads {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Threads::Auto => s.serialize_str("auto"),
            Threads::Count(n) => s.serialize_u64(*n as u64),
        }
    }
}

impl<'de> Deserialize<'de> for Threads {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Count(u64),
            Name(String),
        }
        match Raw::deserialize(d)
            .map_err(|_| serde::de::Error::custom(format!("threads: expected {THREADS_ALLOWED}")))?
        {
            Raw::Count(n) => Ok(Threads::Count(n as usize)),
            Raw::Name(s) => s.parse().map_err(serde::de::Error::custom),
        }
    }
}

/// The tensor backend of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// `dac_nn::Faer<f32>`: hand-derived gradients on the CPU.
    Faer,
    /// `dac_nn::Candle`: candle's autograd.
    Candle,
}

impl BackendKind {
    /// `faer` or `candle`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Faer => "faer",
            BackendKind::Candle => "candle",
        }
    }
}

/// Every setting of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Task: `pendulum` (pure Rust gym swing-up) or a DMC name.
    pub task: String,
    /// Algorithm.
    pub algo: Algo,
    /// The named preset applied over the algorithm's defaults
    /// ([`crate::presets`]), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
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
    #[serde(default, skip_serializing_if = "is_zero")]
    pub video_every: u64,
    /// The training loop's schedule.
    pub trainer: TrainerConfig,
    /// DAC's hyperparameters (present when `algo = "dac"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dac: Option<DacConfig>,
    /// SAC's hyperparameters (present when `algo = "sac"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sac: Option<SacConfig>,
    /// TD3's hyperparameters (present when `algo = "td3"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub td3: Option<Td3Config>,
    /// RedQ's hyperparameters (present when `algo = "redq"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub redq: Option<RedqConfig>,
    /// OAC's hyperparameters (present when `algo = "oac"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oac: Option<OacConfig>,
    /// ND-TOP's hyperparameters, TD3's with a bandit (present when
    /// `algo = "top"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top: Option<Td3Config>,
    /// BRO's hyperparameters (present when `algo = "bro"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bro: Option<BroConfig>,
}

/// The same fields with every one optional: parses a user's file directly,
/// so that unknown keys and wrong types are reported with their line.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct PartialRunConfig {
    task: Option<String>,
    algo: Option<Algo>,
    preset: Option<String>,
    backend: Option<BackendKind>,
    threads: Option<Threads>,
    action_repeat: Option<usize>,
    metrics_every: Option<u64>,
    checkpoint_every: Option<u64>,
    keep_checkpoint: Option<bool>,
    video_every: Option<u64>,
    trainer: Option<TrainerConfig>,
    dac: Option<DacConfig>,
    sac: Option<SacConfig>,
    td3: Option<Td3Config>,
    redq: Option<RedqConfig>,
    oac: Option<OacConfig>,
    top: Option<Td3Config>,
    bro: Option<BroConfig>,
}

/// For serde: a zero `video_every` is left out of `config.toml`.
fn is_zero(x: &u64) -> bool {
    *x == 0
}

impl RunConfig {
    /// Defaults for a task and algorithm: Table 1, action repeat 2 on DMC
    /// tasks (1 for BRO, as its released code) and 1 on pendulum.
    pub fn defaults(task: &str, algo: Algo) -> Self {
        Self {
            task: task.to_string(),
            algo,
            preset: None,
            backend: BackendKind::Faer,
            threads: Threads::Auto,
            // BRO runs DMC at its native control step (docs/references.md, BRO A8).
            action_repeat: if task == "pendulum" || algo == Algo::Bro {
                1
            } else {
                2
            },
            metrics_every: 1000,
            checkpoint_every: 50_000,
            keep_checkpoint: false,
            video_every: 0,
            trainer: TrainerConfig::default(),
            dac: (algo == Algo::Dac).then(DacConfig::default),
            sac: (algo == Algo::Sac).then(SacConfig::default),
            td3: (algo == Algo::Td3).then(Td3Config::default),
            redq: (algo == Algo::Redq).then(RedqConfig::default),
            oac: (algo == Algo::Oac).then(OacConfig::default),
            top: (algo == Algo::Top).then(Td3Config::nd_top),
            bro: (algo == Algo::Bro).then(BroConfig::default),
        }
    }

    /// Resolves defaults, the preset (`preset` in the file or the
    /// overrides), the TOML text `file` (if any) and `overrides`
    /// (`key.path=value`), in this order, into a config, then checks it.
    pub fn resolve(file: Option<&str>, overrides: &[(String, Value)]) -> Result<Self> {
        let mut user = match file {
            Some(text) => {
                toml::from_str::<PartialRunConfig>(text).map_err(|e| anyhow!("{e}"))?;
                toml::from_str::<Table>(text).map_err(|e| anyhow!("{e}"))?
            }
            None => Table::new(),
        };
        for (key, value) in overrides {
            if key == "algo" || key == "task" || key == "preset" {
                set_path(&mut user, key, value.clone())?;
            }
        }
        let preset = match user.get("preset") {
            None => None,
            Some(Value::String(s)) => Some(presets::find(s)?),
            Some(v) => bail!("invalid config: `preset` = {v}; allowed: a preset name"),
        };
        let algo = match (user.get("algo"), preset) {
            (None, None) => Algo::Dac,
            (None, Some(p)) => p.algo,
            (Some(Value::String(s)), p) => {
                let algo = Algo::parse(s)?;
                if let Some(p) = p.filter(|p| p.algo != algo) {
                    bail!(
                        "invalid config: `preset` = {:?} is for `algo` = {:?}, but `algo` = {s:?}; \
                         allowed: `algo` = {:?} or no `algo`",
                        p.name,
                        p.algo.name(),
                        p.algo.name()
                    );
                }
                algo
            }
            (Some(v), _) => bail!("invalid config: `algo` = {v}; allowed: {}", Algo::allowed()),
        };
        for (key, value) in overrides {
            let key = match key.strip_prefix("agent.") {
                Some(rest) => format!("{}.{rest}", algo.name()),
                None => key.clone(),
            };
            set_path(&mut user, &key, value.clone())?;
        }
        let task = match user.get("task") {
            None => "cheetah-run".to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(v) => {
                bail!("invalid config: `task` = {v}; allowed: a task name (see `dac tasks`)")
            }
        };
        if let Some(other) = Algo::ALL
            .iter()
            .map(|a| a.name())
            .find(|&o| o != algo.name() && user.contains_key(o))
        {
            bail!(
                "invalid config: a `[{other}]` table is given but `algo` = \"{}\"; \
                 allowed: the `[{}]` table only",
                algo.name(),
                algo.name()
            );
        }
        let mut defaults = Table::try_from(Self::defaults(&task, algo))?;
        if let Some(p) = preset {
            merge(&mut defaults, p.table());
        }
        // Each override alone on the defaults first: a wrongly typed value
        // is then reported with its key (serde's message names only types).
        for (key, value) in overrides {
            let key = match key.strip_prefix("agent.") {
                Some(rest) => format!("{}.{rest}", algo.name()),
                None => key.clone(),
            };
            let mut one = Table::new();
            set_path(&mut one, &key, value.clone())?;
            let mut t = defaults.clone();
            merge(&mut t, one);
            if let Err(e) = Value::Table(t).try_into::<RunConfig>() {
                bail!("invalid config: `{key}` = {value}: {}", e.message());
            }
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
    /// change its threads, see `run::RESUMABLE_CHANGES`). Sweep files name
    /// each cell's directory with it, so that a changed base config never
    /// lands in the directory of an old result. FNV-1a, not std's hasher:
    /// its value is fixed by its definition, so keys stay valid across Rust
    /// releases and machines.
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
        if self.task != "pendulum"
            && let Err(e) = dac_env::task_info(&self.task)
        {
            let allowed = if self.task.contains('@') {
                // The variant's own message names the bad key or value.
                e.to_string()
            } else {
                let mut names = vec!["pendulum"];
                names.extend(dac_env::task_names());
                names.extend(dac_env::ALIASES.iter().map(|a| a.0));
                format!(
                    "{}, optionally with a variant TASK@key=value (keys {})",
                    names.join(", "),
                    dac_env::variants::VARIANT_KEYS.join(", ")
                )
            };
            return Err(err("task", format!("{:?}", self.task), &allowed));
        }
        if self.threads == Threads::Count(0) {
            return Err(err("threads", "0".into(), THREADS_ALLOWED));
        }
        if self.action_repeat == 0 {
            return Err(err("action_repeat", "0".into(), "an integer >= 1"));
        }
        if self.video_every > 0 && self.task == "pendulum" {
            return Err(err(
                "video_every",
                self.video_every.to_string(),
                "0 on the pure-Rust pendulum (it has no renderer; DMC's pendulum-swingup has one)",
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
        self.agent_check().map(|_| ())
    }

    fn agent_check(&self) -> Result<AgentConfig, ConfigError> {
        let common_keys = common_keys();
        let fix = |e: ConfigError, algo: &str| {
            let head = e.field.split('.').next().unwrap_or_default().to_string();
            if common_keys.contains(&head) {
                prefixed(e, &format!("{algo}.common."))
            } else {
                prefixed(e, &format!("{algo}."))
            }
        };
        match self.algo {
            Algo::Dac => self
                .dac
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Dac)
                .map_err(|e| fix(e, "dac")),
            Algo::Sac => self
                .sac
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Sac)
                .map_err(|e| fix(e, "sac")),
            Algo::Td3 => self
                .td3
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Td3)
                .map_err(|e| fix(e, "td3")),
            Algo::Redq => self
                .redq
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Redq)
                .map_err(|e| fix(e, "redq")),
            Algo::Oac => self
                .oac
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Oac)
                .map_err(|e| fix(e, "oac")),
            Algo::Top => self
                .top
                .clone()
                .unwrap_or_else(Td3Config::nd_top)
                .check()
                .map(AgentConfig::Td3)
                .map_err(|e| fix(e, "top")),
            Algo::Bro => self
                .bro
                .clone()
                .unwrap_or_default()
                .check()
                .map(AgentConfig::Bro)
                .map_err(|e| fix(e, "bro")),
        }
    }

    /// The checked agent config.
    pub fn agent(&self) -> Result<AgentConfig, ConfigError> {
        self.agent_check()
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
        match self.algo {
            Algo::Dac => self.dac.clone().unwrap_or_default().common,
            Algo::Sac => self.sac.clone().unwrap_or_default().common,
            Algo::Td3 => self.td3.clone().unwrap_or_default().common,
            Algo::Redq => self.redq.clone().unwrap_or_default().common,
            Algo::Oac => self.oac.clone().unwrap_or_default().common,
            Algo::Top => self.top.clone().unwrap_or_else(Td3Config::nd_top).common,
            Algo::Bro => self.bro.clone().unwrap_or_default().common,
        }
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

/// A checked agent config of either algorithm.
#[derive(Clone, Debug)]
pub enum AgentConfig {
    /// DAC.
    Dac(Checked<DacConfig>),
    /// SAC.
    Sac(Checked<SacConfig>),
    /// TD3, and ND-TOP (TD3 with a bandit).
    Td3(Checked<Td3Config>),
    /// RedQ.
    Redq(Checked<RedqConfig>),
    /// OAC.
    Oac(Checked<OacConfig>),
    /// BRO.
    Bro(Checked<BroConfig>),
}

fn common_keys() -> Vec<String> {
    // BRO's defaults set every optional field, so every key appears.
    match Value::try_from(BroConfig::default().common) {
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
        assert_eq!(c.threads.resolve(), 3);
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
        assert_eq!(Threads::Count(5).resolve(), 5, "a count is kept");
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
        assert_eq!(c.algo, Algo::Dac);
        assert_eq!(c.action_repeat, 2);
        assert_eq!(c.dac, Some(DacConfig::default()));
        assert_eq!(c.trainer, TrainerConfig::default());
        assert!(c.sac.is_none());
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
            let td3 = c.td3.clone().unwrap();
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
