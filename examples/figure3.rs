//! The paper's Figure 3: how DAC's adjusters respond to the task. DAC
//! trains on three versions of cheetah-run (regular; rewards scaled,
//! `cheetah-run@reward_scale=10`; rewards with Gaussian noise,
//! `cheetah-run@reward_noise=0.5`) and the figure draws, per version and
//! averaged over seeds, Q_sigma / Q_mu, the optimism beta_ub, the KL weight
//! tau (log scale) and KL / |A| against its target (`dac plot --dynamics`).
//! The paper states neither the scale nor the noise level; 10 and 0.5
//! (rewards of cheetah-run lie in [0, 1]) are our choice, `--reward-scale`
//! and `--noise` change them.
//!
//! ```text
//! cargo run --release --example figure3 -- --scale one-hour --out runs/figure3-1h
//! cargo run --release --example figure3 -- --scale full --out runs/figure3 --workers 2
//! cargo run --release --example figure3 -- --scale tiny --list
//! ```
//!
//! Scales (`--scale`, docs/reproduction.md):
//! - `full`: 10 seeds, 10^6 steps, replay ratio 3 (the paper's low replay
//!   setting);
//! - `one-hour`: 1 seed, 60k steps (10k warm-up): 3 runs, sized to under
//!   an hour on 2 cores;
//! - `tiny`: 1 seed, 2,000 steps, to check the pipeline.
//!
//! Writes the run directories, `<out>/aggregate/` (returns), and
//! `<out>/figure3.png` with `<out>/dynamics.csv`.

mod protocol;

use dac_run::registry::algorithms::DAC;
use dac_run::sweep::Arm;
use protocol::{Args, Protocol};

const USAGE: &str = "figure3 [--scale full|one-hour|tiny] [--reward-scale C] [--noise S] \
     [--override KEY=VALUE] [--out DIR] [--workers N] [--resamples N] [--list]";

fn main() -> anyhow::Result<()> {
    let mut args = Args::parse(
        "one-hour",
        &["--reward-scale", "--noise", "--override"],
        &[],
        USAGE,
    );
    if args.scale.parse::<f64>().is_ok() {
        eprintln!(
            "figure3: --scale picks the sizing (full, one-hour, tiny); the reward scale is \
             --reward-scale\nusage: {USAGE}"
        );
        std::process::exit(2)
    }
    let out = std::path::PathBuf::from(format!("runs/figure3-{}", args.scale));
    args.out.get_or_insert(out);
    let scale = args.get("--reward-scale").unwrap_or("10");
    let noise = args.get("--noise").unwrap_or("0.5");
    let tasks = vec![
        "cheetah-run".to_string(),
        format!("cheetah-run@reward_scale={scale}"),
        format!("cheetah-run@reward_noise={noise}"),
    ];
    let (seeds, steps, initial, eval_every) = match args.scale.as_str() {
        "full" => (10, 1_000_000, 10_000, 10_000),
        "one-hour" => (1, 60_000, 10_000, 10_000),
        "tiny" => (1, 2_000, 500, 1_000),
        other => {
            eprintln!("figure3: unknown --scale {other:?}; allowed: full, one-hour, tiny");
            std::process::exit(2)
        }
    };
    let out = Protocol {
        figure: "figure3-returns",
        arms: Arm::plain(&[DAC]),
        tasks,
        seeds,
        steps,
        initial,
        replay_ratio: Some(3),
        eval_every,
        eval_episodes: if args.scale == "tiny" { 1 } else { 5 },
        checkpoint_every: 10_000,
        extra: Vec::new(),
        per_arm: Vec::new(),
        env_steps: false,
    }
    .run(&args)?;
    if let Some(out) = out {
        let d = dac_run::analysis::dynamics::collect(&out)?;
        dac_run::analysis::dynamics::write_csv(&d, &out.join("dynamics.csv"))?;
        let picture = out.join("figure3.png");
        dac_run::analysis::plot::dynamics_png(&d, &picture)?;
        println!("wrote {}", picture.display());
    }
    Ok(())
}
