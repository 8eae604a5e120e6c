//! The `dac` command line, over whatever registry is installed: the `dac`
//! binary runs it on [`crate::Registry::builtin`], a user's binary on its
//! own ([`crate::Registry::main`]). Train, evaluate, resume, sweep,
//! aggregate and plot experiments from the shell; see `docs/cli.md`.

use std::path::PathBuf;

use crate::algorithm::Algo;
use crate::analysis::aggregate::{self, Point};
use crate::analysis::plot;
use crate::build;
use crate::config::{BackendKind, RunConfig, Threads, parse_override};
use crate::run::logger::Console;
use crate::run::stop;
use crate::run::{evaluate, resume, training};
use crate::sweep::{self, Outcome, Sweep};
use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand};

mod sweepfile_cmd;
use crate::analysis::stats::Bootstrap;
use toml::Value;

#[derive(Parser)]
#[command(
    name = "dac",
    version,
    about = "Decoupled Actor-Critic on DeepMind Control tasks",
    // A repeated flag replaces the earlier value (`--steps 5 --steps 7` is
    // 7), as in most tools; only `--set` accumulates.
    args_override_self = true
)]
struct Cli {
    /// On an error, also print its backtrace (as RUST_BACKTRACE=full does).
    #[arg(short, long, global = true)]
    verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train one run into a run directory, with a progress bar.
    Train(Box<TrainArgs>),
    /// Evaluate a run's saved agent for some episodes.
    Eval(EvalArgs),
    /// Continue an interrupted run from its checkpoint.
    Resume(ResumeArgs),
    /// Play a run's evaluation policy and write the episodes as a GIF or MP4.
    Render(RenderArgs),
    /// Run a grid of algorithms (or presets) x tasks x seeds on a local worker
    /// pool; or, with a sweep file, plan, run, submit to Slurm or check one
    /// (`dac sweep plan|run|slurm|status FILE`, docs/cluster.md).
    Sweep(Box<SweepCmd>),
    /// RLiable statistics (IQM, mean, median, optimality gap, 95% CIs) over runs.
    Aggregate(AggregateArgs),
    /// PNG learning curves and the aggregate chart from `dac aggregate`'s output.
    Plot(PlotArgs),
    /// List the tasks with their observation and action sizes.
    Tasks,
}

