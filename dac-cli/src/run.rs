//! One training run in its own directory: building the environments and the
//! agent from a [`RunConfig`], logging, checkpoints, resumption, evaluation of
//! a saved agent.
//!
//! A run directory holds:
//! - `config.toml`: the resolved config (every hyperparameter);
//! - `eval.csv`: `step,return_0,...,return_{n-1},mean`, one row per evaluation;
//! - `episodes.csv`: `step,return` (header, then one row per training episode);
//! - `metrics.jsonl`: every `metrics_every` gradient steps, one JSON object
//!   with `update`, `step` and every `dac_core::UpdateMetrics` field;
//! - `checkpoint.safetensors`: the latest checkpoint (see [`crate::checkpoint`]);
//! - `agent.safetensors`: the final agent (parameters, optimiser states);
//! - `summary.json`: [`Summary`], with `complete = true` once finished;
//! - `.lock`: the writer's lock ([`crate::lock`]), holding its PID.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use dac_core::envs::Pendulum;
use dac_core::{
    ActionRepeat, Agent, Backend, Bro, Dac, Env, EvalRecord, Oac, Observer, Redq, Sac, StateError,
    Td3, Trainer, UpdateMetrics,
};
use dac_nn::Faer;
use indicatif::{ProgressBar, ProgressState, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{self, RunInfo};
use crate::config::{AgentConfig, BackendKind, RunConfig};
use crate::lock::RunLock;

/// An environment as the runs use it.
pub type RunEnv = ActionRepeat<Box<dyn Env + Send>>;

/// A trainer as the runs use it.
pub type RunTrainer = Trainer<Box<dyn Agent>, RunEnv>;

/// Width and height of `video_every`'s GIFs: small enough that a video of a
/// DMC episode stays near 1 MB.
pub const VIDEO_SIZE: (usize, usize) = (160, 120);

/// Builds a task's environment: `pendulum` or a DMC name.
pub fn make_env(task: &str, seed: u64, repeat: usize) -> Result<RunEnv> {
    let env: Box<dyn Env + Send> = if task == "pendulum" {
        Box::new(Pendulum::new())
    } else {
        dac_env::make(task, seed).map_err(|e| match missing_common() {
            Some(why) => anyhow!("{why}"),
            None => anyhow!("{e}"),
        })?
    };
    ActionRepeat::new(env, repeat).map_err(|e| anyhow!("{e}"))
}

/// Why the DMC models cannot load when the suite folder exists but its
/// `common/` folder (included by every task's XML) does not: MuJoCo's own
/// error then names the task file, which is there.
pub(crate) fn missing_common() -> Option<String> {
    let suite = dac_env::assets::suite_dir();
    let common = suite.join("common");
    let complete = ["materials.xml", "skybox.xml", "visual.xml"]
        .iter()
        .all(|f| common.join(f).is_file());
    (suite.is_dir() && !complete).then(|| {
        format!(
            "the DMC model folder {} is missing or incomplete (it needs materials.xml, \
             skybox.xml and visual.xml, which every task's XML includes); fetch the model \
             files again with `{}` or set {} to a complete copy",
            common.display(),
            dac_env::assets::FETCH_COMMAND,
            dac_env::assets::MODELS_ENV
        )
    })
}

/// Parameters of an MLP `input -> hidden.. -> output` (weights, biases and,
/// with `layer_norm`, a gain and a bias per hidden unit).
fn mlp_parameters(input: usize, hidden: &[usize], output: usize, layer_norm: bool) -> u128 {
    let mut widths = vec![input as u128];
    widths.extend(hidden.iter().map(|&h| h as u128));
    widths.push(output as u128);
    let dense: u128 = widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
    let norm: u128 = if layer_norm {
        hidden.iter().map(|&h| 2 * h as u128).sum()
    } else {
        0
    };
    dense + norm
}

/// Parameters of a BroNet (`dac_core::MlpSpec::bronet`): input layer,
/// `blocks` residual blocks of two LayerNorm'd dense layers, head.
fn bronet_parameters(input: usize, shape: dac_core::config::BroNetShape, output: usize) -> u128 {
    let (w, b) = (shape.width as u128, shape.blocks as u128);
    let layer = |fan_in: u128| fan_in * w + 3 * w;
    layer(input as u128) + 2 * b * layer(w) + w * output as u128 + output as u128
}

/// A lower bound of the bytes the agent's networks take: per trained
/// parameter the value, its gradient and two Adam moments in f32, plus the
/// target critics.
pub fn network_bytes(config: &RunConfig, obs_dim: usize, action_dim: usize) -> u128 {
    let c = config.common();
    let actor = match c.actor_bronet {
        Some(b) => bronet_parameters(obs_dim, b, 2 * action_dim),
        None => mlp_parameters(obs_dim, &c.actor_hidden, 2 * action_dim, false),
    };
    let outputs = config.bro.as_ref().map_or(1, |b| b.quantiles);
    let member = match c.critic_bronet {
        Some(b) => bronet_parameters(obs_dim + action_dim, b, outputs),
        None => mlp_parameters(
            obs_dim + action_dim,
            &c.critic_hidden,
            outputs,
            c.critic_layer_norm,
        ),
    };
    let critic = c.num_critics as u128 * member;
    // DAC and BRO train a second (optimistic) actor (BRO's about as large).
    let actors = if config.dac.is_some() || config.bro.is_some() {
        2
    } else {
        1
    };
    16 * (actors * actor + critic) + 4 * critic
}

/// The bytes of the replay rows the run writes: per transition the f32
/// observation, next observation, action, reward and mask, that is
/// `4 (2 obs + act + 2)` bytes, for `min(replay_capacity, total_steps)` rows (the ring is
/// allocated zeroed, so the rows a run never writes are never resident).
/// The `released` and `dac-plus` presets' 3M rows: 1.9 GB at humanoid
/// sizes (observation 67, action 21), 5.8 GB at dog sizes (223, 38).
pub fn replay_bytes(config: &RunConfig, obs_dim: usize, action_dim: usize) -> u128 {
    let t = &config.trainer;
    let rows = (t.replay_capacity as u128).min(u128::from(t.total_steps));
    rows * 4 * (2 * obs_dim as u128 + action_dim as u128 + 2)
}

/// This machine's physical memory in bytes, if known.
fn physical_memory() -> Option<u128> {
    // SAFETY: sysconf reads system constants; no memory is passed.
    let (pages, size) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    (pages > 0 && size > 0).then(|| pages as u128 * size as u128)
}

/// Refuses runs whose networks and replay rows cannot fit in memory,
/// before anything is allocated (an allocation failure, or the OOM killer
/// once the buffer fills, ends the process without a word).
pub fn check_memory(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Result<()> {
    let nets = network_bytes(config, obs_dim, action_dim);
    let replay = replay_bytes(config, obs_dim, action_dim);
    let need = nets + replay;
    if let Some(have) = physical_memory()
        && need > have
    {
        let c = config.common();
        let gib = |b: u128| b as f64 / (1u64 << 30) as f64;
        bail!(
            "this run would need at least {need} bytes: its networks (actor {:?}, critics {:?}) \
             {:.1} GiB for parameters, gradients and Adam moments, and its replay buffer \
             ({} transitions of observation {obs_dim} and action {action_dim}) {:.1} GiB; \
             more than this machine's {have} bytes of memory; choose smaller hidden widths \
             or a smaller trainer.replay_capacity",
            c.actor_hidden,
            c.critic_hidden,
            gib(nets),
            config
                .trainer
                .replay_capacity
                .min(config.trainer.total_steps as usize),
            gib(replay)
        );
    }
    Ok(())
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
        AgentConfig::Bro(c) => Box::new(Bro::new(backend, c, obs_dim, action_dim, seed)),
    })
}

