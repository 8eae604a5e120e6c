//! DeepMind Control Suite tasks on MuJoCo 2.2.2, through our own FFI.
//!
//! The 29 tasks of the paper's Table 2, Table 3 (DreamerV3's proprioceptive
//! set) and dog comparison, plus quadruped-walk, reproduced from dm_control
//! 1.0.9's task code and model files (see `docs/environments.md`):
//! observation keys flattened in dm_control's order, the same rewards,
//! initial-state distributions and stepping sequence (`mj_step2`, `mj_step` ×
//! (n−1), `mj_step1`), 1000 control steps per episode ending with
//! `truncated = true`. Task names may carry a variant,
//! `TASK@reward_scale=10` or `TASK@reward_noise=0.5` ([`variants`]).
//!
//! [`DmcEnv`] gives researchers the state API to test their code against
//! dm_control: [`DmcEnv::physics_state`] / [`DmcEnv::set_physics_state`]
//! (time, qpos, qvel, act, ctrl, warm start and the task's per-episode model
//! edits), [`DmcEnv::observe_f64`] and [`DmcEnv::observation_keys`].
//!
//! ```no_run
//! use dac_core::env::Env;
//! let mut env = dac_env::make("cheetah-run", 0).unwrap();
//! let mut obs = vec![0.0f32; env.observation_spec().dim];
//! env.reset(None, &mut obs).unwrap();
//! let action = vec![0.0f32; env.action_spec().dim()];
//! let out = env.step(&action, &mut obs).unwrap();
//! assert!((0.0..=1.0).contains(&out.reward));
//! ```
//!
//! The model files are fetched by `scripts/fetch-dmc-models.sh` into
//! `$DAC_DMC_MODELS` (default `~/.cache/dac-rs/dmc-1.0.9`).
#![warn(missing_docs)]

pub mod assets;
pub mod dmc;
mod domains;
pub mod ffi;
pub mod gl;
mod randomizers;
pub mod render;
pub mod sim;
pub mod state;
pub mod tolerance;
pub mod variants;
mod xml_edit;

use dac_core::env::{Env, EnvError};

pub use dmc::{DmcEnv, EPISODE_STEPS, ObsKey, PaperSet, TaskInfo, TaskRng};
pub use sim::{Sim, SimError};
pub use state::{ModelEdit, ModelField, ModelValues, PhysicsState};
pub use variants::{RewardVariant, TaskSpec, Variant};

use domains::*;

/// Every task this crate provides, with its sizes (alphabetical by DMC name).
pub const TASKS: &[TaskInfo] = &[
    acrobot::SWINGUP,
    ball_in_cup::CATCH,
    cartpole::BALANCE,
    cartpole::BALANCE_SPARSE,
    cartpole::SWINGUP,
    cartpole::SWINGUP_SPARSE,
    cheetah::RUN,
    dog::RUN,
    dog::STAND,
    dog::TROT,
    dog::WALK,
    finger::SPIN,
    finger::TURN_EASY,
    finger::TURN_HARD,
    fish::SWIM,
    hopper::HOP,
    hopper::STAND,
    humanoid::RUN,
    humanoid::STAND,
    humanoid::WALK,
    pendulum::SWINGUP,
    quadruped::RUN,
    quadruped::WALK,
    reacher::EASY,
    reacher::HARD,
    swimmer::SWIMMER6,
    walker::RUN,
    walker::STAND,
    walker::WALK,
];

/// Other names a task is known by: `(alias, DMC name)`. DreamerV3 calls
/// ball_in_cup-catch `cup_catch`.
pub const ALIASES: &[(&str, &str)] = &[("cup-catch", "ball_in_cup-catch")];

/// Names of every task, in [`TASKS`] order.
pub fn task_names() -> Vec<&'static str> {
    TASKS.iter().map(|t| t.name).collect()
}

/// The tasks of one of the paper's benchmark sets, in [`TASKS`] order.
pub fn tasks_in(set: PaperSet) -> Vec<&'static str> {
    TASKS
        .iter()
        .filter(|t| t.sets.contains(&set))
        .map(|t| t.name)
        .collect()
}

/// A base task name (no variant) or alias to its canonical DMC name.
fn resolve(name: &str) -> Result<&'static str, EnvError> {
    if let Some(t) = TASKS.iter().find(|t| t.name == name) {
        return Ok(t.name);
    }
    ALIASES
        .iter()
        .find(|(alias, _)| *alias == name)
        .map(|&(_, canonical)| canonical)
        .ok_or_else(|| unknown(name))
}

/// Parses a task name: DMC name or alias, optionally with a variant
/// (`cheetah-run@reward_scale=10,reward_noise=0.5`). Errors name the bad
/// part and list the allowed tasks or keys.
pub fn parse_task(name: &str) -> Result<TaskSpec, EnvError> {
    variants::parse(name, resolve)
}