/// Hyperparameter flags shared by `train` and `sweep`; each overrides the
/// config file. Any other key: `--set path.to.key=value`.
#[derive(Args, Default)]
struct HyperArgs {
    /// TOML config file (every key optional; see docs/cli.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Agent steps to train for (trainer.total_steps).
    #[arg(long)]
    steps: Option<u64>,
    /// Uniform-random steps before learning (trainer.initial_steps).
    #[arg(long)]
    initial_steps: Option<u64>,
    /// Gradient steps per agent step (trainer.replay_ratio).
    #[arg(long)]
    replay_ratio: Option<u64>,
    /// Evaluate every this many agent steps (trainer.eval_every).
    #[arg(long)]
    eval_every: Option<u64>,
    /// Episodes per evaluation (trainer.eval_episodes).
    #[arg(long)]
    eval_episodes: Option<u64>,
    /// Action repeat (default 2 on DMC tasks, 1 for BRO and on pendulum).
    #[arg(long)]
    action_repeat: Option<u64>,
    /// Hidden widths of actors and critics, comma-separated (repeating the
    /// flag replaces the widths, it does not add layers).
    #[arg(long, value_parser = parse_widths, value_name = "W1,W2,..")]
    hidden: Option<Widths>,
    /// Minibatch size.
    #[arg(long)]
    batch_size: Option<u64>,
    /// Threads of the backend: a count, or `auto` (default: the cores this
    /// process may run on, from its affinity mask and cgroup quota).
    #[arg(long, value_name = "N|auto")]
    threads: Option<Threads>,
    /// Tensor backend.
    #[arg(long, value_enum)]
    backend: Option<BackendKind>,
    /// Agent steps between checkpoints (0: never).
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Gradient steps between metrics.jsonl lines.
    #[arg(long)]
    metrics_every: Option<u64>,
    /// Agent steps between evaluation-episode videos (RUN_DIR/videos/
    /// `step<N>.gif`, 160x120, one episode; 0: none).
    #[arg(long)]
    video_every: Option<u64>,
    /// A named preset of the paper's settings (`sr-sac`, `sr-dac`,
    /// `dac-plus`, `released`, ...; see docs/cli.md), applied over the
    /// algorithm's defaults and under the config file and the other flags.
    #[arg(long)]
    preset: Option<String>,
    /// Any config key, e.g. `--set dac.common.learning_rate=1e-4` (`agent.`
    /// stands for the algorithm's table). Repeatable; applied last.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

/// The widths of `--hidden`: one value, so that a repeated flag replaces it.
#[derive(Clone, Debug)]
struct Widths(Vec<u64>);

fn parse_widths(s: &str) -> Result<Widths, String> {
    s.split(',')
        .map(|w| {
            w.parse::<u64>().map_err(|_| {
                format!("{w:?} is not a width; allowed: positive integers, e.g. 256,256")
            })
        })
        .collect::<Result<Vec<u64>, String>>()
        .map(Widths)
}

/// `--algo`'s values: the installed registry's algorithms, listed in
/// `--help` and in the error for any other name.
fn algo_parser() -> impl clap::builder::TypedValueParser<Value = Algo> {
    use clap::builder::TypedValueParser;
    let names: Vec<&'static str> = Algo::all().iter().map(|a| a.name()).collect();
    clap::builder::PossibleValuesParser::new(names)
        .map(|s| Algo::parse(&s).expect("a registered name"))
}

/// An integer flag's value as a TOML integer (at most `i64::MAX`, the
/// largest TOML holds), or an error naming the flag and the value typed:
/// never the negative number a cast would give.
fn int(flag: &str, x: u64) -> Result<Value> {
    match i64::try_from(x) {
        Ok(v) => Ok(Value::Integer(v)),
        Err(_) => bail!(
            "invalid {flag} {x}; allowed: an integer from 0 to {}",
            i64::MAX
        ),
    }
}

/// [`int`] of an optional flag.
fn opt_int(flag: &str, x: Option<u64>) -> Result<Option<Value>> {
    x.map(|x| int(flag, x)).transpose()
}

impl HyperArgs {
    fn overrides(&self) -> Result<Vec<(String, Value)>> {
        let mut o: Vec<(String, Value)> = Vec::new();
        let mut put = |k: &str, v: Option<Value>| {
            if let Some(v) = v {
                o.push((k.to_string(), v));
            }
        };
        put("preset", self.preset.clone().map(Value::String));
        put("trainer.total_steps", opt_int("--steps", self.steps)?);
        put(
            "trainer.initial_steps",
            opt_int("--initial-steps", self.initial_steps)?,
        );
        put(
            "trainer.replay_ratio",
            opt_int("--replay-ratio", self.replay_ratio)?,
        );
        put(
            "trainer.eval_every",
            opt_int("--eval-every", self.eval_every)?,
        );
        put(
            "trainer.eval_episodes",
            opt_int("--eval-episodes", self.eval_episodes)?,
        );
        put(
            "action_repeat",
            opt_int("--action-repeat", self.action_repeat)?,
        );
        put(
            "threads",
            self.threads
                .map(|t| Value::try_from(t).expect("threads is a TOML value")),
        );
        put(
            "checkpoint_every",
            opt_int("--checkpoint-every", self.checkpoint_every)?,
        );
        put(
            "metrics_every",
            opt_int("--metrics-every", self.metrics_every)?,
        );
        put("video_every", opt_int("--video-every", self.video_every)?);
        put(
            "backend",
            self.backend.map(|b| Value::String(b.name().into())),
        );
        let hidden = self
            .hidden
            .as_ref()
            .map(|h| {
                h.0.iter()
                    .map(|&w| int("--hidden", w))
                    .collect::<Result<Vec<Value>>>()
                    .map(Value::Array)
            })
            .transpose()?;
        put("agent.common.actor_hidden", hidden.clone());
        put("agent.common.critic_hidden", hidden);
        put(
            "agent.common.batch_size",
            opt_int("--batch-size", self.batch_size)?,
        );
        for s in &self.set {
            o.push(parse_override(s)?);
        }
        Ok(o)
    }

