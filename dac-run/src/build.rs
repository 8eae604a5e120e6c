//! Building a run from its config: the environments (through the
//! registry), the agent on its backend, the trainer; and the memory check
//! that refuses networks too large before anything is allocated.

use anyhow::{Context, Result, anyhow, bail};
use dac_core::{ActionRepeat, Agent, Env, Trainer};

use crate::config::RunConfig;
use crate::registry;

/// An environment as the runs use it.
pub type RunEnv = ActionRepeat<Box<dyn Env + Send>>;

/// A trainer as the runs use it.
pub type RunTrainer = Trainer<Box<dyn Agent>, RunEnv>;

/// Width and height of `video_every`'s GIFs: small enough that a video of a
/// DMC episode stays near 1 MB.
pub const VIDEO_SIZE: (usize, usize) = (160, 120);

/// Builds a task's environment from the installed registry (`pendulum`,
/// a DMC name, or a user's environment), with `repeat` action repeat.
pub fn make_env(task: &str, seed: u64, repeat: usize) -> Result<RunEnv> {
    let env = registry::current().make_env(task, seed)?;
    ActionRepeat::new(env, repeat).map_err(|e| anyhow!("{e}"))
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
    let recipe = config.recipe().ok();
    let outputs = recipe.as_ref().map_or(1, |r| r.critic_outputs()) as u128;
    let member = match c.critic_bronet {
        Some(b) => bronet_parameters(obs_dim + action_dim, b, outputs as usize),
        None => mlp_parameters(
            obs_dim + action_dim,
            &c.critic_hidden,
            outputs as usize,
            c.critic_layer_norm,
        ),
    };
    let critic = c.num_critics as u128 * member;
    // DAC and BRO train a second (optimistic) actor (BRO's about as large).
    let actors = recipe.as_ref().map_or(1, |r| r.actors()) as u128;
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

/// Builds the configured agent on the configured backend (refusing
/// networks too large for memory first).
pub fn make_agent(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Result<Box<dyn Agent>> {
    check_memory(config, obs_dim, action_dim)?;
    let recipe = config.recipe()?;
    Ok(recipe.build(
        config.backend.build(config.threads.resolve()),
        obs_dim,
        action_dim,
        config.trainer.seed,
    ))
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
