//! `dac sweep plan|run|slurm|status FILE` and `dac aggregate FILE`: the
//! commands of a sweep file ([`crate::sweep::sweepfile`]).

use std::collections::BTreeMap;
use std::path::Path;

use crate::analysis::aggregate::{self, Excluded, Found};
use crate::run::run_dir::RunDir;
use crate::sweep;
use crate::sweep::slurm;
use crate::sweep::sweepfile::{
    self, ARM, CellState, PlanCell, SweepFile, cell_state, format_indices, parse_indices,
};
use anyhow::{Result, anyhow, bail};

use super::{SweepFileArgs, SweepFileCmd, SweepRunArgs, SweepSlurmArgs, report_outcomes};

/// Runs one subcommand.
pub fn run(c: SweepFileCmd) -> Result<()> {
    match c {
        SweepFileCmd::Plan(a) => plan(&a),
        SweepFileCmd::Run(a) => run_cells(&a),
        SweepFileCmd::Slurm(a) => slurm_cmd(&a),
        SweepFileCmd::Status(a) => status(&a),
    }
}

fn load(a: &SweepFileArgs) -> Result<(SweepFile, Vec<PlanCell>)> {
    let s = SweepFile::read(&a.file, a.out.as_deref())?;
    let cells = s.cells()?;
    Ok((s, cells))
}

fn shape(s: &SweepFile) -> String {
    s.axes()
        .iter()
        .map(|(k, v)| format!("{} {k}", v.len()))
        .collect::<Vec<_>>()
        .join(" x ")
}

fn plan(a: &SweepFileArgs) -> Result<()> {
    let (s, cells) = load(a)?;
    outln!(
        "{} cells ({}) into {}",
        cells.len(),
        shape(&s),
        s.out.display()
    );
    let axes = s.axes();
    let widths: Vec<usize> = axes
        .iter()
        .map(|(k, v)| v.iter().map(String::len).max().unwrap_or(0).max(k.len()))
        .collect();
    let mut table = format!("{:>5}", "index");
    for ((k, _), w) in axes.iter().zip(&widths) {
        table += &format!("  {k:<w$}");
    }
    table += "  run directory\n";
    for c in &cells {
        table += &format!("{:>5}", c.index);
        for ((_, v), w) in c.coords.iter().zip(&widths) {
            table += &format!("  {v:<w$}");
        }
        table += &format!("  {}\n", c.cell.dir.display());
    }
    // A long table is often piped into `head` or `grep -m`: a closed pipe
    // ends the listing, it is not an error (crate::output).
    crate::output::text(&table);
    Ok(())
}

/// `i/n` of `--shard`.
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || anyhow!("invalid --shard {s:?}; allowed: i/n with 0 <= i < n, e.g. 0/4");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

fn run_cells(a: &SweepRunArgs) -> Result<()> {
    let (s, cells) = load(&a.sweep)?;
    if let Some(want) = &a.plan {
        let have = s.plan_key(&cells);
        if *want != have {
            bail!(
                "{} no longer has the plan {want} this command was written for (it has {have}): \
                 the sweep file or its `out` changed, so cell indices may name other cells; \
                 write the Slurm script again with `dac sweep slurm`",
                s.path.display()
            );
        }
    }
    if a.threads == Some(0) {
        bail!("invalid --threads 0; allowed: an integer >= 1");
    }
    let picked: Vec<usize> = match (&a.index, &a.shard) {
        (Some(ix), _) => parse_indices(ix, cells.len())?,
        (None, Some(sh)) => {
            let (i, n) = parse_shard(sh)?;
            (0..cells.len()).filter(|c| c % n == i).collect()
        }
        (None, None) => (0..cells.len()).collect(),
    };
    let run: Vec<sweep::Cell> = picked
        .iter()
        .map(|&i| {
            let mut c = cells[i].cell.clone();
            if let Some(t) = a.threads {
                c.config.threads = crate::config::Threads::Count(t);
            }
            c
        })
        .collect();
    outln!(
        "sweep {}: {} of {} cells ({}) on {} workers into {}",
        s.path.display(),
        run.len(),
        cells.len(),
        format_indices(&picked),
        a.workers,
        s.out.display()
    );
    let outcomes = sweep::run(&run, a.workers, false)?;
    report_outcomes(&outcomes)
}

