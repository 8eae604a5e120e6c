//! One training run in its own directory: building the environments and the
//! agent from a [`RunConfig`], logging, checkpoints, resumption, evaluation of
//! a saved agent.
//!
//! A run directory holds:
//! - `config.toml`: the resolved config (every hyperparameter);
//! - `eval.csv`: `step,return_0,...,return_{n-1},mean`, one row per evaluation;
//! - `episodes.csv`: `step,return`, one row per training episode;
//! - `metrics.jsonl`: every `metrics_every` gradient steps, one JSON object
//!   with `update`, `step` and every `dac_core::UpdateMetrics` field;
//! - `checkpoint.safetensors`: the latest checkpoint (see [`crate::checkpoint`]);
//! - `agent.safetensors`: the final agent (parameters, optimiser states);
//! - `summary.json`: [`Summary`], with `complete = true` once finished;

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use dac_core::envs::Pendulum;
use dac_core::{
    ActionRepeat, Agent, Backend, Dac, Env, EvalRecord, Oac, Observer, Redq, Sac, Td3, Trainer,
    UpdateMetrics,
};
use dac_nn::Faer;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, RunInfo};
use crate::config::{AgentConfig, BackendKind, RunConfig};

/// An environment as the runs use it.
pub type RunEnv = ActionRepeat<Box<dyn Env + Send>>;

/// A trainer as the runs use it.
pub type RunTrainer = Trainer<Box<dyn Agent>, RunEnv>;

/// Builds a task's environment: `pendulum` or a DMC name.
pub fn make_env(task: &str, seed: u64, repeat: usize) -> Result<RunEnv> {
    let env: Box<dyn Env + Send> = if task == "pendulum" {
        Box::new(Pendulum::new())
    } else {
        dac_env::make(task, seed).map_err(|e| anyhow!("{e}"))?
    };
    ActionRepeat::new(env, repeat).map_err(|e| anyhow!("{e}"))
}

/// Builds the configured agent on any backend.
pub fn agent_on<B: Backend + 'static>(
    backend: B,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<Box<dyn Agent>> {
    let seed = config.trainer.seed;
    Ok(match config.agent()? {
        AgentConfig::Dac(c) => Box::new(Dac::new(backend, c, obs_dim, action_dim, seed)),
        AgentConfig::Sac(c) => Box::new(Sac::new(backend, c, obs_dim, action_dim, seed)),
        AgentConfig::Td3(c) => Box::new(Td3::new(backend, c, obs_dim, action_dim, seed)),
        AgentConfig::Redq(c) => Box::new(Redq::new(backend, c, obs_dim, action_dim, seed)),
        AgentConfig::Oac(c) => Box::new(Oac::new(backend, c, obs_dim, action_dim, seed)),
    })
}

/// Builds the configured agent on the configured backend.
pub fn make_agent(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Result<Box<dyn Agent>> {
    match config.backend {
        BackendKind::Faer => agent_on(
            Faer::<f32>::new(config.threads),
            config,
            obs_dim,
            action_dim,
        ),
        // candle chooses its own CPU threads; `threads` applies to faer.
        BackendKind::Candle => agent_on(dac_nn::Candle::<f32>::cpu(), config, obs_dim, action_dim),
    }
}

/// Builds a trainer (agent, training and evaluation environments) for `config`.
pub fn make_trainer(config: &RunConfig) -> Result<RunTrainer> {
    let seed = config.trainer.seed;
    let env = make_env(&config.task, seed, config.action_repeat)?;
    let eval_env = make_env(&config.task, seed.wrapping_add(1), config.action_repeat)?;
    let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
    let agent = make_agent(config, o, a)?;
    Trainer::new(config.trainer_checked()?, agent, env, eval_env).context("setting up the trainer")
}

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
    /// Times the run was resumed from a checkpoint.
    pub resumes: u64,
}

/// How a run reports to the console.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Console {
    /// A progress bar on a terminal, plain lines otherwise.
    Interactive,
    /// Plain lines only (evaluations, divergences).
    Plain,
    /// Nothing.
    Quiet,
}

