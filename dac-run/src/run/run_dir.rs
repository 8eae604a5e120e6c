//! The files of a run directory and its `summary.json`.
//!
//! A run directory holds:
//! - `config.toml`: the resolved config (every hyperparameter);
//! - `eval.csv`: `step,return_0,...,return_{n-1},mean`, one row per evaluation;
//! - `episodes.csv`: `step,return` (header, then one row per training episode);
//! - `metrics.jsonl`: every `metrics_every` gradient steps, one JSON object
//!   with `update`, `step` and the quantities the algorithm measured
//!   (`dac_core::UpdateMetrics::visit`; format 2, docs/cli.md);
//! - `checkpoint.safetensors`: the latest checkpoint (see [`crate::run::checkpoint`]);
//! - `agent.safetensors`: the final agent (parameters, optimiser states);
//! - `summary.json`: [`Summary`], with `complete = true` once finished;
//! - `.lock`: the writer's lock ([`crate::run::lock`]), holding its PID;
//! - `videos/`: evaluation-episode GIFs (`video_every`);
//! - `tensorboard/`: one TensorBoard event file per session (`tensorboard`,
//!   see [`crate::run::tensorboard`]).

use std::fs;
use std::path::PathBuf;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;

/// The files of a run directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    /// The directory.
    pub root: PathBuf,
}

impl RunDir {
    /// A run directory at `root` (not created).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }
    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// `videos/`, where `video_every` writes.
    pub fn videos(&self) -> PathBuf {
        self.root.join("videos")
    }
    /// `tensorboard/`, where `tensorboard = true` writes its event files.
    pub fn tensorboard(&self) -> PathBuf {
        self.root.join(crate::run::tensorboard::FOLDER)
    }
    /// `eval.csv`.
    pub fn eval(&self) -> PathBuf {
        self.root.join("eval.csv")
    }
    /// `episodes.csv`.
    pub fn episodes(&self) -> PathBuf {
        self.root.join("episodes.csv")
    }
    /// `metrics.jsonl`.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.jsonl")
    }
    /// `checkpoint.safetensors`.
    pub fn checkpoint(&self) -> PathBuf {
        self.root.join("checkpoint.safetensors")
    }
    /// `agent.safetensors`.
    pub fn agent(&self) -> PathBuf {
        self.root.join("agent.safetensors")
    }
    /// `summary.json`.
    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }
    /// The summary, if one was written.
    pub fn read_summary(&self) -> Option<Summary> {
        let text = fs::read_to_string(self.summary()).ok()?;
        serde_json::from_str(&text).ok()
    }
    /// Whether the run finished.
    pub fn is_complete(&self) -> bool {
        self.read_summary().is_some_and(|s| s.complete)
    }
    /// The resolved config of the run.
    pub fn read_config(&self) -> Result<RunConfig> {
        RunConfig::from_file(&self.config(), &[])
    }

    /// What a run directory whose config cannot be read is: a run on an
    /// environment this program does not know (a Python user's, or one
    /// another program registered), said so; otherwise not a run.
    pub fn unreadable(&self) -> String {
        match self.unknown_task() {
            Some(task) => format!(
                "{} is a run on the environment {task:?}, which this program does not know: \
                 a Python user's own environment (dac_rs.train(..., env=...)) or one another \
                 program registered; use it there (dac_rs.Agent.load, dac_rs.resume(..., env=...))",
                self.root.display()
            ),
            None => format!("{} is not a run directory", self.root.display()),
        }
    }

    /// The `task` that `config.toml` names, read as text: the registry
    /// need not know it (a user's environment not yet provided).
    pub fn task(&self) -> Option<String> {
        task_in(&fs::read_to_string(self.config()).ok()?)
    }

    /// The `task` of `config.toml` where the installed registry does not
    /// know it (a name without a variant).
    fn unknown_task(&self) -> Option<String> {
        let task = self.task()?;
        let known = crate::registry::current().check_task(&task).is_ok();
        (!known && !task.contains('@')).then_some(task)
    }
}

/// The `task` a config's TOML text names, if it parses and names one.
pub fn task_in(text: &str) -> Option<String> {
    let table: toml::Table = toml::from_str(text).ok()?;
    table.get("task")?.as_str().map(str::to_string)
}

/// What `summary.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Task.
    pub task: String,
    /// Algorithm.
    pub algo: String,
    /// Backend.
    pub backend: String,
    /// Run seed.
    pub seed: u64,
    /// Whether the run reached `total_steps`.
    pub complete: bool,
    /// Agent steps taken.
    pub steps: u64,
    /// Agent steps configured.
    pub total_steps: u64,
    /// Gradient steps taken.
    pub updates: u64,
    /// Training episodes finished (in this run directory's logs).
    pub episodes: u64,
    /// Environment divergences (reset and dropped), this session.
    pub divergences: u64,
    /// Number of evaluations.
    pub evaluations: usize,
    /// Mean return of the last evaluation.
    pub final_eval: Option<f64>,
    /// Best mean evaluation return.
    pub best_eval: Option<f64>,
    /// Wall-clock training seconds, summed over sessions.
    pub train_seconds: f64,
    /// Agent steps per second over `train_seconds`.
    pub steps_per_second: f64,
    /// Backend threads of the last session (`threads = "auto"` resolved).
    #[serde(default)]
    pub threads: usize,
    /// Times the run was resumed from a checkpoint.
    pub resumes: u64,
}
