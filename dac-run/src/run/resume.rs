//! Continuing an interrupted run exactly where its checkpoint stopped.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};

use crate::build::make_trainer;
use crate::config::RunConfig;
use crate::run::checkpoint;
use crate::run::lock::RunLock;
use crate::run::logger::Console;
use crate::run::run_dir::{RunDir, Summary};
use crate::run::training::{Hooks, session};

/// Keys a resumed run may change in `config.toml`: they decide how the run
/// is computed or logged to disk, not what it computes (`trainer.total_steps`
/// may also grow, see [`resume`]).
pub(crate) const RESUMABLE_CHANGES: [&str; 6] = [
    "backend",
    "threads",
    "checkpoint_every",
    "keep_checkpoint",
    "video_every",
    "tensorboard",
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
    resume_with(dir, checkpoint, steps, console, Hooks::default())
}

/// [`resume`], with a driving program's [`Hooks`].
pub fn resume_with(
    dir: &Path,
    checkpoint: Option<&Path>,
    steps: Option<u64>,
    console: Console,
    hooks: Hooks,
) -> Result<Summary> {
    let run = Opened::open(dir, steps)?;
    let path = checkpoint.map_or_else(|| run.rd.checkpoint(), Path::to_path_buf);
    if run.rd.is_complete() && checkpoint.is_none() && !run.extend {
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
        if run.rd.is_complete() {
            bail!(
                "{} finished without keeping its checkpoint (keep_checkpoint = false), so its \
                 replay buffer is gone and it cannot be extended; start a new run (set \
                 keep_checkpoint = true for runs you may extend)",
                dir.display()
            );
        }
        if console != Console::Quiet {
            outln!(
                "{} has no checkpoint yet; starting the run over",
                dir.display()
            );
        }
        return run.start_over(console, hooks);
    }
    run.continue_from(&path, console, hooks)
}

/// A run directory opened for resuming: its lock held, its config read
/// (and raised to the requested steps: `extend`).
struct Opened {
    lock: RunLock,
    rd: RunDir,
    config: RunConfig,
    extend: bool,
}

impl Opened {
    /// Locks the run in `dir` and reads its config; with `steps`, raises
    /// its `trainer.total_steps` (never lowers it).
    fn open(dir: &Path, steps: Option<u64>) -> Result<Opened> {
        let rd = RunDir::new(dir);
        let not_a_run = || anyhow!("{} is not a run directory (no config.toml)", dir.display());
        // A `dac train` that is still starting holds the lock before it writes
        // config.toml: where a lock file exists, ask the lock first, so that
        // such a directory is reported as in use, not as no run at all.
        if !rd.config().exists() && !dir.join(crate::run::lock::LOCK_FILE).exists() {
            return Err(not_a_run());
        }
        let lock = RunLock::acquire(dir)?;
        if !rd.config().exists() {
            return Err(not_a_run());
        }
        let mut config = rd.read_config().with_context(|| rd.unreadable())?;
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
        Ok(Opened {
            lock,
            rd,
            config,
            extend,
        })
    }

    /// Starts a run that has no checkpoint yet over, counting a resume.
    fn start_over(self, console: Console, hooks: Hooks) -> Result<Summary> {
        let Opened {
            lock,
            rd,
            config,
            extend,
        } = self;
        let trainer = make_trainer(&config)?;
        if extend {
            checkpoint::write_atomic(&rd.config(), config.to_toml().as_bytes())?;
        }
        let mut s = session(lock, rd, config, trainer, console, None)?;
        s.hooks = hooks;
        s.resumes = s.dir.read_summary().map_or(0, |p| p.resumes) + 1;
        s.write_summary(&s.summary(0.0, false))?;
        s.start()
    }

    /// Continues the run from the checkpoint at `path`, after checking that
    /// it is this run's (task, algorithm, config, sizes).
    fn continue_from(self, path: &Path, console: Console, hooks: Hooks) -> Result<Summary> {
        let Opened {
            lock,
            rd,
            config,
            extend,
        } = self;
        let (state, info) = checkpoint::load_trainer(path)?;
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
            check_unchanged(path, text, &config)?;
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
        s.hooks = hooks;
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