    fn base(&self) -> Result<Option<String>> {
        self.config
            .as_ref()
            .map(|p| {
                std::fs::read_to_string(p)
                    .map_err(|e| anyhow::anyhow!("reading {}: {e}", p.display()))
            })
            .transpose()
    }
}

#[derive(Args)]
struct TrainArgs {
    /// Task: `pendulum` (pure Rust, gym swing-up) or a DMC name such as
    /// `cheetah-run` (default: the config's, else cheetah-run).
    #[arg(long)]
    task: Option<String>,
    /// Algorithm (default: the config's, else dac).
    #[arg(long, value_parser = algo_parser())]
    algo: Option<Algo>,
    /// Seed of the run (trainer.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Run directory (default: runs/{algo}-{task}-seed{seed}, with -2, -3, ...
    /// appended when it exists).
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Print plain lines even on a terminal (no progress bar).
    #[arg(long)]
    plain: bool,
    /// Resolve the config and build the environments and the agent, print
    /// what would be trained, and stop (no run directory is written).
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    hyper: HyperArgs,
}

#[derive(Args)]
struct EvalArgs {
    /// Run directory holding agent.safetensors (or a checkpoint), or an agent file.
    run_dir: PathBuf,
    /// Episodes to run.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the evaluation environment.
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// Evaluate on another task of the same sizes.
    #[arg(long)]
    task: Option<String>,
    /// Evaluate on another backend (checkpoints are backend-independent).
    #[arg(long, value_enum)]
    backend: Option<BackendKind>,
}

#[derive(Args)]
struct RenderArgs {
    /// Run directory holding agent.safetensors (or a checkpoint).
    run_dir: PathBuf,
    /// Play this agent or checkpoint file instead of the run's own.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Episodes to play, one after another.
    #[arg(long, default_value_t = 1)]
    episodes: usize,
    /// Camera: a name or id of the model's cameras, or `free` (-1). Default:
    /// camera 0, the first in the model file (cheetah: side).
    #[arg(long, allow_hyphen_values = true)]
    camera: Option<String>,
    /// Frame width in pixels.
    #[arg(long, default_value_t = 320)]
    width: usize,
    /// Frame height in pixels.
    #[arg(long, default_value_t = 240)]
    height: usize,
    /// Output: FILE.gif, or FILE.mp4 (needs ffmpeg). Default: RUN_DIR/episode.gif.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seed of the first episode's initial state (episode i uses seed + i).
    #[arg(long, default_value_t = 12345)]
    seed: u64,
    /// End each episode after this many agent steps (default: its end).
    #[arg(long)]
    max_steps: Option<usize>,
}

#[derive(Args)]
struct ResumeArgs {
    /// Run directory of the interrupted run.
    run_dir: PathBuf,
    /// Resume from this checkpoint file instead of the run's own.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Extend the run to this many agent steps (raises trainer.total_steps;
    /// also continues a finished run that kept its checkpoint).
    #[arg(long)]
    steps: Option<u64>,
    /// Print plain lines even on a terminal (no progress bar).
    #[arg(long)]
    plain: bool,
}

/// `dac sweep`: the flag grid, or a sweep file's subcommand.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepCmd {
    #[command(subcommand)]
    file: Option<SweepFileCmd>,
    #[command(flatten)]
    grid: SweepArgs,
}

/// The subcommands of a sweep file (docs/cluster.md).
#[derive(Subcommand)]
enum SweepFileCmd {
    /// Print the number of cells of a sweep file and a table of them.
    Plan(SweepFileArgs),
    /// Run cells of a sweep file: all (on --workers), one (--index), a list,
    /// or a shard. Complete cells are skipped, interrupted ones resumed.
    Run(SweepRunArgs),
    /// Write an sbatch job-array script for a sweep file (and submit it).
    Slurm(SweepSlurmArgs),
    /// Complete / running / interrupted / missing cells, from the run
    /// directories alone, and the indices to resubmit.
    Status(SweepFileArgs),
}

#[derive(Args)]
struct SweepFileArgs {
    /// The sweep file (TOML; see docs/cluster.md).
    file: PathBuf,
    /// Root of the run directories, instead of the file's `out`.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct SweepRunArgs {
    #[command(flatten)]
    sweep: SweepFileArgs,
    /// Cells to run: `I`, `A..B` (B excluded), `A-B` (B included) or a
    /// comma list of these.
    #[arg(long, conflicts_with = "shard")]
    index: Option<String>,
    /// Run the cells `c` with `c % n == i` (`--shard i/n`), e.g. one shard
    /// per machine.
    #[arg(long, value_name = "i/n")]
    shard: Option<String>,
    /// Cells trained at once.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Backend threads of each cell started here (not part of a cell's key;
    /// default: the sweep file's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Refuse to run unless the plan's key is this (the Slurm script passes
    /// the key of the plan it was written for, so an edited sweep file
    /// cannot make its indices name other cells).
    #[arg(long, value_name = "KEY")]
    plan: Option<String>,
}

