//! RLiable statistics over the run directories under a root: learning
//! curves with 95% bootstrap bands, per-task and aggregate scores with 95%
//! stratified bootstrap intervals, and the paper's max average performance.
//!
//! Scores are evaluation mean returns divided by `normalizer` (1000 for DMC).
//! The score of a run is taken at its last evaluation common to every run of
//! the algorithm ("final"), or at the algorithm's max-average step.
//!
//! Files written to the output folder:
//! - `curves.csv`: `algo,task,metric,step,value,ci_low,ci_high,seeds`; per task
//!   `metric = mean` of raw returns over seeds with a bootstrap band over seeds;
//!   `task = all`, `metric = mean` and `iqm` of normalised scores over tasks x
//!   seeds with stratified bootstrap bands;
//! - `scores.csv`: `algo,task,seed,step,score` (normalised, at the chosen point);
//! - `per_task.csv`: `algo,task,metric,value,ci_low,ci_high`;
//! - `aggregate.csv`: `algo,metric,value,ci_low,ci_high` (median, IQM, mean,
//!   optimality gap);
//! - `summary.json`: the settings and, per algorithm, the max average
//!   performance and the aggregates.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use crate::analysis::stats::{self, Aggregate, Bootstrap, Interval};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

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
pub fn read_eval(path: &Path) -> Result<(Vec<u64>, Vec<f64>)> {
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
pub fn expected_steps(eval_every: u64, total_steps: u64) -> Vec<u64> {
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
pub fn read_run(rd: &RunDir, include_incomplete: bool) -> Result<RunCurve, String> {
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

/// Where each run's score is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Point {
    /// The last evaluation common to every run of the algorithm.
    Final,
    /// The evaluation with the best mean over seeds and tasks (paper's protocol).
    MaxAverage,
}

/// The smallest `--normalizer`: below it a DMC return becomes a score
/// near the largest float.
pub const NORMALIZER_MIN: f64 = 1e-6;
/// The largest `--normalizer`.
pub const NORMALIZER_MAX: f64 = 1e12;
/// The most `--resamples` (20 times RLiable's 50,000).
pub const MAX_RESAMPLES: usize = 1_000_000;
/// The most `--curve-resamples` (50 times the default).
pub const MAX_CURVE_RESAMPLES: usize = 100_000;

/// Settings of [`aggregate`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Options {
    /// Returns are divided by this (1000 for DMC).
    pub normalizer: f64,
    /// Bootstrap of the scores (resamples, confidence, seed).
    pub bootstrap: Bootstrap,
    /// Resamples at each point of the curves.
    pub curve_resamples: usize,
    /// Where the scores are read.
    pub point: Point,
    /// Include runs that have not finished.
    pub include_incomplete: bool,
    /// Put the curves, scores and `max_average` against environment steps
    /// (agent steps x action repeat) instead of agent steps.
    #[serde(default)]
    pub env_steps: bool,
}

impl Options {
    /// Refuses settings that would give NaN or empty statistics, naming the
    /// flag and what is allowed.
    pub fn check(&self) -> Result<()> {
        let n = self.normalizer;
        if !(n.is_finite() && (NORMALIZER_MIN..=NORMALIZER_MAX).contains(&n)) {
            let shown = if n.is_finite() && n != 0.0 && !(1e-4..1e15).contains(&n.abs()) {
                format!("{n:e}")
            } else {
                n.to_string()
            };
            bail!(
                "invalid --normalizer {shown}; allowed: a finite number from {NORMALIZER_MIN:e} \
                 to {NORMALIZER_MAX:e} (DMC: 1000)"
            );
        }
        let r = self.bootstrap.resamples;
        if !(1..=MAX_RESAMPLES).contains(&r) {
            bail!(
                "invalid --resamples {r}; allowed: an integer from 1 to {MAX_RESAMPLES} (RLiable: 50000)"
            );
        }
        let r = self.curve_resamples;
        if !(1..=MAX_CURVE_RESAMPLES).contains(&r) {
            bail!(
                "invalid --curve-resamples {r}; allowed: an integer from 1 to {MAX_CURVE_RESAMPLES}"
            );
        }
        let c = self.bootstrap.confidence;
        if !(c > 0.0 && c < 1.0) {
            bail!("invalid confidence {c}; allowed: a number in (0, 1)");
        }
        Ok(())
    }
}

impl Default for Options {
    fn default() -> Self {
        Self {
            normalizer: stats::DMC_MAX_RETURN,
            bootstrap: Bootstrap::default(),
            curve_resamples: 2000,
            point: Point::Final,
            include_incomplete: false,
            env_steps: false,
        }
    }
}

/// One row of `curves.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Algorithm.
    pub algo: String,
    /// Task, or `all`.
    pub task: String,
    /// `mean` or `iqm`.
    pub metric: String,
    /// Agent step, or environment step under [`Options::env_steps`].
    pub step: u64,
    /// Statistic.
    pub value: f64,
    /// Lower end of the 95% band.
    pub ci_low: f64,
    /// Upper end.
    pub ci_high: f64,
    /// Seeds (runs) behind the point.
    pub seeds: usize,
}

