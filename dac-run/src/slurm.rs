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
//! safe point and exits with [`crate::stop::EXIT_REQUEUE`]. After SIGUSR1
//! the script then runs `scontrol requeue` on its own job; after SIGTERM it
//! does not, as the scheduler is already requeueing the job (preemption,
//! `scontrol requeue`) or ending it (`scancel`), and a second requeue
//! request, measured on Slurm 22.05, stops the requeued run a few seconds
//! after it starts. The requeued task runs the same cells again: complete
//! ones are skipped, the interrupted one resumes from its checkpoint.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::stop::EXIT_REQUEUE;
use crate::sweepfile::{PlanCell, SweepFile, format_indices};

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
    /// The `dac` binary the tasks run (absolute).
    pub dac: PathBuf,
    /// The working directory of the tasks (absolute).
    pub workdir: PathBuf,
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
pub fn task_ids(n: usize, per_task: usize, cells: Option<&[usize]>) -> Vec<usize> {
    let mut t: Vec<usize> = match cells {
        None => (0..n.div_ceil(per_task)).collect(),
        Some(c) => c.iter().map(|i| i / per_task).collect(),
    };
    t.dedup();
    t
}

/// The sbatch script of the sweep (`cells` = `sweep.cells()`).
pub fn script(sweep: &SweepFile, cells: &[PlanCell], o: &Options) -> Result<String> {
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
    let tasks = task_ids(cells.len(), o.cells_per_task, o.only.as_deref());
    if tasks.is_empty() {
        bail!("no cells to submit");
    }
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
    fn quoting_survives_a_quote() {
        assert_eq!(q("a'b"), "'a'\\''b'");
    }
}