/// The observer of a run: writes the logs and drives the progress bar.
struct Logger {
    bar: ProgressBar,
    console: Console,
    metrics: BufWriter<File>,
    eval: BufWriter<File>,
    episodes: BufWriter<File>,
    metrics_every: u64,
    updates: u64,
    episode_count: u64,
    divergences: u64,
    eval_header: bool,
    last_eval: Option<f64>,
    last_metrics: Option<UpdateMetrics>,
    error: Option<std::io::Error>,
}

#[derive(Serialize)]
struct MetricsLine<'a> {
    update: u64,
    step: u64,
    #[serde(flatten)]
    metrics: &'a UpdateMetrics,
}

impl Logger {
    fn println(&self, line: String) {
        match self.console {
            Console::Quiet => {}
            _ if self.bar.is_hidden() => println!("{line}"),
            _ => self.bar.println(line),
        }
    }

    fn message(&self) -> String {
        let eval = self
            .last_eval
            .map_or("-".to_string(), |r| format!("{r:.1}"));
        let mut msg = format!("eval {eval}");
        if let Some(m) = &self.last_metrics {
            msg += &format!(" | Q {:.1} alpha {:.3}", m.q_mean, m.alpha);
            if let (Some(b), Some(kl)) = (m.beta_ub, m.kl) {
                msg += &format!(" beta_ub {b:.2} KL {kl:.2}");
            }
        }
        if self.divergences > 0 {
            msg += &format!(" | diverged {}", self.divergences);
        }
        msg
    }

    fn io(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }

    /// Flushes every log and returns their sizes (metrics, eval, episodes).
    fn flush(&mut self) -> Result<(u64, u64, u64)> {
        if let Some(e) = self.error.take() {
            return Err(e).context("writing the run logs");
        }
        self.metrics.flush()?;
        self.eval.flush()?;
        self.episodes.flush()?;
        let len = |w: &BufWriter<File>| -> Result<u64> { Ok(w.get_ref().metadata()?.len()) };
        Ok((len(&self.metrics)?, len(&self.eval)?, len(&self.episodes)?))
    }
}

impl Observer for Logger {
    fn on_update(&mut self, step: u64, metrics: &UpdateMetrics) {
        self.updates += 1;
        if self.updates.is_multiple_of(self.metrics_every) {
            let line = MetricsLine {
                update: self.updates,
                step,
                metrics,
            };
            let r = serde_json::to_writer(&mut self.metrics, &line)
                .map_err(std::io::Error::other)
                .and_then(|_| self.metrics.write_all(b"\n"));
            self.io(r);
            self.last_metrics = Some(metrics.clone());
        }
    }
    fn on_step(&mut self, step: u64) {
        self.bar.set_position(step);
        if step.is_multiple_of(1000) {
            self.bar.set_message(self.message());
        }
    }
    fn on_episode(&mut self, step: u64, episode_return: f64) {
        self.episode_count += 1;
        let r = writeln!(self.episodes, "{step},{episode_return}");
        self.io(r);
    }
    fn on_eval(&mut self, record: &EvalRecord) {
        if !self.eval_header {
            let mut h = String::from("step");
            for i in 0..record.returns.len() {
                h += &format!(",return_{i}");
            }
            h += ",mean";
            let r = writeln!(self.eval, "{h}");
            self.io(r);
            self.eval_header = true;
        }
        let mut row = record.step.to_string();
        for r in &record.returns {
            row += &format!(",{r}");
        }
        row += &format!(",{}", record.mean);
        let r = writeln!(self.eval, "{row}").and_then(|_| self.eval.flush());
        self.io(r);
        self.last_eval = Some(record.mean);
        self.println(format!(
            "step {:>8}  eval return {:>8.2}",
            record.step, record.mean
        ));
        self.bar.set_message(self.message());
    }
    fn on_divergence(&mut self, step: u64, reason: &str) {
        self.divergences += 1;
        self.println(format!(
            "step {step}: environment diverged ({reason}); reset"
        ));
    }
}

