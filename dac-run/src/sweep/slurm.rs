//! `dac sweep slurm`: a sweep file as an sbatch job array.
//!
//! Array task `t` runs cells `t*M .. (t+1)*M` (M = `--cells-per-task`), one
//! after the other, each as `dac sweep run FILE --index I`, with the
//! backend's threads set to the task's `--cpus-per-task`. Each cell's log
//! goes to `slurm-<array job>_<task>.log` in its run directory.
//!
//! Preemption: the script asks for `--signal=B:USR1@120` (the batch shell
//! gets SIGUSR1 two minutes before the time limit) and `--requeue`. Its trap
//! forwards SIGUSR1 and SIGTERM (what `scontrol requeue`, `scancel` and
//! preemption send) to the running `dac`, which checkpoints at its next
//! safe point and exits with [`crate::run::stop::EXIT_REQUEUE`]. After SIGUSR1
//! the script then runs `scontrol requeue` on its own job; after SIGTERM it
//! does not, as the scheduler is already requeueing the job (preemption,
//! `scontrol requeue`) or ending it (`scancel`), and a second requeue
//! request, measured on Slurm 22.05, stops the requeued run a few seconds
//! after it starts. The requeued task runs the same cells again: complete
//! ones are skipped, the interrupted one resumes from its checkpoint.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::run::stop::EXIT_REQUEUE;
use crate::sweep::sweepfile::{PlanCell, SweepFile, format_indices};

/// The sbatch settings of [`script`].
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (Slurm's formats: `MM`, `HH:MM:SS`, `D-HH`, ...).
    pub time: Option<String>,
    /// `--cpus-per-task`, also the backend threads of each cell.
    pub cpus_per_task: usize,
    /// `--mem` (`4G`, `500M`).
    pub mem: Option<String>,
    /// The `%K` of `--array`: array tasks running at once.
    pub max_concurrent: Option<usize>,
    /// Cells run one after the other by each array task.
    pub cells_per_task: usize,
    /// `--account`.
    pub account: Option<String>,
    /// More `#SBATCH` lines, verbatim (`--qos=long`, `--constraint=avx2`).
    pub extra: Vec<String>,
    /// Cells to run (default all): the array holds the tasks covering them.
    pub only: Option<Vec<usize>>,
    /// The cluster's `MaxArraySize`: array task ids must be below it
    /// (Slurm's default 1001).
    pub max_array_size: usize,
    /// The `dac` binary the tasks run (absolute).
    pub dac: PathBuf,
    /// The working directory of the tasks (absolute).
    pub workdir: PathBuf,
}

/// Slurm's default `MaxArraySize` (array task ids 0 to 1000).
pub(crate) const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// Refuses a `--time` that is not one of Slurm's formats: `M`, `M:S`,
/// `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`, or `infinite` / `unlimited`.
fn check_time(t: &str) -> Result<()> {
    let num = |p: &str| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit());
    let ok = if t.eq_ignore_ascii_case("infinite") || t.eq_ignore_ascii_case("unlimited") {
        true
    } else if let Some((d, rest)) = t.split_once('-') {
        let parts: Vec<&str> = rest.split(':').collect();
        num(d) && parts.len() <= 3 && parts.iter().all(|p| num(p))
    } else {
        let parts: Vec<&str> = t.split(':').collect();
        parts.len() <= 3 && parts.iter().all(|p| num(p))
    };
    if !ok {
        bail!(
            "invalid --time {t:?}; allowed: Slurm's formats MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM, \
             D-HH:MM:SS (e.g. 12:00:00, 2-00:00) or infinite"
        );
    }
    Ok(())
}

/// Refuses a `--mem` that is not Slurm's: an integer with an optional unit
/// `K`, `M`, `G` or `T` (`0`: all of a node's memory).
fn check_mem(m: &str) -> Result<()> {
    let digits = m.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    let unit = m.len() - digits.len();
    if digits.is_empty() || unit > 1 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        bail!(
            "invalid --mem {m:?}; allowed: an integer with an optional unit K, M, G or T \
             (e.g. 4G, 500M; megabytes without one)"
        );
    }
    Ok(())
}

/// Quotes `s` for bash (single quotes).
fn q(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn abs(p: &Path, workdir: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        workdir.join(p)
    }
}

/// The array task ids covering `cells` (all of the sweep's when `None`).
pub(crate) fn task_ids(n: usize, per_task: usize, cells: Option<&[usize]>) -> Vec<usize> {
    let mut t: Vec<usize> = match cells {
        None => (0..n.div_ceil(per_task)).collect(),
        Some(c) => c.iter().map(|i| i / per_task).collect(),
    };
    t.dedup();
    t
}

