//! The reproduction examples' shared driver (figure1a, figure1b, figure4):
//! a grid of arms (algorithm, preset) x tasks x seeds with the protocol's
//! trainer settings, run as a resumable sweep (one run directory per cell;
//! rerun the same command after an interruption), aggregated with RLiable
//! statistics (`dac aggregate`'s code) and drawn (`dac plot`'s code). Each
//! arm is scored at its max-average step (the paper's App. G.1: average
//! over seeds and tasks, then the best evaluation point); `--point final`
//! scores the last evaluation instead.

use std::path::PathBuf;
use std::time::Instant;

use dac_run::analysis::aggregate::{self, Options, Point};
use dac_run::analysis::plot;
use dac_run::sweep::{self, Arm, Outcome, Sweep};
use toml::Value;

/// One figure's grid and settings.
pub struct Protocol {
    /// Names the output picture `<out>/<figure>.png`.
    pub figure: &'static str,
    /// The arms compared.
    pub arms: Vec<Arm>,
    /// DMC task names.
    pub tasks: Vec<String>,
    /// Seeds 0..seeds.
    pub seeds: u64,
    /// Agent steps per run.
    pub steps: u64,
    /// Uniform-random warm-up steps.
    pub initial: u64,
    /// Gradient steps per agent step (set only where the protocol fixes
    /// it; a preset's own replay ratio is kept otherwise).
    pub replay_ratio: Option<u64>,
    /// Evaluation period and episodes.
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: u64,
    /// Agent steps between checkpoints (an interrupted run resumes from
    /// its last one).
    pub checkpoint_every: u64,
    /// Further config overrides (`key = value`, as `--set`).
    pub extra: Vec<(String, Value)>,
    /// Overrides for single arms, `(arm index, key, value)`, applied after
    /// `extra` (e.g. agent steps for an arm with another action repeat).
    pub per_arm: Vec<(usize, String, Value)>,
    /// Aggregate and draw against environment steps (agent steps x action
    /// repeat) instead of agent steps, for arms of different action repeat.
    pub env_steps: bool,
}

/// The command line every reproduction example shares.
pub struct Args {
    /// `--scale`: the sizing (`full`, `two-hour` or `one-hour`, `tiny`;
    /// each example names its own).
    pub scale: String,
    /// `--out` (default `runs/<figure>-<scale>`).
    pub out: Option<PathBuf>,
    /// `--workers`: runs at a time (one core each).
    pub workers: usize,
    /// `--resamples`: bootstrap resamples.
    pub resamples: usize,
    /// `--list`: print the plan and exit.
    pub list: bool,
    /// `--point max-average|final`: where each arm's scores are read
    /// (default the paper's max-average step).
    pub point: Point,
    /// Flags the example handles itself, `(flag, value)`.
    pub other: Vec<(String, String)>,
}

impl Args {
    /// Parses `--scale S --out DIR --workers N --resamples N --point
    /// max-average|final --list` and the example's own flags `own` (each
    /// taking one value); a flag of `renamed` (`(old, new)`, and
    /// `--preset`, now `--scale`) is an error that names its new spelling;
    /// anything else prints `usage` and exits with status 2.
    #[allow(dead_code)] // the bro example scores at its last evaluation
    pub fn parse(default_scale: &str, own: &[&str], renamed: &[(&str, &str)], usage: &str) -> Args {
        Self::parse_scored(default_scale, Point::MaxAverage, own, renamed, usage)
    }

