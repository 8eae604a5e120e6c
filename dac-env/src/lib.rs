//! DeepMind Control Suite tasks on MuJoCo 2.2.2, through our own FFI.
//!
//! Ten tasks of dm_control 1.0.9's suite, reproduced from its code and model
//! files (see `docs/environments.md`): observation keys flattened in
//! dm_control's order, the same rewards, initial-state distributions and
//! stepping sequence (`mj_step2`, `mj_step` × (n−1), `mj_step1`), 1000 control
//! steps per episode ending with `truncated = true`.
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
pub mod randomizers;
pub mod sim;
pub mod tolerance;
mod xml_edit;

use dac_core::env::{Env, EnvError};

pub use dmc::{DmcEnv, EPISODE_STEPS, TaskInfo, TaskRng};
pub use sim::{Sim, SimError};

use domains::*;

/// Every task this crate provides, with its sizes.
pub const TASKS: &[TaskInfo] = &[
    cartpole::SWINGUP_SPARSE,
    cheetah::RUN,
    fish::SWIM,
    humanoid::STAND,
    humanoid::WALK,
    humanoid::RUN,
    hopper::HOP,
    pendulum::SWINGUP,
    swimmer::SWIMMER6,
    quadruped::RUN,
];

/// Names of every task, in [`TASKS`] order.
pub fn task_names() -> Vec<&'static str> {
    TASKS.iter().map(|t| t.name).collect()
}

/// The static facts of a task, by DMC name (`domain-task`).
pub fn task_info(name: &str) -> Result<&'static TaskInfo, EnvError> {
    TASKS
        .iter()
        .find(|t| t.name == name)
        .ok_or_else(|| unknown(name))
}

fn unknown(name: &str) -> EnvError {
    EnvError::Other(format!(
        "unknown DMC task {name:?}; allowed: {}",
        task_names().join(", ")
    ))
}

/// Builds a task by DMC name as a concrete [`DmcEnv`] (gives access to the
/// simulation, e.g. for tests). `seed` seeds its initial-state generator.
pub fn make_dmc(name: &str, seed: u64) -> Result<DmcEnv, EnvError> {
    let info = *task_info(name)?;
    let (sim, task): (Sim, Box<dyn dmc::Task>) = match name {
        "cartpole-swingup_sparse" => boxed(cartpole::Cartpole::load()?),
        "cheetah-run" => boxed(cheetah::Cheetah::load()?),
        "fish-swim" => boxed(fish::Fish::load()?),
        "humanoid-stand" => boxed(humanoid::Humanoid::load(humanoid::Goal::Stand)?),
        "humanoid-walk" => boxed(humanoid::Humanoid::load(humanoid::Goal::Walk)?),
        "humanoid-run" => boxed(humanoid::Humanoid::load(humanoid::Goal::Run)?),
        "hopper-hop" => boxed(hopper::Hopper::load()?),
        "pendulum-swingup" => boxed(pendulum::Pendulum::load()?),
        "swimmer-swimmer6" => boxed(swimmer::Swimmer::load()?),
        "quadruped-run" => boxed(quadruped::Quadruped::load()?),
        _ => return Err(unknown(name)),
    };
    DmcEnv::new(info, sim, task, seed)
}

fn boxed<T: dmc::Task + 'static>((sim, task): (Sim, T)) -> (Sim, Box<dyn dmc::Task>) {
    (sim, Box::new(task))
}

/// Builds a task by DMC name (e.g. `"cheetah-run"`); unknown names give an
/// error listing the allowed ones. `seed` seeds its initial-state generator;
/// call [`Env::reset`] before stepping.
pub fn make(name: &str, seed: u64) -> Result<Box<dyn Env + Send>, EnvError> {
    Ok(Box::new(make_dmc(name, seed)?))
}
