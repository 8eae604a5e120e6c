//! Reading the runs to aggregate: each run directory's evaluation curve,
//! validated (cut lines, missing or non-finite evaluations, copies of one
//! run), and the tree of run directories under a root.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::run::run_dir::RunDir;

/// One run's evaluation curve.
#[derive(Clone, Debug)]
pub struct RunCurve {
    /// Arm: the algorithm, or `<algo>+<preset>` (the grouping key).
    pub algo: String,
    /// Task.
    pub task: String,
    /// Seed.
    pub seed: u64,
    /// Whether the run finished.
    pub complete: bool,
    /// Evaluation steps (agent steps).
    pub steps: Vec<u64>,
    /// Mean evaluation return at each step.
    pub returns: Vec<f64>,
    /// Environment (control) steps per agent step.
    pub action_repeat: u64,
    /// The run directory it was read from.
    pub dir: PathBuf,
}

impl RunCurve {
    /// The same curve against environment steps (agent steps x action
    /// repeat), the axis on which runs of different action repeat compare.
    pub fn in_env_steps(&self) -> RunCurve {
        RunCurve {
            steps: self.steps.iter().map(|s| s * self.action_repeat).collect(),
            action_repeat: 1,
            ..self.clone()
        }
    }
}

/// Reads `eval.csv` (`step,return_0..,mean`): steps and means. Refuses,
/// naming the line, a file whose last line is cut (no final newline), a
/// row of another width, a value that is not a finite number and steps that
/// do not increase.
fn read_eval(path: &Path) -> Result<(Vec<u64>, Vec<f64>)> {
    let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if !bytes.is_empty() && !bytes.ends_with(b"\n") {
        let line = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
        bail!("eval.csv line {line} is cut (the file does not end with a complete line)");
    }
    let mut r = csv::Reader::from_reader(&bytes[..]);
    let headers = r.headers()?.clone();
    let mean_col = headers
        .iter()
        .position(|h| h == "mean")
        .with_context(|| format!("{} has no `mean` column", path.display()))?;
    let (mut steps, mut means) = (Vec::new(), Vec::new());
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.with_context(|| format!("eval.csv line {line}"))?;
        if rec.len() != headers.len() {
            bail!(
                "eval.csv line {line} has {} fields, its header {}",
                rec.len(),
                headers.len()
            );
        }
        let step: u64 = rec[0]
            .parse()
            .with_context(|| format!("eval.csv line {line}: step {:?}", &rec[0]))?;
        if let Some(&prev) = steps.last()
            && step <= prev
        {
            bail!("eval.csv line {line}: step {step} does not follow step {prev}");
        }
        for c in 1..rec.len() {
            let name = &headers[c];
            let v: f64 = rec[c]
                .parse()
                .with_context(|| format!("eval.csv line {line}: {name} {:?}", &rec[c]))?;
            if !v.is_finite() {
                bail!(
                    "eval.csv line {line}: {name} {:?} is not a finite number",
                    &rec[c]
                );
            }
        }
        steps.push(step);
        means.push(rec[mean_col].parse()?);
    }
    Ok((steps, means))
}

/// The evaluation steps of a run of `total_steps` that evaluates every
/// `eval_every` agent steps: the multiples of `eval_every` and the last
/// step ([`dac_core::Trainer`]'s schedule).
fn expected_steps(eval_every: u64, total_steps: u64) -> Vec<u64> {
    let mut s: Vec<u64> = (1..=total_steps / eval_every.max(1))
        .map(|k| k * eval_every.max(1))
        .collect();
    if s.last() != Some(&total_steps) && total_steps > 0 {
        s.push(total_steps);
    }
    s
}

/// A run directory left out of the statistics, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Excluded {
    /// The run directory.
    pub dir: PathBuf,
    /// Why it was left out.
    pub reason: String,
}

/// What [`find_runs`] found under a root.
#[derive(Clone, Debug, Default)]
pub struct Found {
    /// The runs to aggregate.
    pub runs: Vec<RunCurve>,
    /// Every other run directory, with the reason.
    pub excluded: Vec<Excluded>,
}

impl Found {
    /// `algo/task` -> number of runs included.
    pub fn counts(&self) -> BTreeMap<String, usize> {
        let mut c = BTreeMap::new();
        for r in &self.runs {
            *c.entry(format!("{}/{}", r.algo, r.task)).or_insert(0) += 1;
        }
        c
    }
}

