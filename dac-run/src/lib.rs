//! dac-run: the run machinery of dac-rs as a library, for the built-in
//! algorithms and tasks and for any environment (or algorithm) a user
//! registers.
//!
//! - [`registry`]: every algorithm and environment a run can name
//!   ([`Registry`]); [`algorithms`], the built-in algorithms, one file each
//!   ([`algorithm`]: what an entry provides); [`preset`]: named settings.
//! - [`config`]: run configs, resolved from defaults, a preset, a TOML file
//!   and overrides, and checked.
//! - [`build`]: the environments, the agent and the trainer of a config.
//! - A run directory ([`run_dir`]) trained ([`training`]),
//!   logged ([`logger`]), checkpointed atomically ([`checkpoint`]) under a
//!   one-writer lock ([`lock`]), resumed exactly ([`resume`]), stopped on a
//!   scheduler's signal ([`stop`]); saved agents evaluated ([`evaluate`]) and
//!   rendered ([`render`]).
//! - Grids: sweeps over arms x tasks x seeds ([`sweep`]), sweep files of any
//!   axes run locally or as Slurm job arrays ([`sweepfile`], [`slurm`]).
//! - Results: RLiable statistics ([`aggregate`]), training dynamics
//!   ([`dynamics`]), PNG plots ([`plot`]).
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

pub mod aggregate;
pub mod algorithm;
pub mod algorithms;
pub mod backend;
pub mod build;
pub mod checkpoint;
pub mod cli;
pub mod config;
pub mod dynamics;
pub mod evaluate;
pub mod lock;
pub mod logger;
pub mod output;
pub mod plot;
pub mod preset;
pub mod registry;
pub mod render;
pub mod resume;
pub mod run_dir;
pub mod slurm;
pub mod stop;
pub mod sweep;
pub mod sweepfile;
pub mod threads;
pub mod training;

pub use algorithm::{Algo, Algorithm, Entry};
pub use config::RunConfig;
pub use logger::Console;
pub use registry::Registry;
pub use run_dir::{RunDir, Summary};