/// One row of `aggregate.csv` (and, with a task, of `per_task.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatRow {
    /// Algorithm.
    pub algo: String,
    /// Task (`per_task.csv` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    /// `median`, `iqm`, `mean` or `optimality_gap`.
    pub metric: String,
    /// Statistic.
    pub value: f64,
    /// Lower end of the interval.
    pub ci_low: f64,
    /// Upper end.
    pub ci_high: f64,
}

/// Max average performance of one algorithm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaxAverage {
    /// Evaluation step of the best average.
    pub step: u64,
    /// Average normalised score there (over seeds, then tasks).
    pub score: f64,
}

/// Per-algorithm results in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlgoSummary {
    /// Tasks.
    pub tasks: Vec<String>,
    /// Runs.
    pub runs: usize,
    /// Step at which the scores were read (for [`Point::Final`]: the last common one).
    pub score_step: u64,
    /// Max average performance.
    pub max_average: Option<MaxAverage>,
    /// Aggregates of the scores (name -> interval).
    pub aggregates: BTreeMap<String, Interval>,
}

/// Everything [`aggregate`] computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Settings used.
    pub options: Options,
    /// Per algorithm.
    pub algos: BTreeMap<String, AlgoSummary>,
    /// `curves.csv` rows.
    #[serde(skip)]
    pub curves: Vec<CurveRow>,
    /// `per_task.csv` rows.
    #[serde(skip)]
    pub per_task: Vec<StatRow>,
    /// `aggregate.csv` rows.
    #[serde(skip)]
    pub aggregate: Vec<StatRow>,
    /// `scores.csv` rows: algo, task, seed, step, score.
    #[serde(skip)]
    pub scores: Vec<(String, String, u64, u64, f64)>,
    /// What the user should know about the numbers (a scoring point
    /// earlier than the finished runs' last evaluation).
    #[serde(skip)]
    pub notes: Vec<String>,
}

fn list_steps(s: &[u64]) -> String {
    match s {
        [] => "no step".into(),
        [a] => format!("step {a}"),
        [a, .., b] => format!("steps {a}..{b} ({} evaluations)", s.len()),
    }
}

fn row(algo: &str, task: Option<&str>, a: Aggregate, i: Interval) -> StatRow {
    StatRow {
        algo: algo.to_string(),
        task: task.map(str::to_string),
        metric: a.name().to_string(),
        value: i.point,
        ci_low: i.low,
        ci_high: i.high,
    }
}