/// Reads one run directory, or says why it cannot be aggregated: an
/// unreadable config or `summary.json`, a damaged `eval.csv` ([`read_eval`]),
/// an unfinished run (unless `include_incomplete`), and a run whose
/// evaluations are not its schedule's ([`expected_steps`]: every one up to
/// its end for a finished run, a prefix of them for an unfinished one).
/// Evaluations off the schedule (the last step of a run later extended by
/// `dac resume --steps`) are left out of its curve.
pub(crate) fn read_run(rd: &RunDir, include_incomplete: bool) -> Result<RunCurve, String> {
    let c = rd
        .read_config()
        .map_err(|e| format!("config.toml: {e:#}"))?;
    if !rd.eval().exists() {
        return Err("no eval.csv (no evaluation yet)".into());
    }
    let (steps, returns) = read_eval(&rd.eval()).map_err(|e| format!("{e:#}"))?;
    let complete = match fs::read_to_string(rd.summary()) {
        Err(_) => false,
        Ok(text) => match serde_json::from_str::<crate::run::run_dir::Summary>(&text) {
            Ok(s) => s.complete,
            Err(e) => return Err(format!("summary.json is unreadable ({e})")),
        },
    };
    if !complete && !include_incomplete {
        return Err(format!(
            "unfinished ({} evaluations so far; --include-incomplete to use it)",
            steps.len()
        ));
    }
    if steps.is_empty() {
        return Err("eval.csv holds no evaluation".into());
    }
    let t = &c.trainer;
    let expected = expected_steps(t.eval_every, t.total_steps);
    let last = *steps.last().expect("not empty");
    let (mut kept_steps, mut kept) = (Vec::new(), Vec::new());
    for (s, r) in steps.iter().zip(&returns) {
        if expected.binary_search(s).is_ok() {
            kept_steps.push(*s);
            kept.push(*r);
        }
    }
    let due: Vec<u64> = if complete {
        expected.clone()
    } else {
        expected.iter().copied().filter(|&s| s <= last).collect()
    };
    if let Some(gap) = due.iter().find(|s| kept_steps.binary_search(s).is_err()) {
        return Err(format!(
            "eval.csv lacks the evaluation at step {gap} (its schedule: every {} agent steps              and at step {}; it has {} of {})",
            t.eval_every,
            t.total_steps,
            kept_steps.len(),
            due.len()
        ));
    }
    if kept_steps.is_empty() {
        return Err(format!(
            "eval.csv holds no evaluation of its schedule (every {} agent steps)",
            t.eval_every
        ));
    }
    Ok(RunCurve {
        algo: c.label(),
        task: c.task.clone(),
        seed: c.trainer.seed,
        complete,
        steps: kept_steps,
        returns: kept,
        action_repeat: c.action_repeat as u64,
        dir: rd.root.clone(),
    })
}

impl Found {
    /// Refuses two included runs of one (arm, task, seed), naming both
    /// directories: a copy of a run directory under the root would count as
    /// one more seed.
    pub fn check_unique(&self) -> Result<()> {
        let mut seen: BTreeMap<(&str, &str, u64), &Path> = BTreeMap::new();
        for r in &self.runs {
            if let Some(first) = seen.insert((&r.algo, &r.task, r.seed), &r.dir) {
                bail!(
                    "{} and {} are both {} on {} with seed {}; allowed: one run per arm, task \
                     and seed (move the copy out of the root, or aggregate a sweep file)",
                    first.display(),
                    r.dir.display(),
                    r.algo,
                    r.task,
                    r.seed
                );
            }
        }
        Ok(())
    }

    /// Adds `other`'s runs with each arm renamed `<arm> (label)`, and its
    /// excluded directories, so that runs of one algorithm from two sources
    /// (this project's and the authors' code) stay two arms. Refuses, as
    /// [`Found::check_unique`], two runs of one renamed arm, task and seed.
    pub fn add_beside(&mut self, other: Found, label: &str) -> Result<()> {
        for mut r in other.runs {
            r.algo = format!("{} ({label})", r.algo);
            self.runs.push(r);
        }
        self.excluded.extend(other.excluded);
        self.runs
            .sort_by(|a, b| (&a.algo, &a.task, a.seed).cmp(&(&b.algo, &b.task, b.seed)));
        self.excluded.sort_by(|a, b| a.dir.cmp(&b.dir));
        self.check_unique()
    }
}

/// Every run directory under `root` (any depth; a folder with a
/// `config.toml`): the ones to aggregate (finished, unless
/// `include_incomplete`) and every other one with the reason. Nothing is
/// dropped silently.
pub fn find_runs(root: &Path, include_incomplete: bool) -> Result<Found> {
    if !root.is_dir() {
        bail!("{} is not a folder", root.display());
    }
    let mut found = Found::default();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        let rd = RunDir::new(&d);
        if rd.config().exists() {
            match read_run(&rd, include_incomplete) {
                Ok(r) => found.runs.push(r),
                Err(reason) => found.excluded.push(Excluded { dir: d, reason }),
            }
            continue;
        }
        let mut entries: Vec<PathBuf> = fs::read_dir(&d)
            .with_context(|| format!("reading {}", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        entries.sort();
        stack.extend(entries.into_iter().rev());
    }
    found
        .runs
        .sort_by(|a, b| (&a.algo, &a.task, a.seed).cmp(&(&b.algo, &b.task, b.seed)));
    found.excluded.sort_by(|a, b| a.dir.cmp(&b.dir));
    found.check_unique()?;
    Ok(found)
}
