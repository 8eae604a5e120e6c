//! `dac aggregate` (RLiable statistics over runs) and `dac plot`.

use std::path::PathBuf;

use super::sweepfile_cmd;
use crate::analysis::aggregate::{self, Found, Point};
use crate::analysis::plot;
use crate::analysis::stats::Bootstrap;
use anyhow::{Result, bail};
use clap::Args;

#[derive(Args)]
pub(super) struct AggregateArgs {
    /// Root directory of the runs (searched recursively), or a sweep file
    /// (its cells, grouped by --by; missing cells reported by index).
    root: PathBuf,
    /// With a sweep file: the axes whose values name a group (comma list of
    /// `arm`, `task`, `seed` or config keys such as `dac.target_kl`;
    /// default: the arm and every config axis).
    #[arg(long, value_delimiter = ',')]
    by: Vec<String>,
    /// With a sweep file: the root of its run directories, instead of its `out`.
    #[arg(long)]
    runs: Option<PathBuf>,
    /// Output folder (default: {root}/aggregate).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Returns are divided by this to give normalised scores (DMC: 1000).
    #[arg(long, default_value_t = 1000.0, allow_hyphen_values = true)]
    normalizer: f64,
    /// Bootstrap resamples of the scores (RLiable's default 50000).
    #[arg(long, default_value_t = 50_000)]
    resamples: usize,
    /// Bootstrap resamples at each point of the curves.
    #[arg(long, default_value_t = 2000)]
    curve_resamples: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where each run's score is read: the best average step (the DAC
    /// paper's protocol) or the last evaluation.
    #[arg(long, value_enum, default_value = "max-average")]
    point: Point,
    /// Include runs that have not finished.
    #[arg(long)]
    include_incomplete: bool,
    /// Put the curves and scores against environment steps (agent steps x
    /// each run's action repeat), to compare runs of different action repeat.
    #[arg(long)]
    env_steps: bool,
    /// Fail (and write nothing) when any run directory is excluded.
    #[arg(long)]
    strict: bool,
    /// Also draw the plots into the output folder.
    #[arg(long)]
    plot: bool,
    /// `LABEL=DIR`: also aggregate every run under DIR, each of its arms
    /// renamed `<arm> (LABEL)`, beside the root's runs: the authors' code's
    /// runs (scripts/official/to_runs.py) next to this project's, in one
    /// table and one figure per task. Repeatable.
    #[arg(long, value_name = "LABEL=DIR")]
    beside: Vec<String>,
}

#[derive(Args)]
pub(super) struct PlotArgs {
    /// Folder written by `dac aggregate` (or a sweep root holding `aggregate/`).
    dir: PathBuf,
    /// Output folder of the PNGs (default: the aggregate folder).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw DAC's training dynamics instead (the paper's Figure 3: beta_ub,
    /// tau, KL / |A| against its target, Q_sigma / Q_mu) from the
    /// metrics.jsonl of every run under DIR (a run or a sweep root), averaged
    /// over seeds: writes dynamics.png and dynamics.csv (default into DIR).
    #[arg(long)]
    dynamics: bool,
}

/// `dac aggregate`.
pub(super) fn aggregate_cmd(a: AggregateArgs) -> Result<()> {
    let options = aggregate::Options {
        normalizer: a.normalizer,
        bootstrap: Bootstrap {
            resamples: a.resamples,
            confidence: 0.95,
            seed: a.seed,
        },
        curve_resamples: a.curve_resamples,
        point: a.point,
        include_incomplete: a.include_incomplete,
        env_steps: a.env_steps,
    };
    options.check()?;
    let (mut found, default_out) = find(&a)?;
    for b in &a.beside {
        let (label, dir) = parse_beside(b)?;
        found.add_beside(aggregate::find_runs(&dir, a.include_incomplete)?, &label)?;
    }
    list_found(&found, a.strict)?;
    let report = aggregate::aggregate(&found.runs, &options)?;
    for n in &report.notes {
        outln!("note: {n}");
    }
    outln!("scores read at {}", options.point.describe());
    let out = a.out.unwrap_or(default_out);
    aggregate::write(&report, &out)?;
    print_report(&report);
    outln!("wrote {}", out.display());
    if a.plot {
        for p in plot::all(&out, &out)? {
            outln!("wrote {}", p.display());
        }
    }
    Ok(())
}