#[derive(Args)]
struct SweepSlurmArgs {
    #[command(flatten)]
    sweep: SweepFileArgs,
    /// sbatch --partition.
    #[arg(long)]
    partition: Option<String>,
    /// sbatch --time, the limit of one array task (`HH:MM:SS`, `D-HH:MM`).
    #[arg(long)]
    time: Option<String>,
    /// sbatch --cpus-per-task, also each cell's backend threads.
    #[arg(long, default_value_t = 1)]
    cpus_per_task: usize,
    /// sbatch --mem per array task (`4G`).
    #[arg(long)]
    mem: Option<String>,
    /// Array tasks running at once (the `%K` of --array).
    #[arg(long)]
    max_concurrent: Option<usize>,
    /// Cells per array task, run one after the other.
    #[arg(long, default_value_t = 1)]
    cells_per_task: usize,
    /// The cluster's MaxArraySize: an array needing task ids from it on is
    /// refused with the --cells-per-task that fits.
    #[arg(long, default_value_t = crate::sweep::slurm::DEFAULT_MAX_ARRAY_SIZE)]
    max_array_size: usize,
    /// sbatch --account.
    #[arg(long)]
    account: Option<String>,
    /// Another sbatch option, verbatim (repeatable), e.g. `--extra '--qos=long'`.
    #[arg(long, value_name = "SBATCH LINE", allow_hyphen_values = true)]
    extra: Vec<String>,
    /// Only the array tasks holding these cells (the indices `dac sweep
    /// status` prints to resubmit).
    #[arg(long, value_name = "INDICES")]
    only: Option<String>,
    /// Where to write the script (default: {out}/slurm/sweep.sbatch).
    #[arg(long)]
    script: Option<PathBuf>,
    /// Submit it with sbatch.
    #[arg(long)]
    submit: bool,
}

