//! The paper's DMC protocols on one command: Figure 1a (SAC and DAC at
//! replay ratio 3 on the ten tasks of Table 2), Figure 1d (low-replay DAC on
//! the DreamerV3 tasks of Table 3, against the published DreamerV3, MPO and
//! D4PG curves) and the dog comparison (Figures 7 and 12). 10 seeds, 10^6
//! environment steps (dog: 3·10^6), evaluation every 10^4 steps (5
//! episodes), the paper's hyperparameters (Table 1) otherwise.
//! Runs a sweep (one run directory per algorithm x task x seed, resumable:
//! rerun the same command after an interruption), then aggregates with
//! RLiable statistics and draws the figure.
//!
//! ```text
//! cargo run --release --example figure1a -- --scale two-hour --out runs/figure1a-2h
//! cargo run --release --example figure1a -- --scale full --out runs/figure1a --workers 2
//! cargo run --release --example figure1a -- --tasks table3 --scale full --out runs/figure1d
//! cargo run --release --example figure1a -- --tasks dog --scale full --out runs/dog
//! cargo run --release --example figure1a -- --tasks table3 --scale tiny --list
//! ```
//!
//! Task sets (`--tasks`, default `table2`):
//! - `table2`: the ten Table 2 tasks, DAC and SAC (Figure 1a);
//! - `table3`: the 17 Table 3 tasks (DreamerV3's proprioceptive set without
//!   cheetah-run, which is in Table 2), DAC only and without the critic's
//!   layer norm, as in the paper's Figure 13 (Figure 1d);
//! - `dog`: dog-stand, -walk, -trot and -run, DAC and SAC. The paper's dog
//!   runs use SR-DAC (high replay with resets) and SR-DAC+; this set runs
//!   the low-replay protocol on the dog tasks (`--presets sr-dac` runs
//!   SR-DAC, with resets, instead).
//!
//! Scales (`--scale`, see docs/reproduction.md):
//! - `full`: the paper's protocol for the set (table2: 200 runs of 10^6
//!   steps, weeks on 2 cores);
//! - `two-hour`: a few tasks and seeds with fewer steps, sized by agent
//!   steps to fit two hours on 2 cores (table2: 720,000 agent steps of DAC
//!   and SAC, 78 min measured; table3: 200,000 of DAC, which costs twice
//!   SAC per step, about 45 min idle from its measured CPU time; dog:
//!   360,000, not yet run);
//! - `tiny`: 2 tasks, 2 seeds, 4,000 steps (1,000 warm-up), evaluation every
//!   1,000 with 2 episodes: a few minutes, to check the pipeline end to end.
//!
//! `--algos` and `--presets` replace the set's algorithms by any arms, as
//! `dac sweep` takes them: `--presets none,sr-dac` runs plain DAC and SAC
//! next to SR-DAC, each preset with its own replay ratio, resets and
//! network; the steps, warm-up and evaluation settings are those
//! of the figure's scale.
//!
//! `--list` prints the runs and exits. Writes `<out>/<algo>/<task>/seed<seed>/`
//! run directories, `<out>/aggregate/` (curves.csv, aggregate.csv,
//! per_task.csv, scores.csv, summary.json and the PNGs) and
//! `<out>/<figure>.png` (figure1a, figure1d or dog: normalised mean return
//! over tasks x seeds with 95% stratified bootstrap bands).

mod protocol;

use dac_run::Algo;
use dac_run::registry::algorithms::{DAC, SAC};
use dac_run::sweep::{self, DOG, TABLE2, TABLE3};
use protocol::{Args, Protocol};
use toml::Value;

struct Preset {
    algos: Vec<Algo>,
    tasks: Vec<&'static str>,
    seeds: u64,
    steps: u64,
    initial: u64,
    eval_every: u64,
    eval_episodes: u64,
    /// Extra config overrides of the set (e.g. no critic layer norm).
    extra: Vec<(&'static str, Value)>,
}

/// The figure a set reproduces (names the output picture).
fn figure(set: &str) -> &'static str {
    match set {
        "table3" => "figure1d",
        "dog" => "dog",
        _ => "figure1a",
    }
}