/// Opens a log for appending after cutting it to `len` bytes (what it held
/// at the checkpoint).
fn open_log(path: &Path, len: Option<u64>) -> Result<BufWriter<File>> {
    let f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    if let Some(len) = len {
        let have = f.metadata()?.len();
        if have < len {
            bail!(
                "{} has {have} bytes, less than the {len} the checkpoint recorded; \
                 the run directory was altered",
                path.display()
            );
        }
        f.set_len(len)?;
    } else {
        f.set_len(0)?;
    }
    Ok(BufWriter::new(f))
}

struct Session {
    dir: RunDir,
    config: RunConfig,
    trainer: RunTrainer,
    logger: Logger,
    obs_dim: usize,
    action_dim: usize,
    seconds_before: f64,
    resumes: u64,
}

fn bar(console: Console, total: u64, start: u64) -> ProgressBar {
    let bar = if console == Console::Interactive {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, ETA {eta}) {msg}",
        )
        .expect("valid template"),
    );
    bar.set_position(start);
    bar.reset_eta();
    bar
}

impl Session {
    fn info(&mut self) -> Result<RunInfo> {
        let (m, e, p) = self.logger.flush()?;
        Ok(RunInfo {
            task: self.config.task.clone(),
            algo: self.config.algo.name().to_string(),
            backend: self.config.backend.name().to_string(),
            obs_dim: self.obs_dim,
            action_dim: self.action_dim,
            metrics_bytes: m,
            eval_bytes: e,
            episodes_bytes: p,
            updates: self.logger.updates,
            train_seconds: 0.0,
        })
    }

    fn summary(&self, seconds: f64, complete: bool) -> Summary {
        let h = self.trainer.eval_history();
        let steps = self.trainer.step_count();
        Summary {
            task: self.config.task.clone(),
            algo: self.config.algo.name().to_string(),
            backend: self.config.backend.name().to_string(),
            seed: self.config.trainer.seed,
            complete,
            steps,
            total_steps: self.config.trainer.total_steps,
            updates: self.logger.updates,
            episodes: self.logger.episode_count,
            divergences: self.logger.divergences,
            evaluations: h.len(),
            final_eval: h.last().map(|r| r.mean),
            best_eval: h.iter().map(|r| r.mean).reduce(f64::max),
            train_seconds: seconds,
            steps_per_second: if seconds > 0.0 {
                steps as f64 / seconds
            } else {
                0.0
            },
            resumes: self.resumes,
        }
    }

    fn write_summary(&self, s: &Summary) -> Result<()> {
        let text = serde_json::to_string_pretty(s)? + "\n";
        checkpoint::write_atomic(&self.dir.summary(), text.as_bytes())
    }

    fn checkpoint(&mut self, seconds: f64) -> Result<()> {
        let state = self
            .trainer
            .state()
            .map_err(|e| anyhow!("taking a checkpoint: {e}"))?;
        let mut info = self.info()?;
        info.train_seconds = seconds;
        checkpoint::save_trainer(&self.dir.checkpoint(), &state, &info)?;
        self.write_summary(&self.summary(seconds, false))
    }

    fn drive(mut self) -> Result<Summary> {
        let start = Instant::now();
        let total = self.config.trainer.total_steps;
        let every = self.config.checkpoint_every;
        let mut last = self.trainer.step_count();
        let elapsed = |s: &Self| s.seconds_before + start.elapsed().as_secs_f64();
        while self.trainer.step_count() < total {
            self.trainer.advance(&mut self.logger)?;
            let step = self.trainer.step_count();
            if every > 0
                && step < total
                && step - last >= every
                && self.trainer.at_episode_boundary()
            {
                let t = elapsed(&self);
                self.checkpoint(t)?;
                last = step;
            }
        }
        let seconds = elapsed(&self);
        // No wall-clock time in the agent file: equal runs give equal bytes.
        let info = self.info()?;
        checkpoint::save_agent(&self.dir.agent(), &self.trainer.agent.export_state(), &info)?;
        if self.config.keep_checkpoint && self.trainer.at_episode_boundary() {
            self.checkpoint(seconds)?;
        }
        let summary = self.summary(seconds, true);
        self.write_summary(&summary)?;
        if !self.config.keep_checkpoint && self.dir.checkpoint().exists() {
            fs::remove_file(self.dir.checkpoint())?;
        }
        self.logger.bar.finish_with_message(self.logger.message());
        if self.logger.console != Console::Quiet {
            println!(
                "done in {:.1}s ({:.0} steps/s); final eval {:.2}, best eval {:.2}",
                seconds,
                summary.steps_per_second,
                summary.final_eval.unwrap_or(f64::NAN),
                summary.best_eval.unwrap_or(f64::NAN)
            );
        }
        Ok(summary)
    }
}