#[derive(Args)]
struct SweepArgs {
    /// Root directory; runs go to {out}/{algo}/{task}/seed{seed}, or
    /// {out}/{algo}+{preset}/{task}/seed{seed} for a cell with a preset.
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Algorithms, comma-separated (default: dac,sac; with --presets, the
    /// presets' algorithms).
    #[arg(long, value_parser = algo_parser(), value_delimiter = ',')]
    algos: Option<Vec<Algo>>,
    /// Presets as a grid axis, comma-separated: each preset is one arm of
    /// its own algorithm (`sr-sac,sr-dac`; `none`: the algorithms of
    /// --algos with their defaults, e.g. `--algos dac --presets
    /// none,minus-kl`). A preset of an algorithm missing from --algos is
    /// refused. `--preset P` alone is `--presets P`.
    #[arg(long, value_delimiter = ',')]
    presets: Vec<String>,
    /// Tasks, comma-separated (`all-dmc`: the ten Table 2 tasks; `table3`:
    /// the 17 of Table 3; `dog`: the four dog tasks).
    #[arg(long, value_delimiter = ',', required = true)]
    tasks: Vec<String>,
    /// Seeds: a count `N` (0..N), a range `A..B`, or a comma list.
    #[arg(long, default_value = "3")]
    seeds: String,
    /// Runs trained at once (one thread each).
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Resolve every cell's config, print the grid, and stop.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    hyper: HyperArgs,
}

#[derive(Args)]
struct AggregateArgs {
    /// Root directory of the runs (searched recursively), or a sweep file
    /// (its cells, grouped by --by; missing cells reported by index).
    root: PathBuf,
    /// With a sweep file: the axes whose values name a group (comma list of
    /// `arm`, `task`, `seed` or config keys such as `dac.target_kl`;
    /// default: the arm and every config axis).
    #[arg(long, value_delimiter = ',')]
    by: Vec<String>,
    /// With a sweep file: the root of its run directories, instead of its `out`.
    #[arg(long)]
    runs: Option<PathBuf>,
    /// Output folder (default: {root}/aggregate).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Returns are divided by this to give normalised scores (DMC: 1000).
    #[arg(long, default_value_t = 1000.0, allow_hyphen_values = true)]
    normalizer: f64,
    /// Bootstrap resamples of the scores (RLiable's default 50000).
    #[arg(long, default_value_t = 50_000)]
    resamples: usize,
    /// Bootstrap resamples at each point of the curves.
    #[arg(long, default_value_t = 2000)]
    curve_resamples: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where each run's score is read.
    #[arg(long, value_enum, default_value = "final")]
    point: Point,
    /// Include runs that have not finished.
    #[arg(long)]
    include_incomplete: bool,
    /// Put the curves and scores against environment steps (agent steps x
    /// each run's action repeat), to compare runs of different action repeat.
    #[arg(long)]
    env_steps: bool,
    /// Fail (and write nothing) when any run directory is excluded.
    #[arg(long)]
    strict: bool,
    /// Also draw the plots into the output folder.
    #[arg(long)]
    plot: bool,
}

#[derive(Args)]
struct PlotArgs {
    /// Folder written by `dac aggregate` (or a sweep root holding `aggregate/`).
    dir: PathBuf,
    /// Output folder of the PNGs (default: the aggregate folder).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw DAC's training dynamics instead (the paper's Figure 3: beta_ub,
    /// tau, KL / |A| against its target, Q_sigma / Q_mu) from the
    /// metrics.jsonl of every run under DIR (a run or a sweep root), averaged
    /// over seeds: writes dynamics.png and dynamics.csv (default into DIR).
    #[arg(long)]
    dynamics: bool,
}

fn console(plain: bool) -> Console {
    if plain {
        Console::Plain
    } else {
        Console::Interactive
    }
}

fn train(a: TrainArgs) -> Result<()> {
    let mut o = Vec::new();
    if let Some(t) = &a.task {
        o.push(("task".to_string(), Value::String(t.clone())));
    }
    if let Some(al) = a.algo {
        o.push(("algo".to_string(), Value::String(al.name().into())));
    }
    if let Some(s) = a.seed {
        o.push(("trainer.seed".to_string(), int("--seed", s)?));
    }
    o.extend(a.hyper.overrides()?);
    let config = RunConfig::resolve(a.hyper.base()?.as_deref(), &o)?;
    if config.metrics_every as u128 > config.gradient_steps() {
        eprintln!(
            "warning: metrics_every = {} is beyond the run's {} gradient steps: \
             metrics.jsonl will hold no line",
            config.metrics_every,
            config.gradient_steps()
        );
    }
    let t = &config.trainer;
    let late: Vec<String> = t
        .reset_steps
        .iter()
        .filter(|&&r| r > t.total_steps)
        .map(u64::to_string)
        .collect();
    if !late.is_empty() {
        // A preset's reset list on a shortened run: said, not refused.
        eprintln!(
            "warning: trainer.reset_steps {} are after the run's end (trainer.total_steps = {}): \
             those resets never happen",
            late.join(", "),
            t.total_steps
        );
    }
    if a.dry_run {
        let t = build::make_trainer(&config)?;
        outln!(
            "would train {} on {} (obs {}, action {}) for {} steps ({} warm-up), seed {}, backend {}",
            config.algo.name(),
            config.task,
            t.agent.obs_dim(),
            t.agent.action_dim(),
            config.trainer.total_steps,
            config.trainer.initial_steps,
            config.trainer.seed,
            config.backend.name()
        );
        let e = build::memory_estimate(&config, t.agent.obs_dim(), t.agent.action_dim());
        outln!(
            "memory: at least {}{}",
            e.describe(),
            build::machine_memory().map_or(String::new(), |m| format!(
                " of this machine's {}",
                build::gib(m.ram)
            ))
        );
        return Ok(());
    }
    let dir = match a.run_dir {
        Some(d) => d,
        None => {
            // A fresh default directory: repeating a command never collides.
            let base = format!(
                "{}-{}-seed{}",
                config.algo.name(),
                config.task,
                config.trainer.seed
            );
            let mut dir = PathBuf::from("runs").join(&base);
            let mut n = 2;
            while dir.exists() {
                dir = PathBuf::from("runs").join(format!("{base}-{n}"));
                n += 1;
            }
            dir
        }
    };
    training::train(&dir, config, console(a.plain))?;
    Ok(())
}

fn render_cmd(a: RenderArgs) -> Result<()> {
    let options = crate::render::RenderOptions {
        checkpoint: a.checkpoint,
        episodes: a.episodes,
        camera: a.camera,
        width: a.width,
        height: a.height,
        out: a.out,
        seed: a.seed,
        max_steps: a.max_steps,
    };
    let r = crate::render::render_run(&a.run_dir, &options)?;
    let returns: Vec<String> = r.returns.iter().map(|x| format!("{x:.2}")).collect();
    outln!(
        "wrote {}: {} frames of {}x{}, {:.3} s each; return {}",
        r.path.display(),
        r.frames,
        a.width,
        a.height,
        r.frame_seconds,
        returns.join(", ")
    );
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    let r = evaluate::evaluate(&a.run_dir, a.episodes, a.seed, a.task.as_deref(), a.backend)?;
    for (i, ret) in r.returns.iter().enumerate() {
        outln!("episode {i:>3}  return {ret:>9.2}");
    }
    let sd = (r.returns.iter().map(|x| (x - r.mean).powi(2)).sum::<f64>() / r.returns.len() as f64)
        .sqrt();
    outln!(
        "mean return {:.2} (std {sd:.2}) over {} episodes",
        r.mean,
        r.returns.len()
    );
    Ok(())
}

/// Parses `N` (0..N), `A..B` or `a,b,c`; every seed at most `i64::MAX`
/// (what a config's TOML holds).
fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let seeds = parse_seed_list(s)?;
    if let Some(big) = seeds.iter().find(|&&x| i64::try_from(x).is_err()) {
        bail!(
            "invalid --seeds {s:?}: seed {big} is too large; allowed: seeds from 0 to {}",
            i64::MAX
        );
    }
    Ok(seeds)
}