/// Computes every statistic over `runs`.
pub fn aggregate(runs: &[RunCurve], options: &Options) -> Result<Report> {
    options.check()?;
    let in_env_steps: Vec<RunCurve>;
    let runs = if options.env_steps {
        in_env_steps = runs.iter().map(RunCurve::in_env_steps).collect();
        &in_env_steps[..]
    } else {
        runs
    };
    let runs: Vec<&RunCurve> = runs
        .iter()
        .filter(|r| (r.complete || options.include_incomplete) && !r.steps.is_empty())
        .collect();
    if runs.is_empty() {
        bail!("no runs with evaluations (finished runs only, unless --include-incomplete)");
    }
    let mut by_algo: BTreeMap<&str, BTreeMap<&str, Vec<&RunCurve>>> = BTreeMap::new();
    for r in &runs {
        by_algo
            .entry(&r.algo)
            .or_default()
            .entry(&r.task)
            .or_default()
            .push(r);
    }
    let mut report = Report {
        options: options.clone(),
        algos: BTreeMap::new(),
        curves: Vec::new(),
        per_task: Vec::new(),
        aggregate: Vec::new(),
        scores: Vec::new(),
        notes: Vec::new(),
    };
    let curve_boot = Bootstrap {
        resamples: options.curve_resamples,
        ..options.bootstrap
    };
    for (algo, tasks) in &by_algo {
        let len = tasks
            .values()
            .flatten()
            .map(|r| r.steps.len())
            .min()
            .unwrap_or(0);
        let longest = tasks
            .values()
            .flatten()
            .max_by_key(|r| r.steps.len())
            .expect("a run");
        let steps = &longest.steps[..len];
        for r in tasks.values().flatten() {
            // Finished runs of one protocol evaluate at the same steps; an
            // unfinished one (--include-incomplete) at a prefix of them.
            let differs = if r.complete && longest.complete {
                r.steps != longest.steps
            } else {
                r.steps[..] != longest.steps[..r.steps.len()]
            };
            if differs {
                bail!(
                    "{algo} runs evaluate at different steps ({} at {}, {} at {}); \
                     aggregate runs of one protocol only",
                    r.dir.display(),
                    list_steps(&r.steps),
                    longest.dir.display(),
                    list_steps(&longest.steps)
                );
            }
        }
        if len < longest.steps.len() {
            let short = tasks
                .values()
                .flatten()
                .find(|r| r.steps.len() == len)
                .expect("the shortest run");
            report.notes.push(format!(
                "{algo}: curves and scores end at step {}, the last evaluation of every run \
                 ({} is unfinished; the finished ones reach step {})",
                steps[len - 1],
                short.dir.display(),
                longest.steps[longest.steps.len() - 1]
            ));
        }
        // curves[task][seed][point], normalised.
        let curves: Vec<Vec<Vec<f64>>> = tasks
            .values()
            .map(|rs| {
                rs.iter()
                    .map(|r| {
                        r.returns[..len]
                            .iter()
                            .map(|x| x / options.normalizer)
                            .collect()
                    })
                    .collect()
            })
            .collect();
        for (task, rs) in tasks {
            let raw: Vec<Vec<Vec<f64>>> =
                vec![rs.iter().map(|r| r.returns[..len].to_vec()).collect()];
            for (p, i) in curve_boot
                .curve(&raw, Aggregate::Mean)
                .into_iter()
                .enumerate()
            {
                report.curves.push(CurveRow {
                    algo: algo.to_string(),
                    task: task.to_string(),
                    metric: "mean".into(),
                    step: steps[p],
                    value: i.point,
                    ci_low: i.low,
                    ci_high: i.high,
                    seeds: rs.len(),
                });
            }
        }
        for a in [Aggregate::Mean, Aggregate::Iqm] {
            for (p, i) in curve_boot.curve(&curves, a).into_iter().enumerate() {
                report.curves.push(CurveRow {
                    algo: algo.to_string(),
                    task: "all".into(),
                    metric: a.name().into(),
                    step: steps[p],
                    value: i.point,
                    ci_low: i.low,
                    ci_high: i.high,
                    seeds: runs.iter().filter(|r| r.algo == *algo).count(),
                });
            }
        }
        let max_avg = stats::max_average(&curves);
        let at = match options.point {
            Point::Final => len - 1,
            Point::MaxAverage => max_avg.map_or(len - 1, |(p, _)| p),
        };
        let scores: Vec<Vec<f64>> = curves
            .iter()
            .map(|t| t.iter().map(|s| s[at]).collect())
            .collect();
        for ((task, rs), s) in tasks.iter().zip(&scores) {
            for (r, &v) in rs.iter().zip(s) {
                report
                    .scores
                    .push((algo.to_string(), task.to_string(), r.seed, steps[at], v));
            }
            let cis = options.bootstrap.per_task(s, &Aggregate::ALL);
            for (a, i) in Aggregate::ALL.into_iter().zip(cis) {
                report.per_task.push(row(algo, Some(task), a, i));
            }
        }
        let cis = options.bootstrap.aggregate(&scores, &Aggregate::ALL);
        let mut aggregates = BTreeMap::new();
        for (a, i) in Aggregate::ALL.into_iter().zip(cis) {
            report.aggregate.push(row(algo, None, a, i));
            aggregates.insert(a.name().to_string(), i);
        }
        report.algos.insert(
            algo.to_string(),
            AlgoSummary {
                tasks: tasks.keys().map(|t| t.to_string()).collect(),
                runs: tasks.values().map(Vec::len).sum(),
                score_step: steps[at],
                max_average: max_avg.map(|(p, v)| MaxAverage {
                    step: steps[p],
                    score: v,
                }),
                aggregates,
            },
        );
    }
    report.check_finite()?;
    Ok(report)
}

impl Report {
    /// Refuses a report holding a value that is not a finite number, so
    /// that NaN or infinity never reaches an output file.
    pub fn check_finite(&self) -> Result<()> {
        let bad = |what: String, v: f64| -> Result<()> {
            if v.is_finite() {
                Ok(())
            } else {
                bail!(
                    "{what} is {v}, not a finite number (returns too large for --normalizer {}?); \
                     nothing was written",
                    self.options.normalizer
                )
            }
        };
        for r in &self.curves {
            for v in [r.value, r.ci_low, r.ci_high] {
                bad(
                    format!(
                        "the {} curve of {} on {} at step {}",
                        r.metric, r.algo, r.task, r.step
                    ),
                    v,
                )?;
            }
        }
        for r in self.per_task.iter().chain(&self.aggregate) {
            for v in [r.value, r.ci_low, r.ci_high] {
                bad(format!("the {} of {}", r.metric, r.algo), v)?;
            }
        }
        for (a, t, seed, _, v) in &self.scores {
            bad(format!("the score of {a} on {t} with seed {seed}"), *v)?;
        }
        Ok(())
    }
}

fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes the report's files into `out` (created).
pub fn write(report: &Report, out: &Path) -> Result<()> {
    fs::create_dir_all(out)?;
    write_csv(&out.join("curves.csv"), &report.curves)?;
    write_csv(&out.join("aggregate.csv"), &report.aggregate)?;
    let mut w = csv::Writer::from_path(out.join("per_task.csv"))?;
    w.write_record(["algo", "task", "metric", "value", "ci_low", "ci_high"])?;
    for r in &report.per_task {
        w.write_record([
            r.algo.clone(),
            r.task.clone().unwrap_or_default(),
            r.metric.clone(),
            r.value.to_string(),
            r.ci_low.to_string(),
            r.ci_high.to_string(),
        ])?;
    }
    w.flush()?;
    let mut w = csv::Writer::from_path(out.join("scores.csv"))?;
    w.write_record(["algo", "task", "seed", "step", "score"])?;
    for (a, t, s, st, v) in &report.scores {
        w.write_record([
            a.clone(),
            t.clone(),
            s.to_string(),
            st.to_string(),
            v.to_string(),
        ])?;
    }
    w.flush()?;
    fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(report)? + "\n",
    )?;
    Ok(())
}

/// The [`Options`] an output folder was aggregated with (`summary.json`).
pub fn read_options(out: &Path) -> Result<Options> {
    #[derive(Deserialize)]
    struct Stored {
        options: Options,
    }
    let p = out.join("summary.json");
    let text = fs::read_to_string(&p)
        .with_context(|| format!("reading {} (run `dac aggregate` first)", p.display()))?;
    let s: Stored =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    Ok(s.options)
}

/// Reads `curves.csv` and `aggregate.csv` back from an output folder,
/// refusing a damaged file (cut, another header, no rows, a value that is
/// not a finite number) with its name and line.
pub fn read(out: &Path) -> Result<(Vec<CurveRow>, Vec<StatRow>)> {
    fn rows<T: serde::de::DeserializeOwned + Values>(
        out: &Path,
        name: &str,
        header: &str,
    ) -> Result<Vec<T>> {
        let p = out.join(name);
        let bytes = fs::read(&p)
            .with_context(|| format!("reading {} (run `dac aggregate` first)", p.display()))?;
        let damaged = |why: String| {
            anyhow::anyhow!(
                "{} is damaged: {why}; run `dac aggregate` again",
                p.display()
            )
        };
        if !bytes.ends_with(b"\n") {
            let line = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
            return Err(damaged(format!("line {line} is cut")));
        }
        let first = bytes.split(|&b| b == b'\n').next().unwrap_or_default();
        if first != header.as_bytes() {
            return Err(damaged(format!(
                "its header is {:?}, expected {header:?}",
                String::from_utf8_lossy(first)
            )));
        }
        let mut r = csv::Reader::from_reader(&bytes[..]);
        let mut out = Vec::new();
        for (i, rec) in r.deserialize::<T>().enumerate() {
            let line = i + 2;
            let rec = rec.map_err(|e| damaged(format!("line {line}: {e}")))?;
            if let Some(v) = rec.values().into_iter().find(|v| !v.is_finite()) {
                return Err(damaged(format!("line {line} holds {v}")));
            }
            out.push(rec);
        }
        if out.is_empty() {
            return Err(damaged("it holds no rows".into()));
        }
        Ok(out)
    }
    let curves = rows(out, "curves.csv", CURVES_HEADER)?;
    let agg = rows(out, "aggregate.csv", AGGREGATE_HEADER)?;
    Ok((curves, agg))
}

/// The numbers of a row read back, checked to be finite.
trait Values {
    fn values(&self) -> [f64; 3];
}

impl Values for CurveRow {
    fn values(&self) -> [f64; 3] {
        [self.value, self.ci_low, self.ci_high]
    }
}

impl Values for StatRow {
    fn values(&self) -> [f64; 3] {
        [self.value, self.ci_low, self.ci_high]
    }
}

/// The header of `curves.csv`.
pub const CURVES_HEADER: &str = "algo,task,metric,step,value,ci_low,ci_high,seeds";
/// The header of `aggregate.csv`.
pub const AGGREGATE_HEADER: &str = "algo,metric,value,ci_low,ci_high";