fn slurm_cmd(a: &SweepSlurmArgs) -> Result<()> {
    let (s, cells) = load(&a.sweep)?;
    let workdir = std::env::current_dir()?;
    let only = a
        .only
        .as_deref()
        .map(|o| parse_indices(o, cells.len()))
        .transpose()?;
    let dac = std::env::current_exe()?;
    let opts = slurm::Options {
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus_per_task: a.cpus_per_task,
        mem: a.mem.clone(),
        max_concurrent: a.max_concurrent,
        cells_per_task: a.cells_per_task,
        account: a.account.clone(),
        extra: a.extra.clone(),
        only,
        max_array_size: a.max_array_size,
        dac,
        workdir,
    };
    let text = slurm::script(&s, &cells, &opts)?;
    let path = a
        .script
        .clone()
        .unwrap_or_else(|| s.out.join("slurm").join("sweep.sbatch"));
    // sbatch opens --output before the script runs: its folder must exist.
    std::fs::create_dir_all(s.out.join("slurm"))?;
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d)?;
    }
    crate::run::checkpoint::write_atomic(&path, text.as_bytes())?;
    let tasks = slurm::task_ids(cells.len(), a.cells_per_task, opts.only.as_deref());
    outln!(
        "wrote {} ({} cells, {} array tasks of {} cells, {} CPUs each)",
        path.display(),
        cells.len(),
        tasks.len(),
        a.cells_per_task,
        a.cpus_per_task
    );
    if a.submit {
        let id = slurm::submit(&path)?;
        outln!(
            "submitted job array {id}; follow it with `squeue -j {id}` or `dac sweep status {}`",
            s.path.display()
        );
    } else {
        outln!("submit it with `sbatch {}`", path.display());
    }
    Ok(())
}

fn status(a: &SweepFileArgs) -> Result<()> {
    let (s, cells) = load(a)?;
    let mut by: BTreeMap<CellState, Vec<usize>> = BTreeMap::new();
    for c in &cells {
        by.entry(cell_state(&c.cell.dir)).or_default().push(c.index);
    }
    outln!(
        "{} cells ({}) in {}",
        cells.len(),
        shape(&s),
        s.out.display()
    );
    for st in [
        CellState::Complete,
        CellState::Running,
        CellState::Interrupted,
        CellState::Missing,
    ] {
        let ix = by.get(&st).cloned().unwrap_or_default();
        let list = if ix.is_empty() {
            String::new()
        } else {
            format!(": {}", format_indices(&ix))
        };
        outln!("{:<12} {:>6}{list}", st.name(), ix.len());
    }
    let mut redo: Vec<usize> = [CellState::Interrupted, CellState::Missing]
        .iter()
        .flat_map(|st| by.get(st).cloned().unwrap_or_default())
        .collect();
    redo.sort_unstable();
    if redo.is_empty() {
        outln!("nothing to resubmit");
    } else {
        let ix = format_indices(&redo);
        let out = a
            .out
            .as_ref()
            .map_or(String::new(), |o| format!(" --out {}", o.display()));
        outln!("resubmit: {ix}");
        outln!(
            "  (`dac sweep slurm {}{out} --only {ix} --submit`, or `dac sweep run {}{out} --index {ix}`)",
            s.path.display(),
            s.path.display()
        );
    }
    Ok(())
}

/// The runs of a sweep file's cells for `dac aggregate FILE`: each run's
/// group (its `algo` column) is its values on the `by` axes; a cell that is
/// not aggregated is listed as excluded, with its index. Returns them and
/// the default output folder, `{out}/aggregate`.
pub fn find_cells(
    file: &Path,
    runs: Option<&Path>,
    by: &[String],
    include_incomplete: bool,
) -> Result<(Found, std::path::PathBuf)> {
    let s = SweepFile::read(file, runs)?;
    let cells = s.cells()?;
    let axes: Vec<String> = s.axes().into_iter().map(|(k, _)| k).collect();
    let by: Vec<String> = if by.is_empty() {
        axes.iter()
            .filter(|k| *k != sweepfile::TASK && *k != sweepfile::SEED)
            .cloned()
            .collect()
    } else {
        by.iter()
            .map(|k| {
                if k == "algo" || k == "preset" {
                    ARM.to_string()
                } else {
                    k.clone()
                }
            })
            .collect()
    };
    for k in &by {
        if !axes.contains(k) {
            bail!(
                "invalid --by {k:?}; allowed: the axes of {}: {}",
                file.display(),
                axes.join(", ")
            );
        }
    }
    let mut found = Found::default();
    let mut missing = Vec::new();
    for c in &cells {
        let rd = RunDir::new(&c.cell.dir);
        let got = if rd.config().exists() {
            aggregate::read_run(&rd, include_incomplete)
        } else {
            Err("missing (never started)".to_string())
        };
        match got {
            Ok(mut r) => {
                r.algo = c
                    .coords
                    .iter()
                    .filter(|(k, _)| by.contains(k))
                    .map(|(k, v)| {
                        if k == ARM {
                            v.clone()
                        } else {
                            format!("{k}={v}")
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(",");
                if r.algo.is_empty() {
                    r.algo = "all".into();
                }
                found.runs.push(r);
            }
            Err(reason) => {
                missing.push(c.index);
                found.excluded.push(Excluded {
                    dir: c.cell.dir.clone(),
                    reason: format!("cell {}: {reason}", c.index),
                });
            }
        }
    }
    if !missing.is_empty() {
        outln!(
            "{} of {} cells not aggregated, by index: {} (see `dac sweep status {}`)",
            missing.len(),
            cells.len(),
            format_indices(&missing),
            file.display()
        );
    }
    found
        .runs
        .sort_by(|a, b| (&a.algo, &a.task, a.seed).cmp(&(&b.algo, &b.task, b.seed)));
    Ok((found, s.out.join("aggregate")))
}
