//! The output folder: the CSV files and `summary.json` written, and read
//! back (by `dac plot`).

use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::{CurveRow, Options, Report, StatRow};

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
pub(crate) fn read_options(out: &Path) -> Result<Options> {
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
const CURVES_HEADER: &str = "algo,task,metric,step,value,ci_low,ci_high,seeds";
/// The header of `aggregate.csv`.
const AGGREGATE_HEADER: &str = "algo,metric,value,ci_low,ci_high";