fn session(
    dir: RunDir,
    config: RunConfig,
    trainer: RunTrainer,
    console: Console,
    lens: Option<&RunInfo>,
) -> Result<Session> {
    if let Some(i) = lens {
        // Check every log before cutting any.
        for (p, len) in [
            (dir.metrics(), i.metrics_bytes),
            (dir.eval(), i.eval_bytes),
            (dir.episodes(), i.episodes_bytes),
        ] {
            let have = fs::metadata(&p).map_or(0, |m| m.len());
            if have < len {
                bail!(
                    "{} has {have} bytes, less than the {len} the checkpoint recorded; \
                     the run directory was altered or the checkpoint is another run's",
                    p.display()
                );
            }
        }
    }
    let (obs_dim, action_dim) = (trainer.agent.obs_dim(), trainer.agent.action_dim());
    let logger = Logger {
        bar: bar(console, config.trainer.total_steps, 0),
        console,
        metrics: open_log(&dir.metrics(), lens.map(|i| i.metrics_bytes))?,
        eval: open_log(&dir.eval(), lens.map(|i| i.eval_bytes))?,
        episodes: open_log(&dir.episodes(), lens.map(|i| i.episodes_bytes))?,
        metrics_every: config.metrics_every,
        updates: lens.map_or(0, |i| i.updates),
        episode_count: 0,
        divergences: 0,
        eval_header: lens.is_some_and(|i| i.eval_bytes > 0),
        last_eval: None,
        last_metrics: None,
        error: None,
    };
    Ok(Session {
        dir,
        config,
        trainer,
        logger,
        obs_dim,
        action_dim,
        seconds_before: 0.0,
        resumes: 0,
    })
}

/// Trains a fresh run in `dir` (created; it must not hold a run already).
pub fn train(dir: &Path, config: RunConfig, console: Console) -> Result<Summary> {
    let rd = RunDir::new(dir);
    if rd.config().exists() {
        if rd.is_complete() {
            bail!(
                "{} already holds a complete run; choose another --run-dir",
                dir.display()
            );
        }
        bail!(
            "{} already holds a run; continue it with `dac resume {}` or choose another --run-dir",
            dir.display(),
            dir.display()
        );
    }
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes())?;
    start_fresh(rd, config, console)
}

fn start_fresh(rd: RunDir, config: RunConfig, console: Console) -> Result<Summary> {
    let trainer = make_trainer(&config)?;
    let s = session(rd, config, trainer, console, None)?;
    s.logger.println(format!(
        "training {} on {} (obs {}, action {}) for {} steps, seed {}, backend {}; logs in {}",
        s.trainer.agent.name(),
        s.config.task,
        s.obs_dim,
        s.action_dim,
        s.config.trainer.total_steps,
        s.config.trainer.seed,
        s.config.backend.name(),
        s.dir.root.display()
    ));
    s.drive()
}

