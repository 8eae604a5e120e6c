//! Grids of runs: arms x tasks x seeds run by a pool of workers (this
//! module's items), sweep files of any axes ([`sweepfile`]) run locally or
//! as Slurm job arrays ([`slurm`]).

mod grid;
pub mod slurm;
pub mod sweepfile;

pub use grid::*;