/// The sbatch script of the sweep (`cells` = `sweep.cells()`).
pub fn script(sweep: &SweepFile, cells: &[PlanCell], o: &Options) -> Result<String> {
    check_options(o)?;
    let tasks = array_tasks(cells.len(), o)?;
    let out = abs(&sweep.out, &o.workdir);
    let file = abs(&sweep.path, &o.workdir);
    let name = sweep
        .path
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().to_string());
    let mut s = String::new();
    let w = &mut s;
    writeln!(w, "#!/bin/bash")?;
    writeln!(
        w,
        "# Written by `dac sweep slurm` for {}: {} cells, {} per array task.",
        sweep.path.display(),
        cells.len(),
        o.cells_per_task
    )?;
    writeln!(w, "# Submit with `sbatch` (or `dac sweep slurm --submit`).")?;
    writeln!(w, "#SBATCH --job-name=dac-{name}")?;
    let mut array = format_indices(&tasks);
    if let Some(k) = o.max_concurrent {
        array += &format!("%{k}");
    }
    writeln!(w, "#SBATCH --array={array}")?;
    writeln!(w, "#SBATCH --cpus-per-task={}", o.cpus_per_task)?;
    writeln!(w, "#SBATCH --ntasks=1")?;
    for (flag, v) in [
        ("time", &o.time),
        ("mem", &o.mem),
        ("partition", &o.partition),
        ("account", &o.account),
    ] {
        if let Some(v) = v {
            writeln!(w, "#SBATCH --{flag}={v}")?;
        }
    }
    writeln!(w, "#SBATCH --requeue")?;
    writeln!(w, "#SBATCH --signal=B:USR1@120")?;
    writeln!(w, "#SBATCH --open-mode=append")?;
    writeln!(w, "#SBATCH --chdir={}", o.workdir.display())?;
    writeln!(w, "#SBATCH --output={}/slurm/%A_%a.out", out.display())?;
    for e in &o.extra {
        let e = e.trim();
        let e = e.strip_prefix("#SBATCH").map_or(e, str::trim);
        writeln!(w, "#SBATCH {e}")?;
    }
    writeln!(w)?;
    writeln!(w, "DAC={}", q(&o.dac.to_string_lossy()))?;
    writeln!(w, "SWEEP={}", q(&file.to_string_lossy()))?;
    writeln!(w, "OUT={}", q(&out.to_string_lossy()))?;
    writeln!(w, "PLAN={}", sweep.plan_key(cells))?;
    writeln!(w, "PER_TASK={}", o.cells_per_task)?;
    writeln!(w, "REQUEUE={EXIT_REQUEUE}")?;
    writeln!(w, "# The run directory of each cell, by index.")?;
    writeln!(w, "DIRS=(")?;
    for c in cells {
        writeln!(
            w,
            "  {}",
            q(&abs(&c.cell.dir, &o.workdir).to_string_lossy())
        )?;
    }
    writeln!(w, ")")?;
    s.push_str(BODY);
    Ok(s)
}

/// Refuses options sbatch would refuse or misread.
fn check_options(o: &Options) -> Result<()> {
    if o.cpus_per_task == 0 {
        bail!("invalid --cpus-per-task 0; allowed: an integer >= 1");
    }
    if o.cells_per_task == 0 {
        bail!("invalid --cells-per-task 0; allowed: an integer >= 1");
    }
    if o.max_concurrent == Some(0) {
        bail!("invalid --max-concurrent 0; allowed: an integer >= 1");
    }
    for e in &o.extra {
        if e.contains('\n') {
            bail!("invalid --extra {e:?}: one sbatch option per --extra, on one line");
        }
    }
    if let Some(t) = &o.time {
        check_time(t)?;
    }
    if let Some(m) = &o.mem {
        check_mem(m)?;
    }
    if o.max_array_size == 0 {
        bail!("invalid --max-array-size 0; allowed: an integer >= 1 (Slurm's default 1001)");
    }
    Ok(())
}

/// The array task ids holding the `cells` cells (those of `--only`, if
/// given); an error if none, or if one passes the cluster's MaxArraySize.
fn array_tasks(cells: usize, o: &Options) -> Result<Vec<usize>> {
    let tasks = task_ids(cells, o.cells_per_task, o.only.as_deref());
    if tasks.is_empty() {
        bail!("no cells to submit");
    }
    let top = *tasks.last().expect("not empty");
    if top >= o.max_array_size {
        // The task ids of all cells fit with this many cells per task.
        let per = cells.div_ceil(o.max_array_size);
        bail!(
            "the job array would need task ids up to {top}, and Slurm refuses ids from \
             --max-array-size {} on (its MaxArraySize; 1001 unless the cluster sets it, see \
             `scontrol show config | grep MaxArraySize`); allowed: --cells-per-task {per} \
             ({} array tasks of {per} cells), or --max-array-size N where the cluster allows more",
            o.max_array_size,
            cells.div_ceil(per)
        );
    }
    Ok(tasks)
}

