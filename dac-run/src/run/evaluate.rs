//! A saved agent: loading it from a run directory and evaluating it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use dac_core::{Agent, EvalRecord};

use crate::backend::BackendKind;
use crate::build::make_trainer;
use crate::config::RunConfig;
use crate::run::checkpoint;
use crate::run::run_dir::RunDir;

/// The agent a run directory saved, with the run's config: `file` when
/// given, else its `agent.safetensors`, else (an unfinished run) its
/// checkpoint. `dir` may also be an agent file itself (one the Python
/// package's `Agent.save` wrote, or a copied `agent.safetensors`): its
/// config is then the one recorded in the file. Also returns the file
/// read, for messages.
pub fn saved_agent(
    dir: &Path,
    file: Option<&Path>,
) -> Result<(RunConfig, dac_core::state::AgentState, PathBuf)> {
    if !dir.exists() {
        bail!(
            "{} does not exist; allowed: an agent file (agent.safetensors, a checkpoint) or a run directory",
            dir.display()
        );
    }
    if dir.is_file() && file.is_none() {
        let (state, info) = checkpoint::load_agent(dir)?;
        let text = info.config.ok_or_else(|| {
            anyhow!(
                "{} records no config (written by an older dac-rs); pass its run directory",
                dir.display()
            )
        })?;
        let config = RunConfig::resolve(Some(&text), &[])
            .with_context(|| format!("the config recorded in {}", dir.display()))?;
        return Ok((config, state, dir.to_path_buf()));
    }
    let rd = RunDir::new(dir);
    let config = rd.read_config().with_context(|| rd.unreadable())?;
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
