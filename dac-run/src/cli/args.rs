//! The flags `train` and `sweep` share ([`HyperArgs`]) and the parsing of
//! flag values: widths, algorithm names, integers as TOML values.

use std::path::PathBuf;

use crate::config::{BackendKind, Threads, parse_override};
use crate::registry::algorithm::Algo;
use crate::run::logger::Console;
use anyhow::{Result, bail};
use clap::Args;
use toml::Value;

/// Hyperparameter flags shared by `train` and `sweep`; each overrides the
/// config file. Any other key: `--set path.to.key=value`.
#[derive(Args, Default)]
pub(super) struct HyperArgs {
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
    pub(super) preset: Option<String>,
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
pub(super) fn algo_parser() -> impl clap::builder::TypedValueParser<Value = Algo> {
    use clap::builder::TypedValueParser;
    let names: Vec<&'static str> = Algo::all().iter().map(|a| a.name()).collect();
    clap::builder::PossibleValuesParser::new(names)
        .map(|s| Algo::parse(&s).expect("a registered name"))
}

/// An integer flag's value as a TOML integer (at most `i64::MAX`, the
/// largest TOML holds), or an error naming the flag and the value typed:
/// never the negative number a cast would give.
pub(super) fn int(flag: &str, x: u64) -> Result<Value> {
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
    pub(super) fn overrides(&self) -> Result<Vec<(String, Value)>> {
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

    pub(super) fn base(&self) -> Result<Option<String>> {
        self.config
            .as_ref()
            .map(|p| {
                std::fs::read_to_string(p)
                    .map_err(|e| anyhow::anyhow!("reading {}: {e}", p.display()))
            })
            .transpose()
    }
}

pub(super) fn console(plain: bool) -> Console {
    if plain {
        Console::Plain
    } else {
        Console::Interactive
    }
}