/// Builds the configured agent on the configured backend (refusing
/// networks too large for memory first).
pub fn make_agent(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Result<Box<dyn Agent>> {
    check_memory(config, obs_dim, action_dim)?;
    match config.backend {
        BackendKind::Faer => agent_on(
            Faer::<f32>::new(config.threads.resolve()),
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
    /// `videos/`, where `video_every` writes.
    pub fn videos(&self) -> PathBuf {
        self.root.join("videos")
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
    /// Backend threads of the last session (`threads = "auto"` resolved).
    #[serde(default)]
    pub threads: usize,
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

/// A metrics.jsonl line: SAC has no DAC-only metrics, so they are all
/// `null` (dac-core reports `kl_per_dim` as an empty list for SAC).
fn metrics_json(line: &MetricsLine) -> serde_json::Result<serde_json::Value> {
    let mut v = serde_json::to_value(line)?;
    if line.metrics.kl.is_none()
        && line.metrics.kl_per_dim.is_empty()
        && let Some(o) = v.as_object_mut()
    {
        o.insert("kl_per_dim".into(), serde_json::Value::Null);
    }
    Ok(v)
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
            let r = metrics_json(&line)
                .and_then(|v| serde_json::to_writer(&mut self.metrics, &v))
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
    /// Held while the session writes the directory.
    _lock: RunLock,
    dir: RunDir,
    config: RunConfig,
    trainer: RunTrainer,
    logger: Logger,
    obs_dim: usize,
    action_dim: usize,
    seconds_before: f64,
    resumes: u64,
}

/// Steps per second for the progress bar: whole steps, three significant
/// digits below 100 (`2367 steps/s`, `45.2 steps/s`).
fn rate(per_sec: f64) -> String {
    if per_sec >= 100.0 || per_sec == 0.0 {
        format!("{per_sec:.0} steps/s")
    } else if per_sec >= 10.0 {
        format!("{per_sec:.1} steps/s")
    } else {
        format!("{per_sec:.2} steps/s")
    }
}

fn bar(console: Console, total: u64, start: u64) -> ProgressBar {
    let bar = if console == Console::Interactive {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({rate}, ETA {eta}) {msg}",
        )
        .expect("valid template")
        .with_key("rate", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = w.write_str(&rate(s.per_sec()));
        }),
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
            config: Some(self.config.to_toml()),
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
            threads: self.config.threads.resolve(),
            resumes: self.resumes,
        }
    }

    fn write_summary(&self, s: &Summary) -> Result<()> {
        let text = serde_json::to_string_pretty(s)? + "\n";
        checkpoint::write_atomic(&self.dir.summary(), text.as_bytes())
    }

    /// Writes a checkpoint; `false` (nothing written) mid-episode on an
    /// environment that cannot snapshot itself, so the caller retries at
    /// the next step.
    fn checkpoint(&mut self, seconds: f64) -> Result<bool> {
        // The replay buffer is streamed into the file from where it lies:
        // a checkpoint costs the agent snapshot, not a copy of the buffer.
        let meta = match self.trainer.meta() {
            Ok(meta) => meta,
            Err(StateError::NotAtBoundary) => return Ok(false),
            Err(e) => return Err(anyhow!("taking a checkpoint: {e}")),
        };
        let agent = self.trainer.agent.export_state();
        let mut info = self.info()?;
        info.train_seconds = seconds;
        checkpoint::save_checkpoint(
            &self.dir.checkpoint(),
            &meta,
            &agent,
            self.trainer.buffer(),
            &info,
        )?;
        self.write_summary(&self.summary(seconds, false))?;
        Ok(true)
    }

    /// Renders one evaluation episode of the agent being trained into
    /// `videos/step<N>.gif` (acting touches no training state).
    fn video(&mut self, step: u64) -> Result<()> {
        let options = crate::render::RenderOptions {
            checkpoint: None,
            episodes: 1,
            camera: None,
            width: VIDEO_SIZE.0,
            height: VIDEO_SIZE.1,
            out: None,
            seed: self.config.trainer.seed.wrapping_add(1),
            max_steps: None,
        };
        let out = self.dir.videos().join(format!("step{step:08}.gif"));
        let r = crate::render::render_agent(&self.config, &mut *self.trainer.agent, &options, &out)
            .with_context(|| format!("--video-every: rendering step {step}"))?;
        self.logger.println(format!(
            "step {step:>8}  video {} (return {:.2})",
            r.path.display(),
            r.returns[0]
        ));
        Ok(())
    }

    fn drive(mut self) -> Result<Summary> {
        let start = Instant::now();
        let total = self.config.trainer.total_steps;
        let every = self.config.checkpoint_every;
        let mut last = self.trainer.step_count();
        let elapsed = |s: &Self| s.seconds_before + start.elapsed().as_secs_f64();
        while self.trainer.step_count() < total {
            // The safe point: between agent steps. A stop request (SIGTERM,
            // SIGUSR1; see crate::stop) checkpoints here and ends the
            // session; mid-episode on an environment that cannot snapshot
            // itself, the next steps are taken until one can.
            if crate::stop::requested() {
                let t = elapsed(&self);
                if self.checkpoint(t)? {
                    let step = self.trainer.step_count();
                    self.logger.bar.abandon();
                    return Err(crate::stop::Interrupted { step: Some(step) }.into());
                }
            }
            self.trainer.advance(&mut self.logger)?;
            let step = self.trainer.step_count();
            let video = self.config.video_every;
            if video > 0 && step.is_multiple_of(video) {
                self.video(step)?;
            }
            // Mid-episode too where the environment snapshots itself (every
            // DMC task); otherwise at the next episode boundary.
            if every > 0 && step < total && step - last >= every {
                let t = elapsed(&self);
                if self.checkpoint(t)? {
                    last = step;
                }
            }
        }
        let seconds = elapsed(&self);
        // No wall-clock time in the agent file: equal runs give equal bytes.
        let info = self.info()?;
        checkpoint::save_agent(&self.dir.agent(), &self.trainer.agent.export_state(), &info)?;
        if self.config.keep_checkpoint {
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
    lock: RunLock,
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
    let mut episodes = open_log(&dir.episodes(), lens.map(|i| i.episodes_bytes))?;
    if lens.is_none() {
        writeln!(episodes, "step,return")?;
    }
    let logger = Logger {
        bar: bar(console, config.trainer.total_steps, 0),
        console,
        metrics: open_log(&dir.metrics(), lens.map(|i| i.metrics_bytes))?,
        eval: open_log(&dir.eval(), lens.map(|i| i.eval_bytes))?,
        episodes,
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
        _lock: lock,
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
/// Everything that can fail on bad input (environment, models, agent) is
/// built before the directory is touched, so a failed start leaves nothing.
pub fn train(dir: &Path, config: RunConfig, console: Console) -> Result<Summary> {
    let rd = RunDir::new(dir);
    refuse_existing_run(&rd)?;
    let trainer = make_trainer(&config)?;
    if config.video_every > 0 {
        crate::render::check_renderable(&config).context("--video-every")?;
    }
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let lock = RunLock::acquire(dir)?;
    // Again under the lock: another `dac train` may have won the race.
    refuse_existing_run(&rd)?;
    checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes())?;
    start_fresh(lock, rd, config, trainer, console)
}

fn refuse_existing_run(rd: &RunDir) -> Result<()> {
    let dir = rd.root.display();
    if rd.config().exists() {
        if rd.is_complete() {
            bail!("{dir} already holds a complete run; choose another --run-dir");
        }
        bail!(
            "{dir} already holds a run; continue it with `dac resume {dir}` or choose another --run-dir"
        );
    }
    Ok(())
}

fn start_fresh(
    lock: RunLock,
    rd: RunDir,
    config: RunConfig,
    trainer: RunTrainer,
    console: Console,
) -> Result<Summary> {
    session(lock, rd, config, trainer, console, None)?.start()
}

impl Session {
    /// Prints what is trained and trains it from step 0.
    fn start(self) -> Result<Summary> {
        let s = self;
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
}

/// Keys a resumed run may change in `config.toml`: they decide how the run
/// is computed or logged to disk, not what it computes (`trainer.total_steps`
/// may also grow, see [`resume`]).
pub const RESUMABLE_CHANGES: [&str; 5] = [
    "backend",
    "threads",
    "checkpoint_every",
    "keep_checkpoint",
    "video_every",
];

/// Continues the run in `dir` from its checkpoint (or `checkpoint`), or
/// starts it over when it has none yet. With `steps`, first raises the
/// run's `trainer.total_steps` to it (extending an interrupted run, or a
/// finished one that kept its checkpoint). Refuses a checkpoint of another
/// task, algorithm or network layout, a corrupt or truncated one, and a
/// `config.toml` changed since the checkpoint (naming the changed keys).
pub fn resume(
    dir: &Path,
    checkpoint: Option<&Path>,
    steps: Option<u64>,
    console: Console,
) -> Result<Summary> {
    let rd = RunDir::new(dir);
    let not_a_run = || anyhow!("{} is not a run directory (no config.toml)", dir.display());
    // A `dac train` that is still starting holds the lock before it writes
    // config.toml: where a lock file exists, ask the lock first, so that
    // such a directory is reported as in use, not as no run at all.
    if !rd.config().exists() && !dir.join(crate::lock::LOCK_FILE).exists() {
        return Err(not_a_run());
    }
    let lock = RunLock::acquire(dir)?;
    if !rd.config().exists() {
        return Err(not_a_run());
    }
    let mut config = rd
        .read_config()
        .with_context(|| format!("{} is not a run directory", dir.display()))?;
    let extend = match steps {
        Some(n) if n < config.trainer.total_steps => bail!(
            "--steps {n} is below the run's trainer.total_steps = {}; a run can only be extended",
            config.trainer.total_steps
        ),
        Some(n) => n > config.trainer.total_steps,
        None => false,
    };
    if extend {
        config.trainer.total_steps = steps.expect("extend implies steps");
        config.check()?;
    }
    let path = checkpoint.map_or_else(|| rd.checkpoint(), Path::to_path_buf);
    if rd.is_complete() && checkpoint.is_none() && !extend {
        bail!(
            "{} is already complete; extend it with `dac resume {} --steps N`",
            dir.display(),
            dir.display()
        );
    }
    if !path.exists() {
        if checkpoint.is_some() {
            bail!("no checkpoint at {}", path.display());
        }
        if rd.is_complete() {
            bail!(
                "{} finished without keeping its checkpoint (keep_checkpoint = false), so its \
                 replay buffer is gone and it cannot be extended; start a new run (set \
                 keep_checkpoint = true for runs you may extend)",
                dir.display()
            );
        }
        if console != Console::Quiet {
            println!(
                "{} has no checkpoint yet; starting the run over",
                dir.display()
            );
        }
        let trainer = make_trainer(&config)?;
        if extend {
            checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes())?;
        }
        let mut s = session(lock, rd, config, trainer, console, None)?;
        s.resumes = s.dir.read_summary().map_or(0, |p| p.resumes) + 1;
        s.write_summary(&s.summary(0.0, false))?;
        return s.start();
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
    if let Some(text) = &info.config {
        check_unchanged(&path, text, &config)?;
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
    if extend {
        checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes())?;
    }
    let mut s = session(lock, rd, config, trainer, console, Some(&info))?;
    s.seconds_before = info.train_seconds;
    s.resumes = prior.map_or(0, |p| p.resumes) + 1;
    s.logger.last_eval = s.trainer.eval_history().last().map(|r| r.mean);
    // `episodes` counts episodes started; a mid-episode checkpoint's
    // running one is not finished yet.
    s.logger.episode_count = state.meta.episodes - u64::from(state.meta.episode.is_some());
    // Counted now, not at the next checkpoint: a resume killed before one
    // still counts.
    s.write_summary(&s.summary(s.seconds_before, false))?;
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

/// Refuses `config` (the run directory's `config.toml`, with `--steps`
/// applied) unless it equals `stored` (what the checkpoint was written
/// with) up to [`RESUMABLE_CHANGES`] and a grown `trainer.total_steps`.
fn check_unchanged(path: &Path, stored: &str, config: &RunConfig) -> Result<()> {
    let old = RunConfig::resolve(Some(stored), &[])
        .with_context(|| format!("the config recorded in {}", path.display()))?;
    let changes: Vec<String> = crate::config::changed_keys(&old, config)
        .into_iter()
        .filter(|c| !RESUMABLE_CHANGES.contains(&c.key.as_str()))
        .filter(|c| {
            c.key != "trainer.total_steps" || config.trainer.total_steps < old.trainer.total_steps
        })
        .map(|c| c.to_string())
        .collect();
    if !changes.is_empty() {
        bail!(
            "config.toml differs from the config checkpoint {} was written with: {}; \
             a resumed run keeps its hyperparameters (restore these values, or start a new run). \
             Only trainer.total_steps may grow (`dac resume DIR --steps N`), and {} may change",
            path.display(),
            changes.join(", "),
            RESUMABLE_CHANGES.join(", ")
        );
    }
    Ok(())
}

/// The agent a run directory saved, with the run's config: `file` when
/// given, else its `agent.safetensors`, else (an unfinished run) its
/// checkpoint. Also returns the file read, for messages.
pub fn saved_agent(
    dir: &Path,
    file: Option<&Path>,
) -> Result<(RunConfig, dac_core::state::AgentState, PathBuf)> {
    let rd = RunDir::new(dir);
    let config = rd
        .read_config()
        .with_context(|| format!("{} is not a run directory", dir.display()))?;
    let file = match file {
        Some(f) => f.to_path_buf(),
        None if rd.agent().exists() => rd.agent(),
        None if rd.checkpoint().exists() => rd.checkpoint(),
        None => bail!(
            "{} has neither agent.safetensors nor a checkpoint",
            dir.display()
        ),
    };
    let (state, _) = checkpoint::load_agent(&file)?;
    Ok((config, state, file))
}

/// Loads a [`saved_agent`] into a freshly built agent of its config.
pub fn import_agent(
    agent: &mut dyn Agent,
    state: &dac_core::state::AgentState,
    file: &Path,
    task: &str,
) -> Result<()> {
    agent
        .import_state(state)
        .map_err(|e| anyhow!("{} does not fit {task}: {e}", file.display()))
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
    let (mut config, state, file) = saved_agent(dir, None)?;
    if let Some(t) = task {
        config.task = t.to_string();
    }
    if let Some(b) = backend {
        config.backend = b;
    }
    config.trainer.seed = seed;
    config.trainer.eval_episodes = episodes;
    config.trainer.total_steps = 1;
    config.trainer.initial_steps = 0;
    config.check()?;
    let mut trainer = make_trainer(&config)?;
    import_agent(&mut trainer.agent, &state, &file, &config.task)?;
    Ok(trainer.evaluate()?)
}

#[cfg(test)]
mod tests {
    use super::rate;

    #[test]
    fn the_rate_has_a_sensible_precision() {
        assert_eq!(rate(2366.5635), "2367 steps/s");
        assert_eq!(rate(45.234), "45.2 steps/s");
        assert_eq!(rate(2.71), "2.71 steps/s");
        assert_eq!(rate(0.0), "0 steps/s");
    }
}
