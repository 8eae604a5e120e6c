//! The tally a sweep prints when its cells are done, for both sweep
//! commands (the flag grid, `sweep.rs`, and a sweep file's `run`,
//! `sweepfile_cmd.rs`).

use anyhow::{Result, bail};

use crate::run::stop;
use crate::sweep::Outcome;

/// Prints the tally of a sweep and fails if any cell failed (or, with
/// the requeue status, was stopped by a signal). A cell running elsewhere
/// (locked by another live process) is not a failure of this worker.
pub(super) fn report_outcomes(outcomes: &[Outcome]) -> Result<()> {
    let count = |f: fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    let failed = count(|o| matches!(o, Outcome::Failed(_)));
    let skipped = count(|o| matches!(o, Outcome::Skipped));
    let stopped = count(|o| matches!(o, Outcome::Interrupted));
    let elsewhere = count(|o| matches!(o, Outcome::RunningElsewhere));
    let trained = outcomes.len() - skipped - failed - stopped - elsewhere;
    let busy = if elsewhere > 0 {
        format!(", {elsewhere} running elsewhere (locked by another dac process)")
    } else {
        String::new()
    };
    if stopped > 0 {
        outln!(
            "sweep stopped by a signal: {trained} trained, {skipped} skipped (complete), {failed} failed{busy}, \
             {stopped} stopped (run the same command again to resume them)"
        );
    } else {
        outln!(
            "sweep finished: {trained} trained, {skipped} skipped (complete), {failed} failed{busy}"
        );
    }
    if failed > 0 {
        bail!("{failed} runs failed");
    }
    interrupted_error(outcomes)
}

/// An [`stop::Interrupted`] error when any cell was stopped by a signal,
/// so that the process exits with [`stop::EXIT_REQUEUE`].
fn interrupted_error(outcomes: &[Outcome]) -> Result<()> {
    let n = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Interrupted))
        .count();
    if n > 0 {
        return Err(anyhow::Error::new(stop::Interrupted { step: None })
            .context(format!("{n} cells stopped by a signal")));
    }
    Ok(())
}
