//! The paper's Figure 4 (App. G.3): DAC against its ten ablations at
//! replay ratio 3, 500k environment steps, the ten Table 2 tasks, 10 seeds
//! (1,100 runs), scored by the maximum average performance (average over
//! seeds and tasks, then the best evaluation point). The ablations are the
//! `dac` presets of docs/cli.md: plus-kl (+KL), minus-pi (-pi), minus-kl
//! (-KL), plus-det (+Det), minus-tau, minus-beta, minus-tau-beta, minus-copy,
//! minus-sigma and minus-ln.
//!
//! ```text
//! cargo run --release --example figure4 -- --scale two-hour --out runs/figure4-2h
//! cargo run --release --example figure4 -- --scale full --out runs/figure4 --workers 2
//! cargo run --release --example figure4 -- --scale tiny --list
//! ```
//!
//! Scales (`--scale`, docs/reproduction.md):
//! - `full`: the paper's protocol, 1,100 runs of 500k steps;
//! - `two-hour`: DAC and the ten ablations on cheetah-run, 2 seeds, 25k
//!   steps (5k warm-up), evaluation every 5k with 5 episodes: 22 runs,
//!   sized to two hours on 2 cores;
//! - `tiny`: every arm on pendulum-swingup, 1 seed, 2,000 steps, to check
//!   the pipeline.
//!
//! App. G.3 says the study ran "without using layer normalization on the
//! critic network" and also lists -LN as a variation; the arms keep DAC's
//! LayerNorm except minus-ln (add `--no-layer-norm` for the other reading).
//! Writes `<out>/dac/...` and `<out>/dac+<preset>/...` run directories,
//! `<out>/aggregate/` and `<out>/figure4.png`.

mod protocol;

use dac_run::registry::algorithms::DAC;
use dac_run::sweep::{Arm, TABLE2};
use protocol::{Args, Protocol};
use toml::Value;

/// The ablation presets in the paper's order of Figure 4.
const ABLATIONS: [&str; 10] = [
    "plus-kl",
    "minus-pi",
    "minus-kl",
    "plus-det",
    "minus-tau",
    "minus-beta",
    "minus-tau-beta",
    "minus-copy",
    "minus-sigma",
    "minus-ln",
];

const USAGE: &str = "figure4 [--scale full|two-hour|tiny] [--no-layer-norm true] [--override KEY=VALUE] [--out DIR] \
     [--workers N] [--resamples N] [--point max-average|final] [--list]";

fn main() -> anyhow::Result<()> {
    let args = Args::parse("two-hour", &["--no-layer-norm", "--override"], &[], USAGE);
    let arms: Vec<Arm> = std::iter::once(None)
        .chain(ABLATIONS.iter().map(|p| Some(p.to_string())))
        .map(|preset| Arm { algo: DAC, preset })
        .collect();
    let (tasks, seeds, steps, initial, eval_every, eval_episodes): (Vec<&str>, _, _, _, _, _) =
        match args.scale.as_str() {
            "full" => (TABLE2.to_vec(), 10, 500_000, 10_000, 10_000, 5),
            "two-hour" => (vec!["cheetah-run"], 2, 25_000, 5_000, 5_000, 5),
            "tiny" => (vec!["pendulum-swingup"], 1, 2_000, 500, 1_000, 1),
            other => {
                eprintln!("figure4: unknown --scale {other:?}; allowed: full, two-hour, tiny");
                std::process::exit(2)
            }
        };
    let mut extra = Vec::new();
    if args.get("--no-layer-norm") == Some("true") {
        extra.push((
            "dac.common.critic_layer_norm".to_string(),
            Value::Boolean(false),
        ));
    }
    Protocol {
        figure: "figure4",
        arms,
        tasks: tasks.iter().map(|t| t.to_string()).collect(),
        seeds,
        steps,
        initial,
        replay_ratio: Some(3),
        eval_every,
        eval_episodes,
        checkpoint_every: 10_000,
        extra,
        per_arm: Vec::new(),
        env_steps: false,
    }
    .run(&args)?;
    Ok(())
}