/// The part of the script that does not depend on the sweep.
const BODY: &str = r#"
# SIGUSR1 (--signal, before the time limit) and SIGTERM (scontrol requeue,
# scancel, preemption) go to the running dac, which checkpoints at its next
# safe point and exits with $REQUEUE. Only after SIGUSR1 does the script
# requeue itself: on SIGTERM the scheduler is already requeueing the job
# (preemption, scontrol requeue) or ending it (scancel), and a second
# requeue request would stop the next run too.
pid=""
got=""
forward() { got=$1; if [ -n "$pid" ]; then kill -"$1" "$pid" 2>/dev/null; fi; }
trap 'forward USR1' USR1
trap 'forward TERM' TERM
status=0
first=$((SLURM_ARRAY_TASK_ID * PER_TASK))
for ((i = first; i < first + PER_TASK && i < ${#DIRS[@]}; i++)); do
  dir=${DIRS[$i]}
  mkdir -p "$dir"
  log="$dir/slurm-${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}.log"
  echo "$(date -u +%FT%TZ) cell $i: job $SLURM_JOB_ID on $(hostname), restart ${SLURM_RESTART_COUNT:-0}" >>"$log"
  "$DAC" sweep run "$SWEEP" --out "$OUT" --index "$i" --plan "$PLAN" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" >>"$log" 2>&1 &
  pid=$!
  # A trap interrupts `wait`; wait again until dac has exited.
  while :; do
    wait "$pid"
    rc=$?
    kill -0 "$pid" 2>/dev/null || break
  done
  pid=""
  if [ "$rc" -eq "$REQUEUE" ]; then
    if [ "$got" = USR1 ]; then
      echo "$(date -u +%FT%TZ) cell $i: checkpointed on SIGUSR1; requeueing job $SLURM_JOB_ID" >>"$log"
      scontrol requeue "$SLURM_JOB_ID" >>"$log" 2>&1 ||
        echo "(scontrol requeue refused)" >>"$log"
    else
      echo "$(date -u +%FT%TZ) cell $i: checkpointed on SIG${got:-TERM}; the scheduler requeues or ends the job" >>"$log"
    fi
    exit "$REQUEUE"
  fi
  echo "$(date -u +%FT%TZ) cell $i: exit status $rc" >>"$log"
  if [ "$rc" -ne 0 ]; then status=$rc; fi
done
exit "$status"
"#;

/// Submits `script` with `sbatch --parsable`; returns the job id.
pub fn submit(script: &Path) -> Result<String> {
    let out = match std::process::Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
            "sbatch is not on the PATH: --submit needs a Slurm client (a login node, or \
             scripts/slurm-local.sh for a one-node cluster here); the script is written at {}, \
             submit it with `sbatch {}` where Slurm is",
            script.display(),
            script.display()
        ),
        Err(e) => return Err(e).context("running sbatch"),
    };
    if !out.status.success() {
        bail!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let id = String::from_utf8_lossy(&out.stdout).trim().to_string();
    // `--parsable` prints `id` or `id;cluster`.
    Ok(id.split(';').next().unwrap_or_default().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_ids_cover_the_cells() {
        assert_eq!(task_ids(5, 2, None), vec![0, 1, 2]);
        assert_eq!(task_ids(5, 2, Some(&[1, 2, 3])), vec![0, 1]);
        assert_eq!(task_ids(5, 1, Some(&[4])), vec![4]);
    }

    #[test]
    fn slurm_time_and_mem_formats() {
        for t in [
            "30",
            "30:00",
            "12:00:00",
            "2-00",
            "2-12:30",
            "1-00:00:00",
            "infinite",
        ] {
            check_time(t).unwrap_or_else(|e| panic!("{t}: {e}"));
        }
        for t in ["garbage", "", "1:2:3:4", "-5", "1-", "12h", "1-2:3:4:5"] {
            let e = check_time(t).unwrap_err().to_string();
            assert!(e.contains("--time") && e.contains("HH:MM:SS"), "{t}: {e}");
        }
        for m in ["4G", "500M", "0", "1024", "2t"] {
            check_mem(m).unwrap_or_else(|e| panic!("{m}: {e}"));
        }
        for m in ["lots", "", "4GB", "G", "-1", "1.5G"] {
            let e = check_mem(m).unwrap_err().to_string();
            assert!(e.contains("--mem") && e.contains("4G"), "{m}: {e}");
        }
    }

    #[test]
    fn quoting_survives_a_quote() {
        assert_eq!(q("a'b"), "'a'\\''b'");
    }
}
