//! DAC's training dynamics, the paper's Figure 3: the optimism beta_ub, the
//! KL weight tau, the KL per action dimension against its target KL* and
//! the critics' relative disagreement Q_sigma / Q_mu, read from every run's
//! `metrics.jsonl` (one record per `log_every` updates) and averaged over
//! seeds per (arm, task). Task variants (`cheetah-run@reward_scale=10`) are
//! tasks of their own, so Figure 3's three cheetah-run versions come out as
//! three series.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::run::run_dir::RunDir;

/// The four panels: metric key and the axis title.
pub const METRICS: [(&str, &str); 4] = [
    ("q_ratio", "Q_sigma / Q_mu"),
    ("beta_ub", "optimism beta_ub"),
    ("tau", "KL weight tau (log scale)"),
    ("kl", "KL / |A| (dashed: target)"),
];

/// One metric of one (arm, task) at one step, over its seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DynamicsRow {
    /// `dac`, `dac+minus-kl`, ...
    pub arm: String,
    /// The task, variant included.
    pub task: String,
    /// A key of [`METRICS`].
    pub metric: String,
    /// Agent step of the record.
    pub step: u64,
    /// Mean over seeds.
    pub mean: f64,
    /// Smallest seed's value.
    pub min: f64,
    /// Largest seed's value.
    pub max: f64,
    /// Seeds with a record at this step.
    pub seeds: usize,
}

/// Every series under a root, and each arm's KL target (DAC arms only).
#[derive(Debug, Default)]
pub struct Dynamics {
    /// Rows sorted by (arm, task, metric, step).
    pub rows: Vec<DynamicsRow>,
    /// `dac.target_kl` per arm.
    pub targets: BTreeMap<String, f64>,
}

/// One run's records: metric -> step -> value.
type RunSeries = BTreeMap<&'static str, BTreeMap<u64, f64>>;

/// Reads one run's `metrics.jsonl`. A record without a metric (SAC logs no
/// beta_ub) adds nothing to it; a line that is not JSON is an error naming
/// the file and line.
fn read_run(path: &Path) -> Result<RunSeries> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = RunSeries::new();
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{}: line {} is not JSON", path.display(), i + 1))?;
        let Some(step) = v.get("step").and_then(|s| s.as_u64()) else {
            bail!("{}: line {} has no `step`", path.display(), i + 1);
        };
        let num = |k: &str| v.get(k).and_then(|x| x.as_f64());
        let mut put = |k: &'static str, x: Option<f64>| {
            if let Some(x) = x.filter(|x| x.is_finite()) {
                out.entry(k).or_default().insert(step, x);
            }
        };
        put("beta_ub", num("beta_ub"));
        put("tau", num("tau"));
        put("kl", num("kl"));
        let ratio = match (num("q_spread"), num("q_mean")) {
            (Some(s), Some(m)) if m.abs() > 1e-12 => Some(s / m.abs()),
            _ => None,
        };
        put("q_ratio", ratio);
    }
    Ok(out)
}

/// Every run directory (a folder with `config.toml` and `metrics.jsonl`)
/// under `root`, `root` itself included.
fn run_dirs(root: &Path) -> Result<Vec<PathBuf>> {
    if !root.is_dir() {
        bail!("{} is not a folder", root.display());
    }
    let (mut found, mut stack) = (Vec::new(), vec![root.to_path_buf()]);
    while let Some(d) = stack.pop() {
        if d.join("config.toml").exists() {
            if d.join("metrics.jsonl").exists() {
                found.push(d);
            }
            continue;
        }
        for e in fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Reads and averages every run under `root`. Only steps that every seed
/// of a series logged are kept, so a mean never mixes seed counts.
pub fn collect(root: &Path) -> Result<Dynamics> {
    let dirs = run_dirs(root)?;
    if dirs.is_empty() {
        bail!(
            "no run directory with a metrics.jsonl under {}",
            root.display()
        );
    }
    let mut groups: BTreeMap<(String, String), Vec<RunSeries>> = BTreeMap::new();
    let mut targets = BTreeMap::new();
    for d in dirs {
        let config = RunDir::new(&d).read_config()?;
        let arm = config.label();
        if let Ok(dac) = config.agent_config::<dac_core::DacConfig>() {
            targets.insert(arm.clone(), dac.target_kl);
        }
        let series = read_run(&d.join("metrics.jsonl"))?;
        groups
            .entry((arm, config.task.clone()))
            .or_default()
            .push(series);
    }
    let mut rows = Vec::new();
    for ((arm, task), runs) in groups {
        for (metric, _) in METRICS {
            let per_seed: Vec<&BTreeMap<u64, f64>> =
                runs.iter().filter_map(|r| r.get(metric)).collect();
            if per_seed.len() < runs.len() {
                continue; // not logged by this algorithm
            }
            for &step in per_seed[0].keys() {
                let xs: Vec<f64> = per_seed
                    .iter()
                    .filter_map(|s| s.get(&step).copied())
                    .collect();
                if xs.len() < per_seed.len() {
                    continue;
                }
                rows.push(DynamicsRow {
                    arm: arm.clone(),
                    task: task.clone(),
                    metric: metric.to_string(),
                    step,
                    mean: xs.iter().sum::<f64>() / xs.len() as f64,
                    min: xs.iter().copied().fold(f64::INFINITY, f64::min),
                    max: xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    seeds: xs.len(),
                });
            }
        }
    }
    Ok(Dynamics { rows, targets })
}

/// Writes `dynamics.csv` (one row per arm, task, metric and step).
pub fn write_csv(d: &Dynamics, path: &Path) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
    for r in &d.rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_reads_its_four_series_and_skips_what_it_does_not_log() {
        let dir = std::env::temp_dir().join(format!("dac-dynamics-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("metrics.jsonl");
        fs::write(
            &p,
            "{\"step\":100,\"beta_ub\":0.5,\"tau\":2.0,\"kl\":0.4,\"q_mean\":-10.0,\"q_spread\":1.0}\n\
             {\"step\":200,\"q_mean\":20.0,\"q_spread\":1.0,\"beta_ub\":null}\n",
        )
        .unwrap();
        let r = read_run(&p).unwrap();
        assert_eq!(r["beta_ub"], BTreeMap::from([(100, 0.5)]));
        assert_eq!(r["tau"][&100], 2.0);
        // Q_sigma / |Q_mu|: the disagreement relative to the value's size.
        assert_eq!(r["q_ratio"], BTreeMap::from([(100, 0.1), (200, 0.05)]));
        fs::write(&p, "{\"step\":1}\nnot json\n").unwrap();
        let e = format!("{:#}", read_run(&p).unwrap_err());
        assert!(e.contains("line 2"), "{e}");
        let _ = fs::remove_dir_all(&dir);
    }
}
