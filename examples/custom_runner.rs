//! Your own environment with all of dac-rs's run machinery: register it in
//! the registry and hand the registry to the runner's `main`. The binary is
//! then the `dac` command line with one more task: run directories,
//! checkpoints and exact resume, the lock, sweeps and sweep files, Slurm
//! arrays, `aggregate` and `plot` all work on it.
//!
//! The task is the point mass of `examples/point_mass/mod.rs` (also
//! `examples/custom_env.rs`'s), which snapshots its state: checkpoints may
//! be taken mid-episode and a resumed run continues bit for bit.
//!
//! Run (any `dac` command works, with `point-mass` as a task):
//!
//! ```sh
//! cargo run --release --example custom_runner -- train --task point-mass --steps 3000 --initial-steps 500 --eval-every 1000 --hidden 64,64
//! cargo run --release --example custom_runner -- tasks
//! ```

use std::process::ExitCode;

mod point_mass;

use point_mass::PointMass;

fn main() -> ExitCode {
    dac_run::Registry::builtin()
        // Each run builds its environments here, with a seed of its own.
        .env("point-mass", |_seed| Ok(Box::new(PointMass::default())))
        .main()
}