fn parse_seed_list(s: &str) -> Result<Vec<u64>> {
    let bad = || {
        anyhow::anyhow!(
            "invalid --seeds {s:?}; allowed: N, A..B or a,b,c, at most {MAX_SEEDS} seeds"
        )
    };
    if let Some((a, b)) = s.split_once("..") {
        let (a, b): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if a >= b || b - a > MAX_SEEDS {
            return Err(bad());
        }
        return Ok((a..b).collect());
    }
    if s.contains(',') {
        return s
            .split(',')
            .map(|x| x.trim().parse().map_err(|_| bad()))
            .collect();
    }
    let n: u64 = s.parse().map_err(|_| bad())?;
    if n == 0 || n > MAX_SEEDS {
        return Err(bad());
    }
    Ok((0..n).collect())
}

/// The most seeds of one `--seeds` (a grid larger than any experiment).
const MAX_SEEDS: u64 = 100_000;

fn sweep_cmd(a: SweepArgs) -> Result<()> {
    let tasks: Vec<String> = a
        .tasks
        .iter()
        .flat_map(|t| {
            crate::sweep::task_set(t)
                .map(|set| set.iter().map(|s| s.to_string()).collect())
                .unwrap_or_else(|| vec![t.clone()])
        })
        .collect();
    let mut hyper = a.hyper;
    let presets = match hyper.preset.take() {
        None => a.presets,
        Some(p) if a.presets.is_empty() => vec![p],
        Some(p) => bail!(
            "invalid --preset {p:?} with --presets {}; allowed: one of the two (add it to --presets)",
            a.presets.join(",")
        ),
    };
    let s = Sweep {
        arms: sweep::arms(a.algos.as_deref(), &presets)?,
        tasks,
        seeds: parse_seeds(&a.seeds)?,
        base: hyper.base()?,
        overrides: hyper.overrides()?,
        out: a.out.expect("clap requires --out"),
    };
    let cells = s.cells()?;
    outln!(
        "sweep: {} runs ({} arms x {} tasks x {} seeds) on {} workers into {}",
        cells.len(),
        s.arms.len(),
        s.tasks.len(),
        s.seeds.len(),
        a.workers,
        s.out.display()
    );
    if a.dry_run {
        let configs: Vec<&RunConfig> = cells.iter().map(|c| &c.config).collect();
        let peak = build::check_sweep_memory(&configs, a.workers)?;
        outln!(
            "memory: at least {peak} bytes, {} for the {} largest cells at once",
            build::gib(peak),
            a.workers.min(cells.len())
        );
        return Ok(());
    }
    let outcomes = sweep::run(&cells, a.workers, false)?;
    report_outcomes(&outcomes)
}

/// Prints the tally of a sweep and fails if any cell failed (or, with
/// the requeue status, was stopped by a signal). A cell running elsewhere
/// (locked by another live process) is not a failure of this worker.
fn report_outcomes(outcomes: &[Outcome]) -> Result<()> {
    let count = |f: fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    let failed = count(|o| matches!(o, Outcome::Failed(_)));
    let skipped = count(|o| matches!(o, Outcome::Skipped));
    let stopped = count(|o| matches!(o, Outcome::Interrupted));
    let elsewhere = count(|o| matches!(o, Outcome::RunningElsewhere));
    let trained = outcomes.len() - skipped - failed - stopped - elsewhere;
    let busy = if elsewhere > 0 {
        format!(", {elsewhere} running elsewhere (locked by another dac process)")
    } else {
        String::new()
    };
    if stopped > 0 {
        outln!(
            "sweep stopped by a signal: {trained} trained, {skipped} skipped (complete), {failed} failed{busy}, \
             {stopped} stopped (run the same command again to resume them)"
        );
    } else {
        outln!(
            "sweep finished: {trained} trained, {skipped} skipped (complete), {failed} failed{busy}"
        );
    }
    if failed > 0 {
        bail!("{failed} runs failed");
    }
    interrupted_error(outcomes)
}

/// An [`stop::Interrupted`] error when any cell was stopped by a signal,
/// so that the process exits with [`stop::EXIT_REQUEUE`].
fn interrupted_error(outcomes: &[Outcome]) -> Result<()> {
    let n = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Interrupted))
        .count();
    if n > 0 {
        return Err(anyhow::Error::new(stop::Interrupted { step: None })
            .context(format!("{n} cells stopped by a signal")));
    }
    Ok(())
}

