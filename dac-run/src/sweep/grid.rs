//! Sweeps: a grid of arms (algorithms, or algorithms with a preset) x tasks
//! x seeds, one run directory each (`<out>/<algo>/<task>/seed<seed>`, or
//! `<out>/<algo>+<preset>/<task>/seed<seed>` for a cell with a preset), run
//! by a pool of local worker threads.
//! Complete runs are skipped; interrupted ones are resumed from their
//! checkpoint; a run whose stored config differs from the sweep's is refused
//! (it would mix two experiments).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Result, anyhow, bail};
use dac_env::PaperSet;
use toml::Value;

use crate::config::RunConfig;
use crate::registry::algorithm::Algo;
use crate::registry::algorithms::{DAC, SAC};

use crate::run::logger::Console;
use crate::run::run_dir::{RunDir, Summary};

/// The ten tasks of the paper's Table 2, as dac-env tags them.
pub const TABLE2: [&str; 10] = tasks_in(PaperSet::Table2);

/// The paper's Table 3 tasks (DreamerV3's proprioceptive DMC set without
/// cheetah-run, which is in Table 2), as dac-env tags them.
pub const TABLE3: [&str; 17] = tasks_in(PaperSet::Table3);

/// The `N` tasks of dac-env's task table in `set`, in the table's order (a
/// compile error if `set` has another number of tasks).
const fn tasks_in<const N: usize>(set: PaperSet) -> [&'static str; N] {
    let mut out = [""; N];
    let (mut n, mut i) = (0, 0);
    while i < dac_env::TASKS.len() {
        let t = &dac_env::TASKS[i];
        let mut j = 0;
        while j < t.sets.len() {
            if t.sets[j] as u8 == set as u8 {
                assert!(n < N, "more tasks in the set than the list holds");
                out[n] = t.name;
                n += 1;
            }
            j += 1;
        }
        i += 1;
    }
    assert!(n == N, "fewer tasks in the set than the list holds");
    out
}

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

/// One arm of the grid: an algorithm with a preset, or with its defaults.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Arm {
    /// The algorithm.
    pub algo: Algo,
    /// The preset applied over its defaults, if any.
    pub preset: Option<String>,
}

impl Arm {
    /// The algorithms with their defaults.
    pub fn plain(algos: &[Algo]) -> Vec<Arm> {
        algos
            .iter()
            .map(|&algo| Arm { algo, preset: None })
            .collect()
    }
}

/// `--presets`' name for "the algorithms of `--algos` with their defaults".
const NO_PRESET: &str = "none";

