//! The library behind the `dac` command: run configs ([`config`]),
//! presets of the paper's settings ([`presets`]), run
//! directories with logs, checkpoints and resumption ([`run`],
//! [`checkpoint`]) and their one-writer lock ([`lock`]), sweeps over algorithms x tasks x seeds ([`sweep`]),
//! sweep files of any axes, run locally or as Slurm job arrays
//! ([`sweepfile`], [`slurm`]), stopping on a scheduler's signal ([`stop`]),
//! RLiable statistics over run directories ([`aggregate`]), PNG plots
//! ([`plot`]) and episode videos ([`render`]). `docs/cli.md` describes the commands.
#![warn(missing_docs)]

pub mod aggregate;
pub mod checkpoint;
pub mod config;
pub mod dynamics;
pub mod lock;
pub mod plot;
pub mod presets;
pub mod render;
pub mod run;
pub mod slurm;
pub mod stop;
pub mod sweep;
pub mod sweepfile;