fn aggregate_cmd(a: AggregateArgs) -> Result<()> {
    let options = aggregate::Options {
        normalizer: a.normalizer,
        bootstrap: Bootstrap {
            resamples: a.resamples,
            confidence: 0.95,
            seed: a.seed,
        },
        curve_resamples: a.curve_resamples,
        point: a.point,
        include_incomplete: a.include_incomplete,
        env_steps: a.env_steps,
    };
    options.check()?;
    let (found, default_out) = if a.root.is_file() {
        sweepfile_cmd::find_cells(&a.root, a.runs.as_deref(), &a.by, a.include_incomplete)?
    } else {
        if !a.by.is_empty() || a.runs.is_some() {
            bail!(
                "--by and --runs need a sweep file as the root; {} is a folder",
                a.root.display()
            );
        }
        (
            aggregate::find_runs(&a.root, a.include_incomplete)?,
            a.root.join("aggregate"),
        )
    };
    if !found.excluded.is_empty() {
        outln!("excluded {} run directories:", found.excluded.len());
        for x in &found.excluded {
            outln!("  {}: {}", x.dir.display(), x.reason);
        }
        if a.strict {
            bail!(
                "{} run directories excluded (listed above); --strict aggregates all or nothing",
                found.excluded.len()
            );
        }
    }
    let counts = found.counts();
    outln!(
        "aggregating {} runs: {}",
        found.runs.len(),
        counts
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let report = aggregate::aggregate(&found.runs, &options)?;
    for n in &report.notes {
        outln!("note: {n}");
    }
    let out = a.out.unwrap_or(default_out);
    aggregate::write(&report, &out)?;
    outln!(
        "{:<6} {:<16} {:>9} {:>20}",
        "algo",
        "metric",
        "value",
        "95% CI"
    );
    for r in &report.aggregate {
        outln!(
            "{:<6} {:<16} {:>9.4} {:>20}",
            r.algo,
            r.metric,
            r.value,
            format!("[{:.4}, {:.4}]", r.ci_low, r.ci_high)
        );
    }
    for (algo, s) in &report.algos {
        if let Some(m) = &s.max_average {
            outln!(
                "{algo}: max average performance {:.4} at step {} ({} runs, {} tasks; scores read at step {})",
                m.score,
                m.step,
                s.runs,
                s.tasks.len(),
                s.score_step
            );
        }
    }
    outln!("wrote {}", out.display());
    if a.plot {
        for p in plot::all(&out, &out)? {
            outln!("wrote {}", p.display());
        }
    }
    Ok(())
}

fn plot_cmd(a: PlotArgs) -> Result<()> {
    if a.dynamics {
        let out = a.out.unwrap_or_else(|| a.dir.clone());
        let d = crate::analysis::dynamics::collect(&a.dir)?;
        std::fs::create_dir_all(&out)?;
        crate::analysis::dynamics::write_csv(&d, &out.join("dynamics.csv"))?;
        crate::analysis::plot::dynamics_png(&d, &out.join("dynamics.png"))?;
        outln!(
            "wrote {} and {}",
            out.join("dynamics.png").display(),
            out.join("dynamics.csv").display()
        );
        return Ok(());
    }
    let dir = if a.dir.join("curves.csv").exists() {
        a.dir.clone()
    } else {
        a.dir.join("aggregate")
    };
    let out = a.out.unwrap_or_else(|| dir.clone());
    for p in plot::all(&dir, &out)? {
        outln!("wrote {}", p.display());
    }
    Ok(())
}

fn tasks() {
    outln!("{:<26} {:>5} {:>7}  paper set", "task", "obs", "action");
    outln!("{:<26} {:>5} {:>7}  -", "pendulum (pure Rust)", 3, 1);
    for e in crate::registry::current().envs() {
        match (e.factory)(0) {
            Ok(env) => outln!(
                "{:<26} {:>5} {:>7}  (registered)",
                e.name,
                env.observation_spec().dim,
                env.action_spec().dim()
            ),
            Err(err) => outln!("{:<26} cannot be built: {err:#}", e.name),
        }
    }
    for t in dac_env::TASKS {
        outln!(
            "{:<26} {:>5} {:>7}  {}",
            t.name,
            t.obs_dim,
            t.action_dim,
            t.sets_label()
        );
    }
    outln!();
    for (alias, name) in dac_env::ALIASES {
        outln!("alias: {alias} = {name}");
    }
    outln!(
        "variants: TASK@key=value[,key=value], keys {} (e.g. cheetah-run@reward_scale=10, \
         cheetah-run@reward_noise=0.5)",
        dac_env::variants::VARIANT_KEYS.join(", ")
    );
    outln!("task sets for --tasks: all-dmc (Table 2), table3, dog");
}

/// Keeps glibc from handing every large tensor fresh pages from the OS.
/// candle allocates a new buffer per op; with glibc's defaults each
/// 256 KiB+ tensor is an mmap and page faults dominate its element-wise ops
/// (docs/backends.md). faer's hot loop allocates nothing, so this only
/// matters for `--backend candle`, and costs the faer path nothing.
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only adjusts glibc's malloc parameters; it is called
    // before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}

/// candle's CPU ops run on rayon's global pool. On two shared cores its
/// threads contend with each other and with other processes (3.6x slower
/// under load, measured on pendulum); one thread unless `RAYON_NUM_THREADS`
/// says otherwise. faer uses its own threads (`--threads`).
fn limit_candle_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // Fails only if a global pool already exists, which is then kept.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build_global();
    }
}

