//! One training session over a run directory: holds its lock, drives the
//! trainer, writes logs, checkpoints, videos, the summary and the final
//! agent. [`train`] starts a fresh run; [`crate::run::resume`] continues one.

use std::fs;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use dac_core::{Agent, EvalRecord, StateError};

use crate::build::{RunTrainer, VIDEO_SIZE, make_trainer};
use crate::config::RunConfig;
use crate::run::checkpoint::{self, RunInfo};
use crate::run::lock::RunLock;
use crate::run::logger::{Console, Logger, bar, open_log};
use crate::run::run_dir::{RunDir, Summary};
use crate::run::tensorboard::{RunLog, last_episode_end};

/// A run directory being trained.
pub(crate) struct Session {
    /// Held while the session writes the directory.
    pub(crate) _lock: RunLock,
    pub(crate) dir: RunDir,
    pub(crate) config: RunConfig,
    pub(crate) trainer: RunTrainer,
    pub(crate) logger: Logger,
    pub(crate) obs_dim: usize,
    pub(crate) action_dim: usize,
    pub(crate) seconds_before: f64,
    pub(crate) resumes: u64,
    pub(crate) hooks: Hooks,
}

/// A driving program's call after each evaluation (see [`Hooks::on_eval`]).
pub type EvalHook = Box<dyn FnMut(&EvalRecord) -> Result<()> + Send>;

/// A driving program's stop request (see [`Hooks::stop`]).
pub type StopHook = Box<dyn FnMut() -> bool + Send>;

/// What a program driving a run (the Python package's `train`) adds to
/// it: a call after each evaluation, and a stop request of its own (a
/// Ctrl-C that its interpreter, not a signal handler, saw).
#[derive(Default)]
pub struct Hooks {
    /// Called with each evaluation's record once it is logged. An error
    /// ends the run at the next safe point, as a stop request does: the
    /// checkpoint is written there (mid-episode on an environment that
    /// cannot snapshot itself, at the end of the episode), then the run
    /// returns that error, with the [`crate::run::stop::Interrupted`] step as
    /// its cause; `dac resume` continues it. At the last evaluation the run
    /// completes first.
    pub on_eval: Option<EvalHook>,
    /// Asked between agent steps, with [`crate::run::stop::requested`]: `true`
    /// stops the run as a signal does (checkpoint, then
    /// [`crate::run::stop::Interrupted`]).
    pub stop: Option<StopHook>,
}

impl Hooks {
    fn stop_requested(&mut self) -> bool {
        self.stop.as_mut().is_some_and(|stop| stop())
    }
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

