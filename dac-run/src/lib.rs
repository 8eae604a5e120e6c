//! dac-run: the run machinery of dac-rs as a library, for the built-in
//! algorithms and tasks and for any environment (or algorithm) a user
//! registers.
//!
//! - [`registry`]: every algorithm and environment a run can name
//!   ([`Registry`]); [`registry::algorithms`], the built-in algorithms, one
//!   file each ([`registry::algorithm`]: what an entry provides);
//!   [`registry::preset`]: named settings. [`backend`]: the backends a run
//!   can choose.
//! - [`config`]: run configs, resolved from defaults, a preset, a TOML file
//!   and overrides, and checked.
//! - [`build`]: the environments, the agent and the trainer of a config.
//! - [`run`]: a run directory trained, logged, checkpointed atomically under
//!   a one-writer lock, resumed exactly, stopped on a scheduler's signal;
//!   saved agents evaluated, and their episodes drawn (`dac render`).
//! - [`sweep`]: sweeps over arms x tasks x seeds, sweep files of any axes
//!   run locally or as Slurm job arrays.
//! - [`analysis`]: RLiable statistics, training dynamics, PNG plots.
//! - [`cli`]: the `dac` command line over the installed registry.
//!
//! A user's own environment gets all of it from a binary of its own:
//!
//! ```no_run
//! # fn my_env(seed: u64) -> anyhow::Result<Box<dyn dac_core::Env + Send>> { unimplemented!() }
//! fn main() -> std::process::ExitCode {
//!     dac_run::Registry::builtin().env("my-task", my_env).main()
//! }
//! ```
//!
//! (`examples/custom_env.rs` trains, resumes and sweeps one.)
//! `docs/architecture.md` maps the modules; `docs/cli.md` the commands.
#![warn(missing_docs)]

/// `println!` that never panics: a line through [`output::line`].
macro_rules! outln {
    () => {
        $crate::output::line(format_args!(""))
    };
    ($($t:tt)*) => {
        $crate::output::line(format_args!($($t)*))
    };
}

pub mod analysis;
pub mod backend;
pub mod build;
pub mod cli;
pub mod config;
pub mod fnv;
pub mod output;
pub mod registry;
mod render;
pub mod run;
pub mod sweep;
pub mod threads;

pub use config::RunConfig;
pub use registry::Registry;
pub use registry::algorithm::{Algo, Algorithm, Entry};
pub use run::logger::Console;
pub use run::run_dir::{RunDir, Summary};
