//! Cells by index (`--index`, `--only`, `dac sweep status`) and the state
//! of a cell's run directory.

use std::path::Path;

use anyhow::{Result, anyhow};

use crate::run::run_dir::RunDir;

/// Parses a list of cell indices: `I`, `A..B` (B excluded), `A-B` (B
/// included, as Slurm writes them) and comma lists of these.
pub(crate) fn parse_indices(s: &str, n: usize) -> Result<Vec<usize>> {
    let bad = |part: &str| {
        anyhow!(
            "invalid cell index {part:?} in {s:?}; allowed: I, A..B, A-B or a comma list of \
             these, within 0..{n}"
        )
    };
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        let num = |x: &str| x.trim().parse::<usize>().map_err(|_| bad(part));
        let range = if let Some((a, b)) = part.split_once("..") {
            num(a)?..num(b)?
        } else if let Some((a, b)) = part.split_once('-') {
            num(a)?..num(b)? + 1
        } else {
            let i = num(part)?;
            i..i + 1
        };
        if range.is_empty() || range.end > n {
            return Err(bad(part));
        }
        out.extend(range);
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Writes indices compactly, Slurm's way: `0-3,7,9-10`.
pub(crate) fn format_indices(ix: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ix.len() {
        let mut j = i;
        while j + 1 < ix.len() && ix[j + 1] == ix[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            ix[i].to_string()
        } else {
            format!("{}-{}", ix[i], ix[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Where a cell stands, read from its run directory alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum CellState {
    /// `summary.json` says complete.
    Complete,
    /// A live process holds its lock.
    Running,
    /// Started (a `config.toml`), not complete, not running: resumes from
    /// its checkpoint when run again.
    Interrupted,
    /// Not started.
    Missing,
}

impl CellState {
    /// Its name in `dac sweep status`.
    pub(crate) fn name(self) -> &'static str {
        match self {
            CellState::Complete => "complete",
            CellState::Running => "running",
            CellState::Interrupted => "interrupted",
            CellState::Missing => "missing",
        }
    }
}

/// The state of the cell in `dir`.
pub(crate) fn cell_state(dir: &Path) -> CellState {
    let rd = RunDir::new(dir);
    if rd.is_complete() {
        CellState::Complete
    } else if crate::run::lock::is_held(dir) {
        CellState::Running
    } else if rd.config().exists() {
        CellState::Interrupted
    } else {
        CellState::Missing
    }
}