/// Runs the command; an error is printed as one message (its causes joined
/// by `: `). Errors here are the user's (bad input, a missing file); bugs
/// panic and keep Rust's panic output. The backtrace anyhow captured under
/// RUST_BACKTRACE=1 (which many shells export) is shown only with `-v` or
/// RUST_BACKTRACE=full.
impl crate::Registry {
    /// Installs this registry and runs the `dac` command line over it (what
    /// a user's own binary calls from `main`; see
    /// `examples/custom_runner.rs`).
    pub fn main(self) -> std::process::ExitCode {
        if let Err(e) = self.install() {
            eprintln!("error: {e:#}");
            return std::process::ExitCode::FAILURE;
        }
        main()
    }
}

/// The `dac` command line over the installed registry (the built-in one if
/// none was installed).
pub fn main() -> std::process::ExitCode {
    tune_allocator();
    limit_candle_threads();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return parse_error(e),
    };
    let verbose = cli.verbose || std::env::var("RUST_BACKTRACE").is_ok_and(|v| v == "full");
    if matches!(
        cli.command,
        Command::Train(_) | Command::Resume(_) | Command::Sweep(_)
    ) && let Err(e) = stop::install()
    {
        eprintln!("error: installing the SIGTERM/SIGUSR1 handlers: {e}");
        return std::process::ExitCode::FAILURE;
    }
    match run_command(cli.command).and_then(|()| crate::output::finish()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if stop::is_interrupted(&e) => {
            eprintln!("{e:#}");
            std::process::ExitCode::from(stop::EXIT_REQUEUE)
        }
        Err(e) => {
            if verbose {
                eprintln!("error: {e:?}");
            } else {
                eprintln!("error: {e:#}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}

/// A command line clap refused: `--help` and `--version` print as usual
/// (exit 0); an error is one line, `error: ...` with clap's tip joined on,
/// and exit code 1, as every other user error.
fn parse_error(e: clap::Error) -> std::process::ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            return std::process::ExitCode::SUCCESS;
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            eprint!("{}", e.render());
            return std::process::ExitCode::FAILURE;
        }
        _ => {}
    }
    let text = e.render().to_string();
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let mut msg = lines
        .next()
        .unwrap_or("error: invalid arguments")
        .to_string();
    let tips: Vec<&str> = lines
        .filter(|l| l.starts_with("[possible values:"))
        .chain(
            text.lines()
                .map(str::trim)
                .filter_map(|l| l.strip_prefix("tip: ")),
        )
        .collect();
    if !tips.is_empty() {
        msg += &format!(" ({})", tips.join("; "));
    }
    msg += "; see --help";
    eprintln!("{msg}");
    std::process::ExitCode::FAILURE
}

fn run_command(command: Command) -> Result<()> {
    match command {
        Command::Train(a) => train(*a),
        Command::Eval(a) => eval(a),
        Command::Render(a) => render_cmd(a),
        Command::Resume(a) => {
            resume::resume(
                &a.run_dir,
                a.checkpoint.as_deref(),
                a.steps,
                console(a.plain),
            )?;
            Ok(())
        }
        Command::Sweep(c) => match *c {
            SweepCmd { file: None, grid } => sweep_cmd(grid),
            SweepCmd { file: Some(f), .. } => sweepfile_cmd::run(f),
        },
        Command::Aggregate(a) => aggregate_cmd(a),
        Command::Plot(a) => plot_cmd(a),
        Command::Tasks => {
            tasks();
            Ok(())
        }
    }
}