/// The arms of `--algos` and `--presets`. Without presets: the algorithms
/// (default DAC and SAC). With presets: one arm per preset, of the
/// algorithm the preset belongs to (`none`: every algorithm of `--algos`
/// with its defaults). A preset whose algorithm is not in `--algos`, an
/// algorithm no preset uses, and a repeated arm are refused: each would
/// silently drop or double cells.
pub fn arms(algos: Option<&[Algo]>, names: &[String]) -> Result<Vec<Arm>> {
    let listed = || {
        algos
            .unwrap_or_default()
            .iter()
            .map(|a| a.name())
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut arms = Vec::new();
    if names.is_empty() {
        arms = Arm::plain(algos.unwrap_or(&[DAC, SAC]));
    }
    for name in names {
        if name == NO_PRESET {
            let Some(algos) = algos else {
                bail!(
                    "invalid --presets {NO_PRESET:?}: it stands for the defaults of the \
                     algorithms of --algos, and no --algos is given; allowed: add --algos"
                );
            };
            arms.extend(Arm::plain(algos));
            continue;
        }
        let (algo, p) = crate::registry::current()
            .preset(name)
            .map_err(|e| anyhow!("--presets: {e}, {NO_PRESET:?}"))?;
        if let Some(algos) = algos
            && !algos.contains(&algo)
        {
            bail!(
                "invalid --presets {name:?}: it is a preset of algorithm {:?}, which is not in \
                 --algos {}; allowed: add {:?} to --algos, or leave --algos out (each preset \
                 implies its algorithm)",
                algo.name(),
                listed(),
                algo.name()
            );
        }
        arms.push(Arm {
            algo,
            preset: Some(p.name.to_string()),
        });
    }
    if let Some(algos) = algos
        && let Some(a) = algos.iter().find(|&&a| !arms.iter().any(|x| x.algo == a))
    {
        bail!(
            "invalid --algos {}: no preset of --presets is for {:?}; allowed: a preset of {:?}, \
             or {NO_PRESET:?} in --presets for its defaults",
            listed(),
            a.name(),
            a.name()
        );
    }
    for (i, a) in arms.iter().enumerate() {
        if arms[..i].contains(a) {
            bail!(
                "invalid --algos/--presets: {}{} is listed twice; allowed: each arm once",
                a.algo.name(),
                a.preset
                    .as_ref()
                    .map(|p| format!("+{p}"))
                    .unwrap_or_default()
            );
        }
    }
    Ok(arms)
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
    /// Arms: algorithms, with or without a preset ([`arms`]).
    pub arms: Vec<Arm>,
    /// Tasks.
    pub tasks: Vec<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Base config text (TOML), applied before the overrides.
    pub base: Option<String>,
    /// Overrides applied to every run (`key.path`, value); one under an
    /// algorithm's table (`dac.target_kl`) to that algorithm's runs only.
    pub overrides: Vec<(String, Value)>,
    /// Root directory of the sweep.
    pub out: PathBuf,
}

/// The run directory of the cell with this config:
/// `<out>/<label>/<task>/seed<seed>`, the label being the algorithm or
/// `<algo>+<preset>` ([`RunConfig::label`]), so that cells of different
/// presets never share a directory.
pub fn cell_dir(out: &Path, config: &RunConfig) -> PathBuf {
    out.join(config.label())
        .join(&config.task)
        .join(format!("seed{}", config.trainer.seed))
}

impl Sweep {
    /// Resolves every cell's config (all errors surface before any run starts).
    pub fn cells(&self) -> Result<Vec<Cell>> {
        for (key, _) in &self.overrides {
            if let Some(algo) = override_algo(key)
                && !self.arms.iter().any(|a| a.algo == algo)
            {
                bail!(
                    "invalid override `{key}`: it is for {}, which no arm of the sweep runs; \
                     allowed: keys of the tables of {}",
                    algo.name(),
                    self.arms
                        .iter()
                        .map(|a| format!("[{}]", a.algo.name()))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
        let mut cells = Vec::new();
        for arm in &self.arms {
            for task in &self.tasks {
                for &seed in &self.seeds {
                    let mut o = vec![
                        ("algo".to_string(), Value::String(arm.algo.name().into())),
                        ("task".to_string(), Value::String(task.clone())),
                    ];
                    if let Some(p) = &arm.preset {
                        o.push(("preset".to_string(), Value::String(p.clone())));
                    }
                    o.extend(
                        self.overrides
                            .iter()
                            .filter(|(k, _)| override_algo(k).is_none_or(|a| a == arm.algo))
                            .cloned(),
                    );
                    o.push(("trainer.seed".into(), Value::Integer(seed as i64)));
                    let config = RunConfig::resolve(self.base.as_deref(), &o)?;
                    let dir = cell_dir(&self.out, &config);
                    cells.push(Cell { config, dir });
                }
            }
        }
        Ok(cells)
    }
}

/// The algorithm whose table an override key is under (`dac.target_kl`:
/// DAC), so that a grid mixing algorithms applies it to that one only.
pub fn override_algo(key: &str) -> Option<Algo> {
    Algo::parse(key.split('.').next()?).ok()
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
    /// Stopped by SIGTERM or SIGUSR1 ([`crate::run::stop`]): checkpointed if it
    /// had started, not started otherwise; the next sweep resumes it.
    Interrupted,
    /// Its run directory is locked by another live process (a second
    /// `dac sweep run` worker on the same sweep): left to that one, not a
    /// failure.
    RunningElsewhere,
}

/// Runs the cells on `workers` threads; returns each cell's outcome in order.
/// Prints one line when a run starts and ends (unless `quiet`).
pub fn run(cells: &[Cell], workers: usize, quiet: bool) -> Result<Vec<Outcome>> {
    if workers == 0 {
        bail!("invalid --workers 0; allowed: an integer >= 1");
    }
    refuse_other_configs(cells)?;
    let configs: Vec<&RunConfig> = cells.iter().map(|c| &c.config).collect();
    crate::build::check_sweep_memory(&configs, workers)?;
    // `threads = "auto"` cells share the cores among the workers.
    crate::config::share_cores(workers.min(cells.len().max(1)));
    let queue: Mutex<VecDeque<usize>> = Mutex::new((0..cells.len()).collect());
    let outcomes: Mutex<Vec<Option<Outcome>>> =
        Mutex::new((0..cells.len()).map(|_| None).collect());
    let n = cells.len();
    let start = Instant::now();
    std::thread::scope(|s| -> Result<()> {
        for w in 0..workers.min(n.max(1)) {
            let spawned = std::thread::Builder::new().spawn_scoped(s, || {
                loop {
                    let Some(i) = queue.lock().expect("queue").pop_front() else {
                        break;
                    };
                    let c = &cells[i];
                    let name = format!(
                        "{}/{}/seed{}",
                        c.config.label(),
                        c.config.task,
                        c.config.trainer.seed
                    );
                    let outcome = run_cell(c, &name, i, n, quiet);
                    if !quiet {
                        report_cell(&outcome, &name, i, n, start);
                    }
                    outcomes.lock().expect("outcomes")[i] = Some(outcome);
                }
            });
            if let Err(e) = spawned {
                // The workers already started drain the queue; none is lost.
                if w == 0 {
                    bail!("spawning a sweep worker thread: {e}; allowed: fewer --workers");
                }
                eprintln!("warning: {w} of {workers} sweep workers started ({e})");
                break;
            }
        }
        Ok(())
    })?;
    Ok(outcomes
        .into_inner()
        .expect("outcomes")
        .into_iter()
        .map(|o| o.expect("every cell ran"))
        .collect())
}

/// Refuses a sweep whose output already holds, in a cell's directory, a run
/// of another config than the cell's.
fn refuse_other_configs(cells: &[Cell]) -> Result<()> {
    for c in cells {
        let rd = RunDir::new(&c.dir);
        if rd.config().exists() {
            let stored = rd.read_config()?;
            // Threads may differ (a cell first run on a cluster node with
            // more cores): they change how a run is computed, not what.
            if stored.key() != c.config.key() {
                bail!(
                    "{} holds a run with another config than this sweep's; \
                     use another --out or delete it",
                    c.dir.display()
                );
            }
        }
    }
    Ok(())
}

/// Trains (or resumes) cell `i` of `n`, named `name`, unless it is
/// complete, a signal asked the sweep to stop, or another process holds it.
fn run_cell(c: &Cell, name: &str, i: usize, n: usize, quiet: bool) -> Outcome {
    let rd = RunDir::new(&c.dir);
    if rd.is_complete() {
        Outcome::Skipped
    } else if crate::run::stop::requested() {
        Outcome::Interrupted
    } else if crate::run::lock::is_held(&c.dir) {
        Outcome::RunningElsewhere
    } else {
        if !quiet {
            outln!("[{:>4}/{n}] start {name}", i + 1);
        }
        let r = if rd.config().exists() {
            crate::run::resume::resume(&c.dir, None, None, Console::Quiet)
        } else {
            crate::run::training::train(&c.dir, c.config.clone(), Console::Quiet)
        };
        match r {
            Ok(s) => Outcome::Done(s),
            Err(e) if crate::run::stop::is_interrupted(&e) => Outcome::Interrupted,
            // Another worker took the cell between the
            // check above and this one's start, or has
            // finished it since.
            Err(_) if crate::run::lock::is_held(&c.dir) => Outcome::RunningElsewhere,
            Err(_) if rd.is_complete() => Outcome::Skipped,
            Err(e) => Outcome::Failed(format!("{e:#}")),
        }
    }
}

/// Prints the line of cell `i` of `n`'s outcome.
fn report_cell(outcome: &Outcome, name: &str, i: usize, n: usize, start: Instant) {
    let t = start.elapsed().as_secs_f64();
    match outcome {
        Outcome::Skipped => {
            outln!("[{:>4}/{n}] skip  {name} (complete)", i + 1)
        }
        Outcome::Done(s) => outln!(
            "[{:>4}/{n}] done  {name}: final eval {:.1}, {:.0} steps/s ({t:.0}s into the sweep)",
            i + 1,
            s.final_eval.unwrap_or(f64::NAN),
            s.steps_per_second
        ),
        Outcome::Failed(e) => outln!("[{:>4}/{n}] FAIL  {name}: {e}", i + 1),
        Outcome::RunningElsewhere => outln!(
            "[{:>4}/{n}] busy  {name} (running elsewhere: another dac process holds its lock)",
            i + 1
        ),
        Outcome::Interrupted => outln!(
            "[{:>4}/{n}] stop  {name} (signal; checkpointed where started, resumes on the next run)",
            i + 1
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(algos: &[Algo], overrides: Vec<(String, Value)>) -> Sweep {
        Sweep {
            arms: Arm::plain(algos),
            tasks: vec!["pendulum".into()],
            seeds: vec![0],
            base: None,
            overrides,
            out: PathBuf::from("unused"),
        }
    }

    #[test]
    fn an_algorithms_override_reaches_its_cells_only() {
        let o = vec![
            ("dac.target_kl".to_string(), Value::Float(0.1)),
            ("trainer.total_steps".to_string(), Value::Integer(77_777)),
        ];
        let cells = sweep(&[DAC, SAC], o.clone()).cells().unwrap();
        assert_eq!(cells.len(), 2);
        let dac = cells[0].config.agent_config::<dac_core::DacConfig>();
        assert_eq!(dac.unwrap().target_kl, 0.1);
        assert!(!cells[1].config.to_toml().contains("target_kl"));
        assert!(cells.iter().all(|c| c.config.trainer.total_steps == 77_777));
        // For an algorithm no arm runs, it is refused rather than dropped.
        let e = sweep(&[SAC], o).cells().unwrap_err().to_string();
        assert!(e.contains("`dac.target_kl`") && e.contains("[sac]"), "{e}");
    }
}
