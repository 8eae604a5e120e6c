//! Building a run from its config: the environments (through the
//! registry), the agent on its backend, the trainer; and the memory check
//! that refuses a run too large for the machine (networks, replay buffer,
//! batch, evaluation; a sweep's workers together) before anything is
//! allocated.

use anyhow::{Context, Result, anyhow, bail};
use dac_core::nets::Footprint;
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

/// The networks the run's agent trains: its algorithm's
/// ([`dac_core::AlgoConfig::footprint`]), or, for a config that does not
/// check, the default of its shared hyperparameters (one actor and the
/// critic ensemble).
fn footprint(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Footprint {
    match config.recipe() {
        Ok(r) => r.footprint(obs_dim, action_dim),
        Err(_) => Footprint::actor_and_critic(&config.common(), obs_dim, action_dim, 1),
    }
}

/// A lower bound of the bytes the agent's networks take: per trained
/// parameter the value, its gradient and two Adam moments in f32, plus the
/// target copies.
pub fn network_bytes(config: &RunConfig, obs_dim: usize, action_dim: usize) -> u128 {
    footprint(config, obs_dim, action_dim)
        .networks
        .iter()
        .map(|n| 16 * n.parameters + if n.target { 4 * n.parameters } else { 0 })
        .sum()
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

/// Bytes of the sampled minibatch and of the activations and gradients
/// the networks keep per batch row (a lower bound: every hidden unit of
/// every actor and critic once forward, once backward, in f32).
pub fn batch_bytes(config: &RunConfig, obs_dim: usize, action_dim: usize) -> u128 {
    let units: u128 = footprint(config, obs_dim, action_dim)
        .networks
        .iter()
        .map(|n| n.hidden_units)
        .sum();
    let row = 4 * (2 * obs_dim as u128 + action_dim as u128 + 2) + 2 * 4 * units;
    config.common().batch_size as u128 * row
}

/// Bytes an evaluation keeps per episode: its return, and its column of
/// `eval.csv`'s row as text.
pub fn eval_bytes(config: &RunConfig) -> u128 {
    config.trainer.eval_episodes as u128 * 32
}

/// What a run needs in memory, by part ([`memory_estimate`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// Parameters, gradients, Adam moments and target critics ([`network_bytes`]).
    pub networks: u128,
    /// Replay rows the run writes ([`replay_bytes`]).
    pub replay: u128,
    /// The whole replay ring, reserved at once (`replay_capacity` rows).
    pub replay_reserved: u128,
    /// Minibatch and per-row activations ([`batch_bytes`]).
    pub batch: u128,
    /// Evaluation episodes' buffers ([`eval_bytes`]).
    pub eval: u128,
}

impl MemoryEstimate {
    /// The resident bytes: networks, written replay rows, batch and evaluation.
    pub fn total(&self) -> u128 {
        self.networks + self.replay + self.batch + self.eval
    }

    /// One line: the total in bytes and GiB, and its parts.
    pub fn describe(&self) -> String {
        format!(
            "{} bytes, {} (networks {}, replay buffer {}, batch {}, evaluation {})",
            self.total(),
            gib(self.total()),
            gib(self.networks),
            gib(self.replay),
            gib(self.batch),
            gib(self.eval)
        )
    }
}

/// Bytes for a reader: GiB with two decimals, or MiB below 1 GiB.
pub fn gib(b: u128) -> String {
    if b < 1 << 30 {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    } else {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    }
}

/// The memory a run of `config` needs, by part.
pub fn memory_estimate(config: &RunConfig, obs_dim: usize, action_dim: usize) -> MemoryEstimate {
    let t = &config.trainer;
    let row = 4 * (2 * obs_dim as u128 + action_dim as u128 + 2);
    MemoryEstimate {
        networks: network_bytes(config, obs_dim, action_dim),
        replay: replay_bytes(config, obs_dim, action_dim),
        replay_reserved: t.replay_capacity as u128 * row,
        batch: batch_bytes(config, obs_dim, action_dim),
        eval: eval_bytes(config),
    }
}

/// This machine's memory as a process may use it: physical memory (or a
/// lower cgroup limit) and swap, in bytes, if known.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MachineMemory {
    /// Physical memory, or the cgroup's `memory.max` where lower.
    pub ram: u128,
    /// Swap.
    pub swap: u128,
}

/// This machine's memory ([`MachineMemory`]), if known. `DAC_MEMORY_BYTES`
/// replaces the physical memory (a test, or a scheduler's allocation the
/// process cannot see).
pub fn machine_memory() -> Option<MachineMemory> {
    if let Some(b) = std::env::var("DAC_MEMORY_BYTES")
        .ok()
        .and_then(|v| v.trim().parse::<u128>().ok())
    {
        return Some(MachineMemory { ram: b, swap: 0 });
    }
    // SAFETY: sysinfo fills the struct it is given, which lives on this
    // stack frame.
    let mut info: libc::sysinfo = unsafe { std::mem::zeroed() };
    if unsafe { libc::sysinfo(&mut info) } != 0 {
        return None;
    }
    let unit = info.mem_unit.max(1) as u128;
    let mut ram = info.totalram as u128 * unit;
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|t| t.trim().parse::<u128>().ok());
    if let Some(limit) = cgroup {
        ram = ram.min(limit);
    }
    (ram > 0).then_some(MachineMemory {
        ram,
        swap: info.totalswap as u128 * unit,
    })
}