    pub(crate) fn summary(&self, seconds: f64, complete: bool) -> Summary {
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

    pub(crate) fn write_summary(&self, s: &Summary) -> Result<()> {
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

    pub(crate) fn drive(mut self) -> Result<Summary> {
        let start = Instant::now();
        let total = self.config.trainer.total_steps;
        let every = self.config.checkpoint_every;
        let mut last = self.trainer.step_count();
        let elapsed = |s: &Self| s.seconds_before + start.elapsed().as_secs_f64();
        // An evaluation callback's error, ending the session at the next
        // safe point like a stop request.
        let mut failed: Option<anyhow::Error> = None;
        while self.trainer.step_count() < total {
            // The safe point: between agent steps. A stop request (SIGTERM,
            // SIGUSR1; see crate::run::stop) or a callback's error checkpoints
            // here and ends the session; mid-episode on an environment that
            // cannot snapshot itself, the next steps are taken until one can.
            if failed.is_some() || crate::run::stop::requested() || self.hooks.stop_requested() {
                let t = elapsed(&self);
                if self.checkpoint(t)? {
                    let step = self.trainer.step_count();
                    self.logger.bar.abandon();
                    let stopped = crate::run::stop::Interrupted { step: Some(step) };
                    return Err(match failed {
                        // The callback's error, with where the run stopped.
                        Some(e) => anyhow::Error::new(stopped).context(format!("{e:#}")),
                        None => stopped.into(),
                    });
                }
            }
            let evaluations = self.trainer.eval_history().len();
            self.trainer.advance(&mut self.logger)?;
            if failed.is_none()
                && self.trainer.eval_history().len() > evaluations
                && let Some(on_eval) = &mut self.hooks.on_eval
            {
                let record = self.trainer.eval_history().last().expect("grew").clone();
                if let Err(e) = on_eval(&record) {
                    failed = Some(e);
                }
            }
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
        self.finish(seconds, failed)
    }

    /// Ends a session whose run reached its last step: the agent file, the
    /// summary, the checkpoint kept or removed, the closing line.
    fn finish(mut self, seconds: f64, failed: Option<anyhow::Error>) -> Result<Summary> {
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
        if let Some(e) = failed {
            // The callback failed at the last evaluation: the run is
            // complete, and its error still ends the call.
            return Err(e);
        }
        if self.logger.console != Console::Quiet {
            outln!(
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

pub(crate) fn session(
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
    let tensorboard = if config.tensorboard {
        // A new event file per session; its START drops what an earlier
        // session wrote after the checkpoint this one continues from.
        let log = RunLog::open(
            &dir.tensorboard(),
            trainer.step_count(),
            lens.map_or(0.0, |i| i.train_seconds),
            last_episode_end(&dir.episodes()),
            config.common().num_critics,
        )
        .with_context(|| format!("opening an event file in {}", dir.tensorboard().display()))?;
        Some(log)
    } else {
        None
    };
    let logger = Logger {
        bar: bar(console, config.trainer.total_steps, 0),
        console,
        metrics: open_log(&dir.metrics(), lens.map(|i| i.metrics_bytes))?,
        eval: open_log(&dir.eval(), lens.map(|i| i.eval_bytes))?,
        episodes,
        tensorboard,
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
        hooks: Hooks::default(),
    })
}

/// Trains a fresh run in `dir` (created; it must not hold a run already).
/// Everything that can fail on bad input (environment, models, agent) is
/// built before the directory is touched, so a failed start leaves nothing.
pub fn train(dir: &Path, config: RunConfig, console: Console) -> Result<Summary> {
    train_with(dir, config, console, Hooks::default())
}

/// [`train`], with a driving program's [`Hooks`].
pub fn train_with(
    dir: &Path,
    config: RunConfig,
    console: Console,
    hooks: Hooks,
) -> Result<Summary> {
    let rd = RunDir::new(dir);
    refuse_existing_run(&rd)?;
    let trainer = make_trainer(&config)?;
    if config.video_every > 0 {
        crate::render::check_renderable(&config).context("--video-every")?;
    }
    let created = !dir.exists();
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let lock = RunLock::acquire(dir)?;
    // Again under the lock: another `dac train` may have won the race.
    refuse_existing_run(&rd)?;
    if let Err(e) = checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes()) {
        // Nothing of the run was written (a full disk): under the lock, a
        // directory this call made goes again rather than stay behind
        // holding only the lock file (`remove_dir` leaves it if anything
        // else is in it).
        if created {
            let _ = fs::remove_file(lock.path());
            drop(lock);
            let _ = fs::remove_dir(dir);
        }
        return Err(e);
    }
    start_fresh(lock, rd, config, trainer, console, hooks)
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

pub(crate) fn start_fresh(
    lock: RunLock,
    rd: RunDir,
    config: RunConfig,
    trainer: RunTrainer,
    console: Console,
    hooks: Hooks,
) -> Result<Summary> {
    let mut s = session(lock, rd, config, trainer, console, None)?;
    s.hooks = hooks;
    s.start()
}

impl Session {
    /// Prints what is trained and trains it from step 0.
    pub(crate) fn start(self) -> Result<Summary> {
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