/// The runs `dac aggregate` reads (a sweep file's cells, or every run
/// under a folder) and its default output folder.
fn find(a: &AggregateArgs) -> Result<(Found, PathBuf)> {
    if a.root.is_file() {
        sweepfile_cmd::find_cells(&a.root, a.runs.as_deref(), &a.by, a.include_incomplete)
    } else {
        if !a.by.is_empty() || a.runs.is_some() {
            bail!(
                "--by and --runs need a sweep file as the root; {} is a folder",
                a.root.display()
            );
        }
        Ok((
            aggregate::find_runs(&a.root, a.include_incomplete)?,
            a.root.join("aggregate"),
        ))
    }
}

/// `LABEL=DIR` of `--beside`, refused with the allowed form when either
/// side is empty.
fn parse_beside(s: &str) -> Result<(String, PathBuf)> {
    match s.split_once('=') {
        Some((label, dir)) if !label.trim().is_empty() && !dir.is_empty() => {
            Ok((label.trim().to_string(), PathBuf::from(dir)))
        }
        _ => bail!(
            "--beside {s:?}: expected LABEL=DIR (a non-empty label, then a folder of runs), \
             e.g. --beside official=runs-official"
        ),
    }
}

/// Lists the excluded run directories (an error under `--strict`) and
/// the count of runs aggregated per group.
fn list_found(found: &Found, strict: bool) -> Result<()> {
    if !found.excluded.is_empty() {
        outln!("excluded {} run directories:", found.excluded.len());
        for x in &found.excluded {
            outln!("  {}: {}", x.dir.display(), x.reason);
        }
        if strict {
            bail!(
                "{} run directories excluded (listed above); --strict aggregates all or nothing",
                found.excluded.len()
            );
        }
    }
    let counts = found.counts();
    outln!(
        "aggregating {} runs: {}",
        found.runs.len(),
        counts
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// The aggregate table and each algorithm's max average performance.
fn print_report(report: &aggregate::Report) {
    outln!(
        "{:<6} {:<16} {:>9} {:>20}",
        "algo",
        "metric",
        "value",
        "95% CI"
    );
    for r in &report.aggregate {
        outln!(
            "{:<6} {:<16} {:>9.4} {:>20}",
            r.algo,
            r.metric,
            r.value,
            format!("[{:.4}, {:.4}]", r.ci_low, r.ci_high)
        );
    }
    for (algo, s) in &report.algos {
        if let Some(m) = &s.max_average {
            outln!(
                "{algo}: max average performance {:.4} at step {} ({} runs, {} tasks; scores read at step {})",
                m.score,
                m.step,
                s.runs,
                s.tasks.len(),
                s.score_step
            );
        }
    }
}

/// `dac plot`.
pub(super) fn plot_cmd(a: PlotArgs) -> Result<()> {
    if a.dynamics {
        let out = a.out.unwrap_or_else(|| a.dir.clone());
        let d = crate::analysis::dynamics::collect(&a.dir)?;
        std::fs::create_dir_all(&out)?;
        crate::analysis::dynamics::write_csv(&d, &out.join("dynamics.csv"))?;
        crate::analysis::plot::dynamics_png(&d, &out.join("dynamics.png"))?;
        outln!(
            "wrote {} and {}",
            out.join("dynamics.png").display(),
            out.join("dynamics.csv").display()
        );
        return Ok(());
    }
    let dir = if a.dir.join("curves.csv").exists() {
        a.dir.clone()
    } else {
        a.dir.join("aggregate")
    };
    let out = a.out.unwrap_or_else(|| dir.clone());
    for p in plot::all(&dir, &out)? {
        outln!("wrote {}", p.display());
    }
    Ok(())
}
