//! The `dac` command line, over whatever registry is installed: the `dac`
//! binary runs it on [`crate::Registry::builtin`], a user's binary on its
//! own ([`crate::Registry::main`]). Train, evaluate, resume, sweep,
//! aggregate and plot experiments from the shell; see `docs/cli.md`.

use crate::run::stop;
use anyhow::Result;
use clap::{Parser, Subcommand};

mod analysis;
mod args;
mod outcomes;
mod run;
mod sweep;
mod sweepfile_cmd;
mod tasks;

use analysis::{AggregateArgs, PlotArgs};
use run::{EvalArgs, RenderArgs, ResumeArgs, TrainArgs};
use sweep::SweepCmd;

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
        Command::Train(a) => run::train(*a),
        Command::Eval(a) => run::eval(a),
        Command::Render(a) => run::render_cmd(a),
        Command::Resume(a) => run::resume_cmd(a),
        Command::Sweep(c) => sweep::run(*c),
        Command::Aggregate(a) => analysis::aggregate_cmd(a),
        Command::Plot(a) => analysis::plot_cmd(a),
        Command::Tasks => {
            tasks::tasks();
            Ok(())
        }
    }
}