    /// [`Self::parse`] with another default for `--point` (an example
    /// whose source scores at the end of the run).
    pub fn parse_scored(
        default_scale: &str,
        point: Point,
        own: &[&str],
        renamed: &[(&str, &str)],
        usage: &str,
    ) -> Args {
        let fail = || -> ! {
            eprintln!("usage: {usage}");
            std::process::exit(2)
        };
        let mut a = Args {
            scale: default_scale.to_string(),
            out: None,
            workers: 2,
            resamples: 50_000,
            list: false,
            point,
            other: Vec::new(),
        };
        let mut args = std::env::args().skip(1);
        while let Some(flag) = args.next() {
            let old = [("--preset", "--scale")]
                .iter()
                .chain(renamed)
                .find(|(o, _)| *o == flag);
            if let Some((old, new)) = old {
                eprintln!("{old} is now {new}\nusage: {usage}");
                std::process::exit(2);
            }
            if flag == "--list" {
                a.list = true;
                continue;
            }
            let val = args.next().unwrap_or_else(|| fail());
            match flag.as_str() {
                "--scale" => a.scale = val,
                "--out" => a.out = Some(PathBuf::from(val)),
                "--workers" => a.workers = val.parse().unwrap_or_else(|_| fail()),
                "--resamples" => a.resamples = val.parse().unwrap_or_else(|_| fail()),
                "--point" => {
                    a.point = match val.as_str() {
                        "max-average" => Point::MaxAverage,
                        "final" => Point::Final,
                        _ => fail(),
                    }
                }
                f if own.contains(&f) => a.other.push((flag, val)),
                _ => fail(),
            }
        }
        a
    }

    /// The value of one of the example's own flags.
    #[allow(dead_code)] // not every example has flags of its own
    pub fn get(&self, flag: &str) -> Option<&str> {
        self.other
            .iter()
            .rev()
            .find(|(f, _)| f == flag)
            .map(|(_, v)| v.as_str())
    }
}

impl Protocol {
    /// The sweeps of this protocol into `out`: one per arm when arms have
    /// their own overrides, else one.
    fn sweeps(&self, out: PathBuf) -> Vec<Sweep> {
        let int = |x: u64| Value::Integer(x as i64);
        let mut overrides = vec![
            ("trainer.total_steps".to_string(), int(self.steps)),
            ("trainer.initial_steps".to_string(), int(self.initial)),
            ("trainer.eval_every".to_string(), int(self.eval_every)),
            ("trainer.eval_episodes".to_string(), int(self.eval_episodes)),
            ("checkpoint_every".to_string(), int(self.checkpoint_every)),
            ("threads".to_string(), int(1)),
        ];
        if let Some(r) = self.replay_ratio {
            overrides.push(("trainer.replay_ratio".to_string(), int(r)));
        }
        overrides.extend(self.extra.iter().cloned());
        let sweep = |arms: Vec<Arm>, overrides: Vec<(String, Value)>| Sweep {
            arms,
            tasks: self.tasks.clone(),
            seeds: (0..self.seeds).collect(),
            base: None,
            overrides,
            out: out.clone(),
        };
        if self.per_arm.is_empty() {
            return vec![sweep(self.arms.clone(), overrides)];
        }
        // Split into one sweep per arm: an override under an algorithm's
        // table goes to that algorithm's arms only (one for an algorithm no
        // arm runs is still refused, by the first sweep's `cells`).
        (0..self.arms.len())
            .map(|i| {
                let mut o: Vec<_> = overrides
                    .iter()
                    .filter(|(k, _)| match sweep::override_algo(k) {
                        Some(a) => a == self.arms[i].algo || !self.arms.iter().any(|x| x.algo == a),
                        None => true,
                    })
                    .cloned()
                    .collect();
                for (arm, k, v) in &self.per_arm {
                    if *arm == i {
                        o.push((k.clone(), v.clone()));
                    }
                }
                sweep(vec![self.arms[i].clone()], o)
            })
            .collect()
    }

