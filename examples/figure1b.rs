//! The paper's Figure 1b (and 6b): the high replay regime. SR-SAC, SR-DAC,
//! SR-OAC and SR-TOP at 15 gradient steps per environment step with
//! full-parameter resets at 50k and every 250k steps (SR-DAC also copies
//! pi_o at 25k, 125k, 375k, 625k and 875k), 10^6 steps, the ten Table 2
//! tasks, 10 seeds: the `sr-*` presets of docs/cli.md.
//!
//! ```text
//! cargo run --release --example figure1b -- --scale two-hour --out runs/figure1b-2h
//! cargo run --release --example figure1b -- --scale full --out runs/figure1b --workers 2
//! cargo run --release --example figure1b -- --scale tiny --list
//! ```
//!
//! Scales (`--scale`, docs/reproduction.md):
//! - `full`: the paper's protocol, 400 runs of 10^6 steps;
//! - `two-hour`: the four arms on cheetah-run, 2 seeds, 20k steps (5k
//!   warm-up), evaluation every 2.5k with 5 episodes: 8 runs, sized to two
//!   hours on 2 cores. So that the regime's mechanisms happen inside the
//!   budget, the schedule is scaled down: one reset half-way through the
//!   learning steps, at 12.5k (the paper's first at 50k), and SR-DAC's
//!   copies half-way to it and half-way from it to the end, at 8.75k and
//!   16.25k;
//! - `tiny`: the four arms on pendulum-swingup, 1 seed, 1,000 steps with a
//!   reset at 600, to check the pipeline.
//!
//! `--presets` replaces the arms (e.g. `--presets sr-sac,sr-dac,redq`).
//! Writes `<out>/<algo>+<preset>/...` run directories, `<out>/aggregate/`
//! and `<out>/figure1b.png`.

mod protocol;

use dac_run::registry;
use dac_run::registry::algorithms::DAC;
use dac_run::sweep::{self, TABLE2};
use protocol::{Args, Protocol};
use toml::Value;

/// A preset's grid and schedule.
struct Plan {
    tasks: Vec<&'static str>,
    seeds: u64,
    steps: u64,
    initial: u64,
    eval_every: u64,
    eval_episodes: u64,
    /// Reset steps and SR-DAC's copy steps, where they differ from the
    /// presets' (the paper's) lists.
    schedule: Option<(Vec<i64>, Vec<i64>)>,
}

const USAGE: &str = "figure1b [--scale full|two-hour|tiny] [--presets P,Q] [--override KEY=VALUE] [--out DIR] \
     [--workers N] [--resamples N] [--point max-average|final] [--list]";

fn main() -> anyhow::Result<()> {
    let args = Args::parse("two-hour", &["--presets", "--override"], &[], USAGE);
    let presets: Vec<String> = args
        .get("--presets")
        .unwrap_or("sr-sac,sr-dac,sr-oac,sr-top")
        .split(',')
        .map(str::to_string)
        .collect();
    // The algorithms the presets belong to, each once.
    let mut algos = Vec::new();
    for name in &presets {
        let (algo, _) = registry::current().preset(name)?;
        if !algos.contains(&algo) {
            algos.push(algo);
        }
    }
    let arms = sweep::arms(Some(&algos), &presets)?;
    let int = |xs: &[i64]| Value::Array(xs.iter().map(|&x| Value::Integer(x)).collect());
    let p = match args.scale.as_str() {
        "full" => Plan {
            tasks: TABLE2.to_vec(),
            seeds: 10,
            steps: 1_000_000,
            initial: 10_000,
            eval_every: 10_000,
            eval_episodes: 5,
            schedule: None,
        },
        "two-hour" => Plan {
            tasks: vec!["cheetah-run"],
            seeds: 2,
            steps: 20_000,
            initial: 5_000,
            eval_every: 2_500,
            eval_episodes: 5,
            schedule: Some((vec![12_500], vec![8_750, 16_250])),
        },
        "tiny" => Plan {
            tasks: vec!["pendulum-swingup"],
            seeds: 1,
            steps: 1_000,
            initial: 300,
            eval_every: 500,
            eval_episodes: 1,
            schedule: Some((vec![600], vec![450, 800])),
        },
        other => {
            eprintln!("figure1b: unknown --scale {other:?}; allowed: full, two-hour, tiny");
            std::process::exit(2)
        }
    };
    let mut extra = Vec::new();
    if let Some((resets, copies)) = p.schedule {
        extra.push(("trainer.reset_steps".to_string(), int(&resets)));
        if arms.iter().any(|a| a.algo == DAC) {
            let mut t = toml::Table::new();
            t.insert("kind".into(), Value::String("at_steps".into()));
            t.insert("steps".into(), int(&copies));
            extra.push(("dac.copy_schedule".to_string(), Value::Table(t)));
        }
    }
    Protocol {
        figure: "figure1b",
        arms,
        tasks: p.tasks.iter().map(|t| t.to_string()).collect(),
        seeds: p.seeds,
        steps: p.steps,
        initial: p.initial,
        // Each sr- preset sets replay ratio 15 itself.
        replay_ratio: None,
        eval_every: p.eval_every,
        eval_episodes: p.eval_episodes,
        checkpoint_every: 5_000,
        extra,
        per_arm: Vec::new(),
        env_steps: false,
    }
    .run(&args)?;
    Ok(())
}