fn preset(set: &str, name: &str) -> Option<Preset> {
    let both = vec![DAC, SAC];
    let (algos, full_tasks, full_steps, two_hour, extra): (_, Vec<&'static str>, _, _, _) =
        match set {
            "table2" => (
                both,
                TABLE2.to_vec(),
                1_000_000,
                (
                    vec!["cheetah-run", "pendulum-swingup", "cartpole-swingup_sparse"],
                    2,
                    60_000,
                ),
                vec![],
            ),
            "table3" => (
                vec![DAC],
                TABLE3.to_vec(),
                1_000_000,
                (vec!["cartpole-balance", "walker-walk"], 2, 50_000),
                vec![("dac.common.critic_layer_norm", Value::Boolean(false))],
            ),
            "dog" => (
                both,
                DOG.to_vec(),
                3_000_000,
                (vec!["dog-stand", "dog-walk"], 2, 45_000),
                vec![],
            ),
            _ => return None,
        };
    Some(match name {
        "full" => Preset {
            algos,
            tasks: full_tasks,
            seeds: 10,
            steps: full_steps,
            initial: 10_000,
            eval_every: 10_000,
            eval_episodes: 5,
            extra,
        },
        "two-hour" => Preset {
            algos,
            tasks: two_hour.0,
            seeds: two_hour.1,
            steps: two_hour.2,
            initial: 10_000,
            eval_every: 5_000,
            eval_episodes: 5,
            extra,
        },
        "tiny" => Preset {
            algos,
            tasks: full_tasks[..2].to_vec(),
            seeds: 2,
            steps: 4_000,
            initial: 1_000,
            eval_every: 1_000,
            eval_episodes: 2,
            extra,
        },
        _ => return None,
    })
}

const USAGE: &str = "figure1a [--tasks table2|table3|dog] [--scale full|two-hour|tiny] \
     [--algos A,B] [--presets P,Q] [--override KEY=VALUE] [--out DIR] [--workers N] [--resamples N] [--point max-average|final] [--list]";

fn main() -> anyhow::Result<()> {
    let args = Args::parse(
        "two-hour",
        &["--tasks", "--algos", "--presets", "--override"],
        &[("--set", "--tasks")],
        USAGE,
    );
    let set = args.get("--tasks").unwrap_or("table2");
    let Some(p) = preset(set, &args.scale) else {
        eprintln!(
            "figure1a: unknown --tasks {set:?} or --scale {:?}; allowed task sets: table2, \
             table3, dog; scales: full, two-hour, tiny\nusage: {USAGE}",
            args.scale
        );
        std::process::exit(2)
    };
    // --algos and --presets replace the set's algorithms by any arms, as
    // `dac sweep` takes them (e.g. --presets none,sr-dac,minus-kl).
    let algos = args
        .get("--algos")
        .map(|s| {
            s.split(',')
                .map(Algo::parse)
                .collect::<anyhow::Result<Vec<_>>>()
        })
        .transpose()?;
    let presets: Vec<String> = args
        .get("--presets")
        .map(|s| s.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    let algos = algos.unwrap_or_else(|| p.algos.clone());
    let arms = sweep::arms(Some(&algos), &presets)?;
    Protocol {
        figure: figure(set),
        arms,
        tasks: p.tasks.iter().map(|t| t.to_string()).collect(),
        seeds: p.seeds,
        steps: p.steps,
        initial: p.initial,
        // Table 1's replay ratio 3 is the default; a preset keeps its own.
        replay_ratio: None,
        eval_every: p.eval_every,
        eval_episodes: p.eval_episodes,
        checkpoint_every: 50_000,
        extra: p
            .extra
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect(),
        per_arm: Vec::new(),
        env_steps: false,
    }
    .run(&args)?;
    Ok(())
}