/// Refuses a run that cannot fit in memory, before anything is allocated
/// (an allocation failure aborts the process with a backtrace, the OOM
/// killer ends it without a word once the buffer fills): its resident
/// estimate ([`MemoryEstimate::total`]) against the machine's memory, and
/// its replay ring, reserved whole, against memory and swap. Returns the
/// estimate (`--dry-run` prints it).
pub fn check_memory(
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<MemoryEstimate> {
    let e = memory_estimate(config, obs_dim, action_dim);
    if let Some(m) = machine_memory() {
        refuse_over(&e, &m, config, obs_dim, action_dim)?;
    }
    Ok(e)
}

/// Refuses one run of estimate `e` that would not fit in `m`.
fn refuse_over(
    e: &MemoryEstimate,
    m: &MachineMemory,
    config: &RunConfig,
    obs_dim: usize,
    action_dim: usize,
) -> Result<()> {
    let c = config.common();
    if e.total() > m.ram {
        bail!(
            "this run would need at least {}: actor {:?}, critics {:?}, \
             {} replay transitions of observation {obs_dim} and action {action_dim}, \
             batch size {}, {} evaluation episodes; more than this machine's {} bytes \
             ({}) of memory; allowed: smaller hidden widths, trainer.replay_capacity, \
             --batch-size or --eval-episodes",
            e.describe(),
            c.actor_hidden,
            c.critic_hidden,
            config
                .trainer
                .replay_capacity
                .min(config.trainer.total_steps as usize),
            c.batch_size,
            config.trainer.eval_episodes,
            m.ram,
            gib(m.ram)
        );
    }
    if e.replay_reserved > m.ram + m.swap {
        bail!(
            "this run would reserve {} bytes ({}) for a replay buffer of \
             trainer.replay_capacity = {} transitions of observation {obs_dim} and action \
             {action_dim}, more than this machine's {} bytes ({}) of memory and swap; \
             allowed: a trainer.replay_capacity up to {}",
            e.replay_reserved,
            gib(e.replay_reserved),
            config.trainer.replay_capacity,
            m.ram + m.swap,
            gib(m.ram + m.swap),
            (m.ram + m.swap)
                / (e.replay_reserved / config.trainer.replay_capacity.max(1) as u128).max(1),
        );
    }
    Ok(())
}

/// Refuses a sweep whose `workers` largest cells at once cannot fit in
/// memory: each cell's estimate, and the largest `workers` summed.
/// Returns that sum (what `dac sweep --dry-run` prints); a cell whose
/// environment cannot be built is left to fail on its own.
pub fn check_sweep_memory(configs: &[&RunConfig], workers: usize) -> Result<u128> {
    let m = machine_memory();
    let mut dims: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    let mut est = Vec::new();
    for &c in configs {
        let d = match dims.get(&c.task) {
            Some(d) => *d,
            None => {
                let Ok(env) = make_env(&c.task, 0, c.action_repeat) else {
                    continue;
                };
                let d = (env.observation_spec().dim, env.action_spec().dim());
                dims.insert(c.task.clone(), d);
                d
            }
        };
        let e = memory_estimate(c, d.0, d.1);
        if let Some(m) = &m {
            refuse_over(&e, m, c, d.0, d.1)?;
        }
        est.push(e);
    }
    est.sort_by_key(|e| std::cmp::Reverse(e.total()));
    let k = workers.min(est.len());
    let sum: u128 = est[..k].iter().map(|e| e.total()).sum();
    if let Some(m) = m
        && k > 1
    {
        let reserved: u128 = est[..k].iter().map(|e| e.replay_reserved).sum();
        if sum > m.ram {
            bail!(
                "{k} cells at once (--workers {workers}) would need at least {sum} bytes ({}; \
                 the largest cell: {}), more than this machine's {} bytes ({}) of memory; \
                 allowed: fewer --workers, or smaller cells",
                gib(sum),
                est[0].describe(),
                m.ram,
                gib(m.ram)
            );
        }
        if reserved > m.ram + m.swap {
            bail!(
                "{k} cells at once (--workers {workers}) would reserve {reserved} bytes ({}) \
                 for their replay buffers, more than this machine's {} bytes ({}) of memory \
                 and swap; allowed: fewer --workers, or a smaller trainer.replay_capacity",
                gib(reserved),
                m.ram + m.swap,
                gib(m.ram + m.swap)
            );
        }
    }
    Ok(sum)
}

/// Builds the configured agent on the configured backend (refusing
/// networks too large for memory first).
pub fn make_agent(config: &RunConfig, obs_dim: usize, action_dim: usize) -> Result<Box<dyn Agent>> {
    check_memory(config, obs_dim, action_dim)?;
    let recipe = config.recipe()?;
    let agent = recipe.build(
        config.backend.build(config.threads.resolve())?,
        obs_dim,
        action_dim,
        config.trainer.seed,
    );
    let t = &config.trainer;
    if !(t.normalize_observations || t.normalize_rewards) {
        return Ok(agent);
    }
    let normalize = dac_core::NormalizeConfig {
        observations: t.normalize_observations,
        rewards: t.normalize_rewards.then_some(t.reward_g_max),
        discount: recipe.common().discount,
    };
    Ok(Box::new(dac_core::Normalized::new(agent, normalize)))
}

/// Builds a trainer (agent, training and evaluation environments) for `config`.
pub fn make_trainer(config: &RunConfig) -> Result<RunTrainer> {
    let seed = config.trainer.seed;
    let env = make_env(&config.task, seed, config.action_repeat)?;
    let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
    // Before the evaluation environment, the agent and the replay ring.
    check_memory(config, o, a)?;
    let eval_env = make_env(&config.task, seed.wrapping_add(1), config.action_repeat)?;
    let agent = make_agent(config, o, a)?;
    Trainer::new(config.trainer_checked()?, agent, env, eval_env).context("setting up the trainer")
}
