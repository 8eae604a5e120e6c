//! The values of a sweep file's `[axes]`: dotted keys flattened, lists of
//! distinct values, seeds, task sets expanded, config axes checked against
//! the arms.

use std::collections::BTreeMap;

use anyhow::{Result, anyhow, bail};
use toml::{Table, Value};

use super::{SEED, TASK, arm_label};
use crate::registry::algorithm::Algo;
use crate::sweep::{self, Arm};

/// Collects the axes under `table` (dotted keys arrive as nested tables):
/// every non-table value is an axis named by its path.
/// A key written twice (`dac.target_kl` and `"dac.target_kl"`, which TOML
/// keeps apart) is refused: one of the two lists would be dropped.
pub(super) fn flatten(
    prefix: &str,
    table: &Table,
    out: &mut BTreeMap<String, Value>,
) -> Result<()> {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            Value::Table(t) => flatten(&key, t, out)?,
            v => {
                if out.insert(key.clone(), v.clone()).is_some() {
                    bail!(
                        "invalid sweep axis `{key}`: it is given twice (as a dotted and as a \
                         quoted key); allowed: each axis once"
                    );
                }
            }
        }
    }
    Ok(())
}

/// Whether the dotted `key` is set in `table` (a key of `[base]`).
pub(super) fn has_key(table: &Table, key: &str) -> bool {
    if table.contains_key(key) {
        return true;
    }
    let mut parts = key.splitn(2, '.');
    let (Some(head), Some(rest)) = (parts.next(), parts.next()) else {
        return false;
    };
    match table.get(head) {
        Some(Value::Table(t)) => has_key(t, rest),
        _ => false,
    }
}

/// Refuses a value listed twice on the axis `key` (it would train one cell
/// twice, or fail as two cells of one run).
pub(super) fn distinct(key: &str, labels: &[String]) -> Result<()> {
    for (i, l) in labels.iter().enumerate() {
        if labels[..i].contains(l) {
            bail!("invalid sweep axis `{key}`: {l} is listed twice; allowed: each value once");
        }
    }
    Ok(())
}

pub(super) fn strings(key: &str, v: &Value) -> Result<Vec<String>> {
    let bad = || anyhow!("invalid sweep axis `{key}` = {v}; allowed: a non-empty list of names");
    let names: Vec<String> = match v {
        Value::String(s) => vec![s.clone()],
        Value::Array(a) => a
            .iter()
            .map(|x| x.as_str().map(str::to_string).ok_or_else(bad))
            .collect::<Result<_>>()?,
        _ => return Err(bad()),
    };
    if names.is_empty() {
        return Err(bad());
    }
    distinct(key, &names)?;
    Ok(names)
}

/// The most seeds of a sweep file's `seed` axis.
const MAX_SEEDS: u64 = 100_000;

pub(super) fn seeds(v: &Value) -> Result<Vec<u64>> {
    let bad = || {
        anyhow!(
            "invalid sweep axis `seed` = {v}; allowed: a count N, \"A..B\" or a list of \
             distinct seeds, at most {MAX_SEEDS} seeds from 0 to {}",
            i64::MAX
        )
    };
    let seeds: Vec<u64> = match v {
        Value::Integer(n) if *n > 0 && *n as u64 <= MAX_SEEDS => (0..*n as u64).collect(),
        Value::String(s) => {
            let (a, b) = s.split_once("..").ok_or_else(bad)?;
            let (a, b): (u64, u64) = (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            );
            if a >= b || b - a > MAX_SEEDS || i64::try_from(b - 1).is_err() {
                return Err(bad());
            }
            (a..b).collect()
        }
        Value::Array(a) => a
            .iter()
            .map(|x| x.as_integer().filter(|&n| n >= 0).map(|n| n as u64))
            .collect::<Option<Vec<u64>>>()
            .ok_or_else(bad)?,
        _ => return Err(bad()),
    };
    if seeds.is_empty() {
        return Err(bad());
    }
    distinct(SEED, &seeds.iter().map(u64::to_string).collect::<Vec<_>>())?;
    Ok(seeds)
}

/// The `task` axis, its task sets (`all-dmc`, ...) expanded.
pub(super) fn task_axis(axes: &mut BTreeMap<String, Value>) -> Result<Vec<String>> {
    let tasks: Vec<String> = strings(
        TASK,
        &axes.remove(TASK).ok_or_else(|| {
            anyhow!("no `task` axis; add e.g. `task = [\"cheetah-run\"]` under [axes]")
        })?,
    )?
    .iter()
    .flat_map(|t| match sweep::task_set(t) {
        Some(set) => set.iter().map(|s| s.to_string()).collect(),
        None => vec![t.clone()],
    })
    .collect();
    Ok(tasks)
}

/// The config axes (every axis but `algo`, `preset`, `task` and `seed`):
/// each a non-empty list of distinct values of a key every arm's
/// algorithm has.
pub(super) fn config_axes(
    axes: BTreeMap<String, Value>,
    arms: &[Arm],
) -> Result<Vec<(String, Vec<Value>)>> {
    let mut config_axes = Vec::new();
    for (key, v) in axes {
        if ["trainer.seed", "algo", "task", "preset"].contains(&key.as_str()) {
            bail!(
                "invalid sweep axis `{key}`; allowed: `seed`, `task`, `algo`, `preset` and config keys"
            );
        }
        let values = match v {
            Value::Array(a) if !a.is_empty() => a,
            v => bail!(
                "invalid sweep axis `{key}` = {v}; allowed: a non-empty list of values \
                 (e.g. `{key} = [0.1, 0.5]`; a fixed value belongs in [base])"
            ),
        };
        distinct(
            &key,
            &values.iter().map(|v| v.to_string()).collect::<Vec<_>>(),
        )?;
        if let Some(arm) = arms.iter().find(|a| other_algo(&key, a.algo)) {
            bail!(
                "invalid sweep axis `{key}`: it does not apply to arm {} (a key of another \
                 algorithm's table); allowed: keys of every arm's algorithm, or one sweep \
                 file per algorithm",
                arm_label(arm)
            );
        }
        config_axes.push((key, values));
    }
    Ok(config_axes)
}

/// Whether the config key `k` is in the table of an algorithm other than
/// `algo` (`sac.common.batch_size` for DAC).
pub(super) fn other_algo(k: &str, algo: Algo) -> bool {
    let head = k.split('.').next().unwrap_or_default();
    Algo::all().iter().any(|a| *a != algo && a.name() == head)
}