    /// Plans (and with `--list` only prints) the grid, runs it, aggregates
    /// every run under the output directory and draws the figure.
    /// `--override KEY=VALUE` flags (a `dac train --set`; one under an
    /// algorithm's table reaches that algorithm's runs only) come last, over
    /// the protocol's settings. Returns the output directory (`None` after
    /// `--list`).
    pub fn run(mut self, args: &Args) -> anyhow::Result<Option<PathBuf>> {
        for (flag, kv) in &args.other {
            if flag == "--override" {
                self.extra.push(dac_run::config::parse_override(kv)?);
            }
        }
        let fig = self.figure;
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("runs/{fig}-{}", args.scale)));
        let sweeps = self.sweeps(out.clone());
        let mut cells = Vec::new();
        for s in &sweeps {
            cells.extend(s.cells()?);
        }
        println!(
            "{fig} scale {}: {} runs ({} tasks x {} seeds x {} arms), {}, \
             {} workers -> {}",
            args.scale,
            cells.len(),
            self.tasks.len(),
            self.seeds,
            self.arms.len(),
            if self.per_arm.is_empty() {
                format!("{} steps each", self.steps)
            } else {
                "steps per arm (--list)".to_string()
            },
            args.workers,
            out.display()
        );
        if args.list {
            self.print_list(&sweeps);
            return Ok(None);
        }
        run_cells(&cells, args.workers)?;
        self.aggregate_and_draw(args, &out)?;
        Ok(Some(out))
    }

    /// `--list`: the arms, the tasks and each sweep's overrides.
    fn print_list(&self, sweeps: &[Sweep]) {
        let arms: Vec<String> = self.arms.iter().map(arm_name).collect();
        println!("  arms: {}", arms.join(", "));
        println!("  tasks: {}", self.tasks.join(", "));
        for (s, arm) in sweeps.iter().zip(&arms) {
            if sweeps.len() > 1 {
                println!("  {arm}:");
            }
            for (k, v) in &s.overrides {
                println!("  {k} = {v}");
            }
        }
    }

    /// Aggregates every run under `out` (RLiable statistics, at `--point`),
    /// draws the figure and prints the scores.
    fn aggregate_and_draw(&self, args: &Args, out: &std::path::Path) -> anyhow::Result<()> {
        let found = aggregate::find_runs(out, false)?;
        if let Some(x) = found.excluded.first() {
            anyhow::bail!(
                "{} runs unusable; first: {}: {}",
                found.excluded.len(),
                x.dir.display(),
                x.reason
            );
        }
        let mut options = Options::default();
        options.bootstrap.resamples = args.resamples;
        options.env_steps = self.env_steps;
        options.point = args.point;
        let report = aggregate::aggregate(&found.runs, &options)?;
        let agg = out.join("aggregate");
        aggregate::write(&report, &agg)?;
        plot::all(&agg, &agg)?;
        let picture = out.join(format!("{}.png", self.figure));
        std::fs::copy(agg.join("curves_all_mean.png"), &picture)?;
        for r in &report.aggregate {
            println!(
                "{:<22} {:<15} {:>7.4}  95% CI [{:.4}, {:.4}]",
                r.algo, r.metric, r.value, r.ci_low, r.ci_high
            );
        }
        for (algo, s) in &report.algos {
            if let Some(m) = &s.max_average {
                println!(
                    "{algo}: max average performance {:.4} (normalised) at step {}",
                    m.score, m.step
                );
            }
        }
        println!(
            "scores read {}",
            match args.point {
                Point::MaxAverage => "at each arm's max-average step (App. G.1)",
                Point::Final => "at each arm's last evaluation (--point final)",
            }
        );
        println!("wrote {} and {}", agg.display(), picture.display());
        Ok(())
    }
}

/// Runs the grid's cells on `workers` workers; an error names how many
/// failed and the first one's reason.
fn run_cells(cells: &[sweep::Cell], workers: usize) -> anyhow::Result<()> {
    let start = Instant::now();
    let outcomes = sweep::run(cells, workers, false)?;
    let failed: Vec<_> = outcomes
        .iter()
        .filter_map(|o| match o {
            Outcome::Failed(e) => Some(e),
            _ => None,
        })
        .collect();
    if !failed.is_empty() {
        anyhow::bail!("{} runs failed; first: {}", failed.len(), failed[0]);
    }
    println!("sweep took {:.0}s", start.elapsed().as_secs_f64());
    Ok(())
}

/// An arm as its run directories name it: `dac`, `dac+minus-kl`.
pub fn arm_name(arm: &Arm) -> String {
    match &arm.preset {
        Some(p) => format!("{}+{p}", arm.algo.name()),
        None => arm.algo.name().to_string(),
    }
}
