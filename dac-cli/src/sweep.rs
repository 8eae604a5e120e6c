//! Sweeps: a grid of algorithms x tasks x seeds, one run directory each
//! (`<out>/<algo>/<task>/seed<seed>`), run by a pool of local worker threads.
//! Complete runs are skipped; interrupted ones are resumed from their
//! checkpoint; a run whose stored config differs from the sweep's is refused
//! (it would mix two experiments).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Result, bail};
use toml::Value;

use crate::config::{Algo, RunConfig};
use crate::run::{self, Console, RunDir, Summary};

/// The ten tasks of the paper's Table 2.
pub const TABLE2: [&str; 10] = [
    "cartpole-swingup_sparse",
    "cheetah-run",
    "fish-swim",
    "hopper-hop",
    "humanoid-run",
    "humanoid-stand",
    "humanoid-walk",
    "pendulum-swingup",
    "quadruped-run",
    "swimmer-swimmer6",
];

/// The paper's Table 3 tasks (DreamerV3's proprioceptive DMC set without
/// cheetah-run, which is in Table 2).
pub const TABLE3: [&str; 17] = [
    "acrobot-swingup",
    "ball_in_cup-catch",
    "cartpole-balance",
    "cartpole-balance_sparse",
    "cartpole-swingup",
    "cartpole-swingup_sparse",
    "finger-spin",
    "finger-turn_easy",
    "finger-turn_hard",
    "hopper-hop",
    "hopper-stand",
    "pendulum-swingup",
    "reacher-easy",
    "reacher-hard",
    "walker-run",
    "walker-stand",
    "walker-walk",
];

/// The dog tasks of the TD-MPC comparison (Figures 7 and 12).
pub const DOG: [&str; 4] = ["dog-stand", "dog-walk", "dog-trot", "dog-run"];

/// A named task set of `--tasks`: `all-dmc` (Table 2), `table3`, `dog`.
pub fn task_set(name: &str) -> Option<&'static [&'static str]> {
    match name {
        "all-dmc" => Some(&TABLE2),
        "table3" => Some(&TABLE3),
        "dog" => Some(&DOG),
        _ => None,
    }
}

/// One cell of the grid.
#[derive(Clone, Debug)]
pub struct Cell {
    /// Its resolved config.
    pub config: RunConfig,
    /// Its run directory.
    pub dir: PathBuf,
}

/// The grid of a sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Algorithms.
    pub algos: Vec<Algo>,
    /// Tasks.
    pub tasks: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Base config text (TOML), applied before the overrides.
    pub base: Option<String>,
    /// Overrides applied to every run (`key.path`, value).
    pub overrides: Vec<(String, Value)>,
    /// Root directory of the sweep.
    pub out: PathBuf,
}

/// The run directory of one cell.
pub fn cell_dir(out: &Path, algo: Algo, task: &str, seed: u64) -> PathBuf {
    out.join(algo.name()).join(task).join(format!("seed{seed}"))
}

impl Sweep {
    /// Resolves every cell's config (all errors surface before any run starts).
    pub fn cells(&self) -> Result<Vec<Cell>> {
        let mut cells = Vec::new();
        for &algo in &self.algos {
            for task in &self.tasks {
                for &seed in &self.seeds {
                    let mut o = vec![
                        ("algo".to_string(), Value::String(algo.name().into())),
                        ("task".to_string(), Value::String(task.clone())),
                    ];
                    o.extend(self.overrides.iter().cloned());
                    o.push(("trainer.seed".into(), Value::Integer(seed as i64)));
                    let config = RunConfig::resolve(self.base.as_deref(), &o)?;
                    cells.push(Cell {
                        config,
                        dir: cell_dir(&self.out, algo, task, seed),
                    });
                }
            }
        }
        Ok(cells)
    }
}

/// What happened to one cell.
#[derive(Debug)]
pub enum Outcome {
    /// Already complete; skipped.
    Skipped,
    /// Trained (fresh or resumed) to completion.
    Done(Summary),
    /// Failed, with the error.
    Failed(String),
}

/// Runs the cells on `workers` threads; returns each cell's outcome in order.
/// Prints one line when a run starts and ends (unless `quiet`).
pub fn run(cells: &[Cell], workers: usize, quiet: bool) -> Result<Vec<Outcome>> {
    if workers == 0 {
        bail!("invalid --workers 0; allowed: an integer >= 1");
    }
    for c in cells {
        let rd = RunDir::new(&c.dir);
        if rd.config().exists() {
            let stored = rd.read_config()?;
            if stored != c.config {
                bail!(
                    "{} holds a run with another config than this sweep's; \
                     use another --out or delete it",
                    c.dir.display()
                );
            }
        }
    }
    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..cells.len()).collect());
    let outcomes: Mutex<Vec<Option<Outcome>>> =
        Mutex::new((0..cells.len()).map(|_| None).collect());
    let n = cells.len();
    let start = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..workers.min(n.max(1)) {
            s.spawn(|| {
                loop {
                    let Some(i) = queue.lock().expect("queue").pop_front() else {
                        break;
                    };
                    let c = &cells[i];
                    let rd = RunDir::new(&c.dir);
                    let name = format!(
                        "{}/{}/seed{}",
                        c.config.algo.name(),
                        c.config.task,
                        c.config.trainer.seed
                    );
                    let outcome = if rd.is_complete() {
                        Outcome::Skipped
                    } else {
                        if !quiet {
                            println!("[{:>4}/{n}] start {name}", i + 1);
                        }
                        let r = if rd.config().exists() {
                            run::resume(&c.dir, None, None, Console::Quiet)
                        } else {
                            run::train(&c.dir, c.config.clone(), Console::Quiet)
                        };
                        match r {
                            Ok(s) => Outcome::Done(s),
                            Err(e) => Outcome::Failed(format!("{e:#}")),
                        }
                    };
                    if !quiet {
                        let t = start.elapsed().as_secs_f64();
                        match &outcome {
                            Outcome::Skipped => {
                                println!("[{:>4}/{n}] skip  {name} (complete)", i + 1)
                            }
                            Outcome::Done(s) => println!(
                                "[{:>4}/{n}] done  {name}: final eval {:.1}, {:.0} steps/s ({t:.0}s into the sweep)",
                                i + 1,
                                s.final_eval.unwrap_or(f64::NAN),
                                s.steps_per_second
                            ),
                            Outcome::Failed(e) => println!("[{:>4}/{n}] FAIL  {name}: {e}", i + 1),
                        }
                    }
                    outcomes.lock().expect("outcomes")[i] = Some(outcome);
                }
            });
        }
    });
    Ok(outcomes
        .into_inner()
        .expect("outcomes")
        .into_iter()
        .map(|o| o.expect("every cell ran"))
        .collect())
}
