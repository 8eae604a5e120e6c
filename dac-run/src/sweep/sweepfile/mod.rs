//! Sweep files: one TOML file describing a grid of runs that runs unchanged
//! on a laptop (`dac sweep run FILE --workers W`) and as a Slurm job array
//! (`dac sweep slurm FILE`). See docs/cluster.md.
//!
//! ```toml
//! out = "runs/fig5"               # root of the run directories
//! [base]                          # any config key, applied to every cell
//! trainer.total_steps = 500000
//! [axes]
//! preset = ["sr-dac"]             # arms: `algo` and/or `preset`, as --algos/--presets
//! task = ["all-dmc"]              # task names or sets (all-dmc, table3, dog)
//! seed = 10                       # a count, "A..B", or a list
//! dac.target_kl = [0.1, 0.5, 1.0] # any config key with a list of values
//! ```
//!
//! Cells are the product of the axes in a fixed order, the last varying
//! fastest: the arm, then the config axes sorted by key, then the task,
//! then the seed. Cell `i` is the same cell on every machine. Its run
//! directory is `<out>/<arm>[/<key>=<value>...]/<task>/seed<seed>-<key>`,
//! where `<key>` is [`RunConfig::key`] of its fully resolved config: a
//! changed base config gives new directories instead of mixing with old
//! results.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde::Deserialize;
use toml::{Table, Value};

use crate::config::{RunConfig, merge};
use crate::fnv::fnv1a;
use crate::registry::algorithm::Algo;
use crate::sweep::{self, Arm, Cell};

mod axes;
mod cells;

use axes::{config_axes, distinct, flatten, has_key, other_algo, seeds, strings, task_axis};
pub(crate) use cells::{CellState, cell_state, format_indices, parse_indices};

/// The axis name of the arms (algorithms, or algorithms with a preset).
pub(crate) const ARM: &str = "arm";
/// The axis name of the tasks.
pub const TASK: &str = "task";
/// The axis name of the seeds.
pub const SEED: &str = "seed";

/// A parsed sweep file.
#[derive(Clone, Debug)]
pub struct SweepFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// Root of the run directories (the file's `out`, or a command's `--out`).
    pub out: PathBuf,
    /// The base config (`[base]`). Its tables of an algorithm (`[base.sac]`)
    /// apply to that algorithm's cells only; `[base.agent]` to every cell's
    /// own algorithm.
    pub base: Table,
    /// The arms.
    pub arms: Vec<Arm>,
    /// Config axes: key and values, sorted by key.
    pub config_axes: Vec<(String, Vec<Value>)>,
    /// The tasks.
    pub tasks: Vec<String>,
    /// The seeds.
    pub seeds: Vec<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    out: Option<String>,
    #[serde(default)]
    base: Table,
    axes: Table,
}

/// One cell of a sweep file's grid.
#[derive(Clone, Debug)]
pub struct PlanCell {
    /// Its index in the grid (`--index`, the Slurm array's task id).
    pub index: usize,
    /// Its value on every axis (axis name, value as written in its directory).
    pub coords: Vec<(String, String)>,
    /// Its resolved config and run directory.
    pub cell: Cell,
}

/// A value as it appears in a directory name and a table: strings bare,
/// arrays and tables flattened (`kind=every,every=20000`), and no `/`.
fn value_label(v: &Value) -> String {
    let s = match v {
        Value::String(s) => s.clone(),
        Value::Array(a) => a.iter().map(value_label).collect::<Vec<_>>().join(","),
        Value::Table(t) => t
            .iter()
            .map(|(k, v)| format!("{k}={}", value_label(v)))
            .collect::<Vec<_>>()
            .join(","),
        other => other.to_string(),
    };
    s.replace(['/', ' ', '\\'], "_")
}

