//! `dac`: train and inspect Decoupled Actor-Critic agents from the shell.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use dac_core::config::{CommonConfig, DacConfig, SacConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::{ActionRepeat, Agent, Dac, Env, EvalRecord, Observer, Sac, Trainer, UpdateMetrics};
use dac_nn::Faer;
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(
    name = "dac",
    version,
    about = "Decoupled Actor-Critic on DeepMind Control tasks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train an agent on a task, with a progress bar.
    Train(TrainArgs),
    /// List the tasks with their observation and action sizes.
    Tasks,
}

#[derive(Clone, Copy, ValueEnum)]
enum Algo {
    Dac,
    Sac,
}

#[derive(Parser)]
struct TrainArgs {
    /// Task: `pendulum` (pure Rust, gym swing-up) or a DMC name such as `cheetah-run`.
    #[arg(long, default_value = "cheetah-run")]
    task: String,
    /// Algorithm.
    #[arg(long, value_enum, default_value = "dac")]
    algo: Algo,
    /// Agent steps to train for.
    #[arg(long, default_value_t = 1_000_000)]
    steps: u64,
    /// Uniform-random steps before learning (paper: 10,000).
    #[arg(long, default_value_t = 10_000)]
    initial_steps: u64,
    /// Gradient steps per agent step.
    #[arg(long, default_value_t = 3)]
    replay_ratio: usize,
    /// Evaluate every this many agent steps.
    #[arg(long, default_value_t = 10_000)]
    eval_every: u64,
    /// Episodes per evaluation.
    #[arg(long, default_value_t = 5)]
    eval_episodes: usize,
    /// Action repeat (default: 2 on DMC tasks, 1 on pendulum).
    #[arg(long)]
    action_repeat: Option<usize>,
    /// Hidden widths of actors and critics, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "256,256")]
    hidden: Vec<usize>,
    /// Minibatch size.
    #[arg(long, default_value_t = 256)]
    batch_size: usize,
    /// Seed of the run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Threads of the faer backend.
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

fn make_env(task: &str, seed: u64, repeat: usize) -> Result<ActionRepeat<Box<dyn Env + Send>>> {
    let env: Box<dyn Env + Send> = if task == "pendulum" {
        Box::new(Pendulum::new())
    } else {
        dac_env::make(task, seed).map_err(|e| anyhow::anyhow!("{e}"))?
    };
    ActionRepeat::new(env, repeat).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Drives the progress bar from the trainer's reports.
struct Progress {
    bar: ProgressBar,
    last_eval: Option<f64>,
    last_metrics: Option<UpdateMetrics>,
    divergences: usize,
}

impl Progress {
    /// Prints above the bar, or plainly when the bar is hidden (not a TTY).
    fn println(&self, line: String) {
        if self.bar.is_hidden() {
            println!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    fn message(&self) -> String {
        let eval = self
            .last_eval
            .map_or("-".to_string(), |r| format!("{r:.1}"));
        let mut msg = format!("eval {eval}");
        if let Some(m) = &self.last_metrics {
            msg += &format!(" | Q {:.1} alpha {:.3}", m.q_mean, m.alpha);
            if let (Some(b), Some(kl)) = (m.beta_ub, m.kl) {
                msg += &format!(" beta_ub {b:.2} KL {kl:.2}");
            }
        }
        if self.divergences > 0 {
            msg += &format!(" | diverged {}", self.divergences);
        }
        msg
    }
}

impl Observer for Progress {
    fn on_update(&mut self, step: u64, metrics: &UpdateMetrics) {
        if step % 1000 == 0 {
            self.last_metrics = Some(metrics.clone());
        }
    }
    fn on_step(&mut self, step: u64) {
        self.bar.set_position(step);
        if step % 1000 == 0 {
            self.bar.set_message(self.message());
        }
    }
    fn on_eval(&mut self, record: &EvalRecord) {
        self.last_eval = Some(record.mean);
        self.println(format!(
            "step {:>8}  eval return {:>8.2}",
            record.step, record.mean
        ));
        self.bar.set_message(self.message());
    }
    fn on_divergence(&mut self, step: u64, reason: &str) {
        self.divergences += 1;
        self.println(format!(
            "step {step}: environment diverged ({reason}); reset"
        ));
    }
}

fn train(args: TrainArgs) -> Result<()> {
    if args.threads == 0 {
        bail!("invalid --threads 0; allowed: an integer >= 1");
    }
    let repeat = args
        .action_repeat
        .unwrap_or(if args.task == "pendulum" { 1 } else { 2 });
    let env = make_env(&args.task, args.seed, repeat)?;
    let eval_env = make_env(&args.task, args.seed.wrapping_add(1), repeat)?;
    let (obs_dim, action_dim) = (env.observation_spec().dim, env.action_spec().dim());
    let common = CommonConfig {
        actor_hidden: args.hidden.clone(),
        critic_hidden: args.hidden.clone(),
        batch_size: args.batch_size,
        ..CommonConfig::default()
    };
    let backend = Faer::<f32>::new(args.threads);
    let agent: Box<dyn Agent> = match args.algo {
        Algo::Dac => {
            let config = DacConfig {
                common,
                ..DacConfig::default()
            }
            .check()?;
            Box::new(Dac::new(backend, config, obs_dim, action_dim, args.seed))
        }
        Algo::Sac => {
            let config = SacConfig {
                common: CommonConfig {
                    critic_layer_norm: false,
                    ..common
                },
            }
            .check()?;
            Box::new(Sac::new(backend, config, obs_dim, action_dim, args.seed))
        }
    };
    let config = TrainerConfig {
        total_steps: args.steps,
        initial_steps: args.initial_steps,
        replay_ratio: args.replay_ratio,
        eval_every: args.eval_every,
        eval_episodes: args.eval_episodes,
        seed: args.seed,
        ..TrainerConfig::default()
    }
    .check()?;
    let name = agent.name();
    let mut trainer =
        Trainer::new(config, agent, env, eval_env).context("setting up the trainer")?;
    let bar = ProgressBar::new(args.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, ETA {eta}) {msg}",
        )
        .expect("valid template"),
    );
    bar.println(format!(
        "training {name} on {} (obs {obs_dim}, action {action_dim}) for {} steps, seed {}",
        args.task, args.steps, args.seed
    ));
    let mut progress = Progress {
        bar,
        last_eval: None,
        last_metrics: None,
        divergences: 0,
    };
    let start = Instant::now();
    trainer.run(&mut progress)?;
    progress.bar.finish_with_message(progress.message());
    let best = trainer
        .eval_history()
        .iter()
        .map(|r| r.mean)
        .fold(f64::NEG_INFINITY, f64::max);
    println!(
        "done in {:.1}s; final eval {:.2}, best eval {:.2}",
        start.elapsed().as_secs_f64(),
        progress.last_eval.unwrap_or(f64::NAN),
        best
    );
    Ok(())
}

fn tasks() {
    println!("{:<26} {:>5} {:>7}", "task", "obs", "action");
    println!("{:<26} {:>5} {:>7}", "pendulum (pure Rust)", 3, 1);
    for t in dac_env::TASKS {
        println!("{:<26} {:>5} {:>7}", t.name, t.obs_dim, t.action_dim);
    }
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Train(args) => train(args),
        Command::Tasks => {
            tasks();
            Ok(())
        }
    }
}