/// The static facts of a task, by name (DMC name or alias, with or without
/// a variant: a variant changes no size).
pub fn task_info(name: &str) -> Result<&'static TaskInfo, EnvError> {
    let base = parse_task(name)?.base;
    TASKS
        .iter()
        .find(|t| t.name == base)
        .ok_or_else(|| unknown(name))
}

fn unknown(name: &str) -> EnvError {
    let aliases: Vec<String> = ALIASES
        .iter()
        .map(|(a, c)| format!("{a} (= {c})"))
        .collect();
    EnvError::Other(format!(
        "unknown DMC task {name:?}; allowed: {}, {}",
        task_names().join(", "),
        aliases.join(", ")
    ))
}

/// Builds a task by DMC name or alias as a concrete [`DmcEnv`] (gives access
/// to the state API and the simulation). `seed` seeds its initial-state
/// generator. Variants (`@...`) need [`make`], which wraps the task.
pub fn make_dmc(name: &str, seed: u64) -> Result<DmcEnv, EnvError> {
    let spec = parse_task(name)?;
    if !spec.variant.is_identity() {
        return Err(EnvError::Other(format!(
            "task {name:?}: make_dmc builds base tasks only; use dac_env::make for variants"
        )));
    }
    let name = spec.base;
    let info = *task_info(name)?;
    use finger::Goal as F;
    let (sim, task): (Sim, Box<dyn dmc::Task>) = match name {
        "acrobot-swingup" => boxed(acrobot::Acrobot::load()?),
        "ball_in_cup-catch" => boxed(ball_in_cup::BallInCup::load()?),
        "cartpole-balance" => boxed(cartpole::Cartpole::load(false, false)?),
        "cartpole-balance_sparse" => boxed(cartpole::Cartpole::load(false, true)?),
        "cartpole-swingup" => boxed(cartpole::Cartpole::load(true, false)?),
        "cartpole-swingup_sparse" => boxed(cartpole::Cartpole::load(true, true)?),
        "cheetah-run" => boxed(cheetah::Cheetah::load()?),
        "dog-stand" => boxed(dog::Dog::load(dog::Goal::Stand)?),
        "dog-walk" => boxed(dog::Dog::load(dog::Goal::Walk)?),
        "dog-trot" => boxed(dog::Dog::load(dog::Goal::Trot)?),
        "dog-run" => boxed(dog::Dog::load(dog::Goal::Run)?),
        "finger-spin" => boxed(finger::Finger::load(F::Spin)?),
        "finger-turn_easy" => boxed(finger::Finger::load(F::Turn(finger::EASY_RADIUS))?),
        "finger-turn_hard" => boxed(finger::Finger::load(F::Turn(finger::HARD_RADIUS))?),
        "fish-swim" => boxed(fish::Fish::load()?),
        "hopper-hop" => boxed(hopper::Hopper::load(hopper::Goal::Hop)?),
        "hopper-stand" => boxed(hopper::Hopper::load(hopper::Goal::Stand)?),
        "humanoid-stand" => boxed(humanoid::Humanoid::load(humanoid::Goal::Stand)?),
        "humanoid-walk" => boxed(humanoid::Humanoid::load(humanoid::Goal::Walk)?),
        "humanoid-run" => boxed(humanoid::Humanoid::load(humanoid::Goal::Run)?),
        "pendulum-swingup" => boxed(pendulum::Pendulum::load()?),
        "quadruped-run" => boxed(quadruped::Quadruped::load(quadruped::Goal::Run)?),
        "quadruped-walk" => boxed(quadruped::Quadruped::load(quadruped::Goal::Walk)?),
        "reacher-easy" => boxed(reacher::Reacher::load(reacher::EASY_SIZE)?),
        "reacher-hard" => boxed(reacher::Reacher::load(reacher::HARD_SIZE)?),
        "swimmer-swimmer6" => boxed(swimmer::Swimmer::load()?),
        "walker-stand" => boxed(walker::Walker::load(0.0)?),
        "walker-walk" => boxed(walker::Walker::load(1.0)?),
        "walker-run" => boxed(walker::Walker::load(8.0)?),
        _ => return Err(unknown(name)),
    };
    DmcEnv::new(info, sim, task, seed)
}

fn boxed<T: dmc::Task + 'static>((sim, task): (Sim, T)) -> (Sim, Box<dyn dmc::Task>) {
    (sim, Box::new(task))
}

/// Builds a task by name (e.g. `"cheetah-run"`, `"cup-catch"`,
/// `"cheetah-run@reward_scale=10"`); unknown names or variant keys give an
/// error listing the allowed ones. `seed` seeds its initial-state generator
/// (and a variant's noise stream); call [`Env::reset`] before stepping.
pub fn make(name: &str, seed: u64) -> Result<Box<dyn Env + Send>, EnvError> {
    let spec = parse_task(name)?;
    let env = make_dmc(spec.base, seed)?;
    if spec.variant.is_identity() {
        Ok(Box::new(env))
    } else {
        Ok(Box::new(RewardVariant::new(env, spec.variant, seed)))
    }
}