impl SweepFile {
    /// Reads and checks a sweep file; `out` replaces its `out`.
    pub fn read(path: &Path, out: Option<&Path>) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text, path, out).with_context(|| format!("in sweep file {}", path.display()))
    }

    /// Parses the text of a sweep file read from `path`.
    pub fn parse(text: &str, path: &Path, out: Option<&Path>) -> Result<Self> {
        let raw: Raw = toml::from_str(text).map_err(|e| anyhow!("{e}"))?;
        let out = match (out, &raw.out) {
            (Some(o), _) => o.to_path_buf(),
            (None, Some(o)) => PathBuf::from(o),
            (None, None) => bail!(
                "no `out` (the root of the run directories); add `out = \"runs/NAME\"` or pass --out"
            ),
        };
        let mut axes = BTreeMap::new();
        flatten("", &raw.axes, &mut axes)?;
        for key in axes.keys() {
            if has_key(&raw.base, key) {
                bail!(
                    "invalid sweep axis `{key}`: it is also set in [base]; allowed: one of the \
                     two (an axis for several values, [base] for one)"
                );
            }
        }
        let algos = axes
            .remove("algo")
            .map(|v| {
                strings("algo", &v)?
                    .iter()
                    .map(|s| Algo::parse(s))
                    .collect::<Result<Vec<Algo>>>()
            })
            .transpose()?;
        let presets = axes
            .remove("preset")
            .map(|v| strings("preset", &v))
            .transpose()?
            .unwrap_or_default();
        let arms = sweep::arms(algos.as_deref(), &presets)
            .map_err(|e| anyhow!("{}", e.to_string().replace("--", "axis ")))?;
        let tasks = task_axis(&mut axes)?;
        distinct(TASK, &tasks)?;
        let seeds = match axes.remove(SEED) {
            Some(v) => seeds(&v)?,
            None => bail!("no `seed` axis; add e.g. `seed = 3` (seeds 0, 1, 2) under [axes]"),
        };
        let config_axes = config_axes(axes, &arms)?;
        for (k, _) in &raw.base {
            if k == "algo" || k == "task" || k == "preset" {
                bail!("invalid [base] key `{k}`: it is an axis; allowed: set it under [axes]");
            }
        }
        let base = raw.base;
        Ok(Self {
            path: path.to_path_buf(),
            out,
            base,
            arms,
            config_axes,
            tasks,
            seeds,
        })
    }

    /// The axes in grid order: name and the labels of their values.
    pub fn axes(&self) -> Vec<(String, Vec<String>)> {
        let mut a = vec![(ARM.to_string(), self.arms.iter().map(arm_label).collect())];
        for (k, vs) in &self.config_axes {
            a.push((k.clone(), vs.iter().map(value_label).collect()));
        }
        a.push((TASK.to_string(), self.tasks.clone()));
        a.push((
            SEED.to_string(),
            self.seeds.iter().map(|s| s.to_string()).collect(),
        ));
        a
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.arms.len()
            * self
                .config_axes
                .iter()
                .map(|(_, v)| v.len())
                .product::<usize>()
            * self.tasks.len()
            * self.seeds.len()
    }

    /// Whether the grid is empty (it never is once parsed).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every cell, resolved (all config errors surface here, naming the
    /// cell). Two cells of the same config are refused: an axis that does
    /// not apply to an arm (`dac.target_kl` for SAC) would train it twice.
    pub fn cells(&self) -> Result<Vec<PlanCell>> {
        let cells: Vec<PlanCell> = (0..self.len())
            .map(|i| self.cell(i))
            .collect::<Result<_>>()?;
        let mut seen = std::collections::HashMap::new();
        for c in &cells {
            if let Some(j) = seen.insert(c.cell.config.key(), c.index) {
                bail!(
                    "cells {j} and {} are the same run (an axis that does not apply to arm {}); \
                     allowed: axes that change every arm, or one sweep file per arm",
                    c.index,
                    c.coords[0].1
                );
            }
        }
        Ok(cells)
    }

    /// Cell `index`, resolved.
    pub fn cell(&self, index: usize) -> Result<PlanCell> {
        let n = self.len();
        if index >= n {
            bail!("invalid cell index {index}; allowed: 0..{n} (this sweep has {n} cells)");
        }
        // Mixed radix, the seed varying fastest.
        let mut rest = index;
        let mut digit = |len: usize| {
            let d = rest % len;
            rest /= len;
            d
        };
        let seed = self.seeds[digit(self.seeds.len())];
        let task = &self.tasks[digit(self.tasks.len())];
        let mut picks: Vec<usize> = self
            .config_axes
            .iter()
            .rev()
            .map(|(_, v)| digit(v.len()))
            .collect();
        picks.reverse();
        let arm = &self.arms[digit(self.arms.len())];
        let mut o = vec![
            ("algo".to_string(), Value::String(arm.algo.name().into())),
            ("task".to_string(), Value::String(task.clone())),
        ];
        if let Some(p) = &arm.preset {
            o.push(("preset".to_string(), Value::String(p.clone())));
        }
        let mut coords = vec![(ARM.to_string(), arm_label(arm))];
        let mut dir = self.out.join(arm_label(arm));
        for ((k, vs), &p) in self.config_axes.iter().zip(&picks) {
            // A key of another algorithm's table does not apply to this
            // cell (the duplicate cells it makes are refused by `cells`).
            if !other_algo(k, arm.algo) {
                o.push((k.clone(), vs[p].clone()));
            }
            let l = value_label(&vs[p]);
            dir = dir.join(format!("{k}={l}"));
            coords.push((k.clone(), l));
        }
        o.push(("trainer.seed".into(), Value::Integer(seed as i64)));
        coords.push((TASK.to_string(), task.clone()));
        coords.push((SEED.to_string(), seed.to_string()));
        let mut base = self.base.clone();
        for a in Algo::all() {
            if *a != arm.algo {
                base.remove(a.name());
            }
        }
        if let Some(agent) = base.remove("agent") {
            let mut t = Table::new();
            t.insert(arm.algo.name().to_string(), agent);
            merge(&mut base, t);
        }
        let base = toml::to_string(&base)?;
        let config = RunConfig::resolve(Some(&base), &o).with_context(|| {
            format!(
                "cell {index} ({})",
                coords
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        let dir = dir.join(task).join(format!("seed{seed}-{}", config.key()));
        Ok(PlanCell {
            index,
            coords,
            cell: Cell { config, dir },
        })
    }

    /// A key of the whole plan (every cell's directory): the Slurm script
    /// records it, and `dac sweep run --plan` refuses a sweep file that was
    /// edited since, whose indices would name other cells.
    /// Directories count from `out`, so that moving the root (`--out`, a
    /// relative `out` read from another folder) keeps the key.
    pub fn plan_key(&self, cells: &[PlanCell]) -> String {
        let mut text = String::new();
        for c in cells {
            let rel = c.cell.dir.strip_prefix(&self.out).unwrap_or(&c.cell.dir);
            text += &rel.to_string_lossy();
            text.push('\n');
        }
        format!("{:016x}", fnv1a(text.as_bytes()))
    }
}

/// An arm's name: the algorithm, or `<algo>+<preset>`.
pub(crate) fn arm_label(arm: &Arm) -> String {
    match &arm.preset {
        None => arm.algo.name().to_string(),
        Some(p) => format!("{}+{p}", arm.algo.name()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SweepFile> {
        SweepFile::parse(text, Path::new("s.toml"), None)
    }

    const GRID: &str = "out = \"r\"\n[base]\ntrainer.total_steps = 100\n\
        trainer.initial_steps = 50\n[axes]\n\
        algo = [\"dac\", \"sac\"]\ntask = [\"pendulum\", \"cheetah-run\"]\nseed = 2\n";

    #[test]
    fn cells_follow_the_documented_order_with_the_seed_fastest() {
        let s = parse(GRID).unwrap();
        assert_eq!(s.len(), 8);
        let cells = s.cells().unwrap();
        let names: Vec<String> = cells
            .iter()
            .map(|c| {
                c.coords
                    .iter()
                    .map(|(_, v)| v.as_str())
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .collect();
        assert_eq!(names[0], "dac pendulum 0");
        assert_eq!(names[1], "dac pendulum 1");
        assert_eq!(names[2], "dac cheetah-run 0");
        assert_eq!(names[7], "sac cheetah-run 1");
        let c = &cells[5].cell;
        assert_eq!(c.config.algo, crate::registry::algorithms::SAC);
        assert_eq!(c.config.trainer.total_steps, 100);
        let key = c.config.key();
        assert_eq!(c.dir, Path::new(&format!("r/sac/pendulum/seed1-{key}")));
    }

    #[test]
    fn config_axes_name_directories_and_a_changed_base_changes_every_key() {
        let text = "out = \"r\"\n[axes]\npreset = [\"sr-dac\"]\ntask = \"pendulum\"\nseed = [3]\n\
            dac.target_kl = [0.1, 1.0]\n\"dac.std_multiplier\" = [1.0, 1.5]\n";
        let s = parse(text).unwrap();
        assert_eq!(s.len(), 4);
        // Config axes in key order, the later one varying faster.
        let c = s.cell(2).unwrap();
        let dac = &c.cell.config.agent_config::<dac_core::DacConfig>().unwrap();
        assert_eq!((dac.target_kl, dac.std_multiplier), (0.1, 1.5));
        let d = c.cell.dir.to_string_lossy().to_string();
        assert!(
            d.starts_with("r/dac+sr-dac/dac.std_multiplier=1.5/dac.target_kl=0.1/pendulum/seed3-"),
            "{d}"
        );
        let changed = parse(&text.replace("[axes]", "[base]\nmetrics_every = 7\n[axes]")).unwrap();
        for (a, b) in s.cells().unwrap().iter().zip(changed.cells().unwrap()) {
            assert_ne!(
                a.cell.dir, b.cell.dir,
                "an edited base reuses {:?}",
                a.cell.dir
            );
        }
    }

    #[test]
    fn bad_sweep_files_are_refused_naming_the_field() {
        let e = |t: &str| format!("{:#}", parse(t).unwrap_err());
        assert!(e("[axes]\ntask = \"pendulum\"\nseed = 1\n").contains("`out`"));
        assert!(e("out = \"r\"\n[axes]\nseed = 1\n").contains("`task`"));
        assert!(e("out = \"r\"\n[axes]\ntask = \"pendulum\"\n").contains("`seed`"));
        assert!(e("out = \"r\"\n[axes]\ntask = \"pendulum\"\nseed = 0\n").contains("`seed`"));
        let x = e("out = \"r\"\n[axes]\ntask = \"pendulum\"\nseed = 1\ndac.target_kl = 0.5\n");
        assert!(x.contains("`dac.target_kl`") && x.contains("[base]"), "{x}");
        let x = e("out = \"r\"\n[axes]\ntask = \"pendulum\"\nseed = 1\nalgo = [\"nope\"]\n");
        assert!(x.contains("nope"), "{x}");
        let x = e("out = \"r\"\nbogus = 1\n[axes]\ntask = \"pendulum\"\nseed = 1\n");
        assert!(x.contains("bogus"), "{x}");
        let s = parse(
            "out = \"r\"\n[axes]\nalgo = \"dac\"\ntask = \"pendulum\"\nseed = 1\ndac.nope = [1]\n",
        )
        .unwrap();
        let x = format!("{:#}", s.cells().unwrap_err());
        assert!(x.contains("cell 0") && x.contains("nope"), "{x}");
        assert!(format!("{:#}", s.cell(1).unwrap_err()).contains("0..1"));
    }

    #[test]
    fn indices_parse_and_format_both_ways() {
        assert_eq!(
            parse_indices("0-3,7,9..11", 12).unwrap(),
            vec![0, 1, 2, 3, 7, 9, 10]
        );
        assert_eq!(format_indices(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert!(parse_indices("12", 12).is_err());
        assert!(parse_indices("3..3", 12).is_err());
        assert!(parse_indices("x", 12).is_err());
    }
}
