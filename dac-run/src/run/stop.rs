//! Stopping a run on request: preemption on a cluster.
//!
//! A scheduler that preempts a job (Slurm's `--signal=B:USR1@120`, its
//! `scontrol requeue`, a node drain) sends SIGUSR1 or SIGTERM and kills the
//! job a while later. [`install`] turns either signal into a flag; a
//! training loop asks [`requested`] between agent steps (the only safe
//! point: no update is half applied there), writes its checkpoint
//! atomically and returns [`Interrupted`]. The `dac` binary then exits with
//! [`EXIT_REQUEUE`], which the sbatch script of `dac sweep slurm` turns into
//! a requeue; the requeued job resumes from the checkpoint and ends bit for
//! bit as an uninterrupted run would.
//!
//! The flag lives here, in the CLI, not in dac-core: the trainer's loop is
//! the CLI's (`Trainer::advance` is one step), so dac-core knows nothing
//! of signals.

use std::sync::Arc;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

/// The exit status of a `dac` command stopped by SIGTERM or SIGUSR1 after
/// writing its checkpoint: 75 (`EX_TEMPFAIL` of sysexits.h, "try again
/// later"). Any other nonzero status is a failure that a requeue would
/// only repeat.
pub const EXIT_REQUEUE: u8 = 75;

fn flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false)))
}

/// Makes SIGTERM and SIGUSR1 request a stop instead of ending the process.
/// Idempotent. A second signal is not needed and not fatal: the run stops
/// at its next safe point either way (a scheduler that will not wait sends
/// SIGKILL, and the last checkpoint on disk still stands).
pub fn install() -> std::io::Result<()> {
    static DONE: OnceLock<()> = OnceLock::new();
    if DONE.get().is_some() {
        return Ok(());
    }
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGUSR1] {
        signal_hook::flag::register(sig, Arc::clone(flag()))?;
    }
    let _ = DONE.set(());
    Ok(())
}

/// Whether a stop was requested (by a signal, or [`request`]).
pub fn requested() -> bool {
    flag().load(Ordering::Relaxed)
}

/// Requests a stop, as the signals do.
pub fn request() {
    flag().store(true, Ordering::Relaxed);
}

/// The error of a run stopped on request after its checkpoint was written:
/// resume it (`dac resume`, or the same `dac sweep run` again).
#[derive(Debug)]
pub struct Interrupted {
    /// The agent step the checkpoint holds (`None`: several runs, each
    /// checkpointed where it was).
    pub step: Option<u64>,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.step {
            Some(s) => write!(
                f,
                "stopped by a signal at step {s} after writing the checkpoint; resume to continue"
            ),
            None => write!(
                f,
                "stopped by a signal; every started run wrote its checkpoint; run again to continue"
            ),
        }
    }
}

impl std::error::Error for Interrupted {}

/// Whether `e` (or one of its causes) is an [`Interrupted`].
pub fn is_interrupted(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.is::<Interrupted>())
}