/// Continues the run in `dir` from its checkpoint (or `checkpoint`), or
/// starts it over when it has none yet. Refuses a checkpoint of another
/// task, algorithm or network layout, and a corrupt or truncated one.
pub fn resume(dir: &Path, checkpoint: Option<&Path>, console: Console) -> Result<Summary> {
    let rd = RunDir::new(dir);
    let config = rd
        .read_config()
        .with_context(|| format!("{} is not a run directory", dir.display()))?;
    if rd.is_complete() && checkpoint.is_none() {
        bail!("{} is already complete", dir.display());
    }
    let path = checkpoint.map_or_else(|| rd.checkpoint(), Path::to_path_buf);
    if !path.exists() {
        if checkpoint.is_some() {
            bail!("no checkpoint at {}", path.display());
        }
        if console != Console::Quiet {
            println!(
                "{} has no checkpoint yet; starting the run over",
                dir.display()
            );
        }
        return start_fresh(rd, config, console);
    }
    let (state, info) = checkpoint::load_trainer(&path)?;
    let refuse = |what: &str, found: &dyn std::fmt::Display, here: &dyn std::fmt::Display| {
        anyhow!(
            "checkpoint {} is for {what} {found}, this run is {here}",
            path.display()
        )
    };
    if info.task != config.task {
        return Err(refuse("task", &info.task, &config.task));
    }
    if info.algo != config.algo.name() {
        return Err(refuse("algorithm", &info.algo, &config.algo.name()));
    }
    let prior = rd.read_summary();
    // Validate the checkpoint against this run before touching its logs.
    let mut trainer = make_trainer(&config)?;
    let (o, a) = (trainer.agent.obs_dim(), trainer.agent.action_dim());
    if (info.obs_dim, info.action_dim) != (o, a) {
        return Err(refuse(
            "sizes",
            &format!("obs {} action {}", info.obs_dim, info.action_dim),
            &format!("obs {o} action {a}"),
        ));
    }
    trainer
        .restore(&state)
        .map_err(|e| anyhow!("checkpoint {} does not fit this run: {e}", path.display()))?;
    let mut s = session(rd, config, trainer, console, Some(&info))?;
    s.seconds_before = info.train_seconds;
    s.resumes = prior.map_or(0, |p| p.resumes) + 1;
    s.logger.last_eval = s.trainer.eval_history().last().map(|r| r.mean);
    s.logger.episode_count = state.meta.episodes;
    s.logger.bar.set_position(s.trainer.step_count());
    s.logger.bar.reset_eta();
    let note = if info.backend != s.config.backend.name() {
        format!(" (written by the {} backend)", info.backend)
    } else {
        String::new()
    };
    s.logger.println(format!(
        "resuming {} on {} at step {} of {} from {}{note}",
        s.config.algo.name(),
        s.config.task,
        s.trainer.step_count(),
        s.config.trainer.total_steps,
        path.display()
    ));
    s.drive()
}

/// Evaluates the saved agent of a run directory (its `agent.safetensors`, or
/// its checkpoint when unfinished) for `episodes` episodes on its task (or
/// `task`, of the same sizes), seeded by `seed`.
pub fn evaluate(
    dir: &Path,
    episodes: usize,
    seed: u64,
    task: Option<&str>,
    backend: Option<BackendKind>,
) -> Result<EvalRecord> {
    let rd = RunDir::new(dir);
    let mut config = rd
        .read_config()
        .with_context(|| format!("{} is not a run directory", dir.display()))?;
    let file = if rd.agent().exists() {
        rd.agent()
    } else if rd.checkpoint().exists() {
        rd.checkpoint()
    } else {
        bail!(
            "{} has neither agent.safetensors nor a checkpoint",
            dir.display()
        );
    };
    let (state, _) = checkpoint::load_agent(&file)?;
    if let Some(t) = task {
        config.task = t.to_string();
    }
    if let Some(b) = backend {
        config.backend = b;
    }
    config.trainer.seed = seed;
    config.trainer.eval_episodes = episodes;
    config.trainer.total_steps = 1;
    config.check()?;
    let mut trainer = make_trainer(&config)?;
    trainer
        .agent
        .import_state(&state)
        .map_err(|e| anyhow!("{} does not fit {}: {e}", file.display(), config.task))?;
    Ok(trainer.evaluate()?)
}
