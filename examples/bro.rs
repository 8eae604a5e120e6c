//! BRO against DAC and SAC at equal environment steps (issue 13's learning
//! check). BRO (Fast), the `bro-fast` preset (replay ratio 2, one reset
//! before env step 15,001, batch 128, action repeat 1, as the authors'
//! `train_parallel.py` runs it), next to DAC and SAC with the paper's
//! Table 1 settings (replay ratio 3, action repeat 2), on cheetah-run and
//! the hard humanoid-stand. BRO acts every control step and DAC every
//! second one, so the runs are sized, evaluated and drawn in environment
//! (control) steps: a DAC run of N env steps takes N / 2 agent steps.
//!
//! ```text
//! cargo run --release --example bro -- --scale two-hour --out runs/bro-2h
//! cargo run --release --example bro -- --scale full --out runs/bro --workers 2
//! cargo run --release --example bro -- --scale tiny --list
//! ```
//!
//! Scales (`--scale`, docs/reproduction.md):
//! - `full`: 10 seeds, 10^6 env steps, each algorithm's own warm-up and
//!   evaluation period (BRO: 2,500 random env steps, every 25k env steps;
//!   DAC and SAC: 10k random agent steps, every 10k agent steps);
//! - `two-hour`: 1 seed, 30k env steps, all arms evaluated every 5k env
//!   steps (5 episodes); BRO keeps its 2,500 random steps, DAC and SAC
//!   start after 5,000 random env steps (their 10k agent steps would be
//!   half the run): 6 runs, about 80 minutes on 2 cores (about 40k would
//!   fill two hours);
//! - `tiny`: pendulum-swingup, 2,000 env steps, to check the pipeline.
//!
//! `--env-steps N` changes the run length of any preset (a multiple of
//! 2, so that DAC's and SAC's agent steps are whole).
//!
//! Scores are read at each arm's last evaluation, as BRO's paper reports
//! them at 1M env steps (`--point max-average` for the DAC paper's rule).
//!
//! Writes `<out>/<arm>/<task>/seed<k>` run directories, `<out>/aggregate/`
//! (curves against environment steps) and `<out>/bro.png`.

mod protocol;

use dac_run::registry::algorithms::{BRO, DAC, SAC};
use dac_run::sweep::Arm;
use protocol::{Args, Protocol};
use toml::Value;

/// A preset's grid, in environment steps.
struct Plan {
    tasks: Vec<&'static str>,
    seeds: u64,
    env_steps: u64,
    /// Random env steps before BRO's first update.
    bro_initial: u64,
    /// Random env steps before DAC's and SAC's first update.
    other_initial: u64,
    /// Env steps between BRO's evaluations.
    bro_eval_every: u64,
    /// Env steps between DAC's and SAC's evaluations.
    other_eval_every: u64,
    eval_episodes: u64,
}

/// DAC's and SAC's action repeat (the paper's App. E).
const PAPER_ACTION_REPEAT: u64 = 2;

const USAGE: &str = "bro [--scale full|two-hour|tiny] [--env-steps N] [--override KEY=VALUE] [--out DIR] \
     [--workers N] [--resamples N] [--point final|max-average] [--list]";

fn main() -> anyhow::Result<()> {
    // BRO's paper reports its scores at 1M env steps: the last evaluation.
    let args = Args::parse_scored(
        "two-hour",
        dac_run::analysis::aggregate::Point::Final,
        &["--env-steps", "--override"],
        &[],
        USAGE,
    );
    let p = plan(&args);
    let arms = arms();
    let per_arm = per_arm(&p, arms.len());
    Protocol {
        figure: "bro",
        arms,
        tasks: p.tasks.iter().map(|t| t.to_string()).collect(),
        seeds: p.seeds,
        // BRO's numbers (action repeat 1: agent steps = env steps); DAC's
        // and SAC's are set per arm (`per_arm`).
        steps: p.env_steps,
        initial: p.bro_initial,
        // Each arm keeps its own replay ratio (BRO (Fast) 2, set in `per_arm`
        // for DAC and SAC).
        replay_ratio: None,
        eval_every: p.bro_eval_every,
        eval_episodes: p.eval_episodes,
        checkpoint_every: 5_000,
        extra: Vec::new(),
        per_arm,
        env_steps: true,
    }
    .run(&args)?;
    Ok(())
}

/// The `--scale` preset's plan, with `--env-steps` over its run length;
/// exits with status 2 on an unknown scale or an odd length.
fn plan(args: &Args) -> Plan {
    let mut p = match args.scale.as_str() {
        "full" => Plan {
            tasks: vec!["cheetah-run", "humanoid-stand"],
            seeds: 10,
            env_steps: 1_000_000,
            bro_initial: 2_500,
            other_initial: 20_000,
            bro_eval_every: 25_000,
            other_eval_every: 20_000,
            eval_episodes: 5,
        },
        "two-hour" => Plan {
            tasks: vec!["cheetah-run", "humanoid-stand"],
            seeds: 1,
            env_steps: 30_000,
            bro_initial: 2_500,
            other_initial: 5_000,
            bro_eval_every: 5_000,
            other_eval_every: 5_000,
            eval_episodes: 5,
        },
        "tiny" => Plan {
            tasks: vec!["pendulum-swingup"],
            seeds: 1,
            env_steps: 2_000,
            bro_initial: 500,
            other_initial: 500,
            bro_eval_every: 1_000,
            other_eval_every: 1_000,
            eval_episodes: 1,
        },
        other => {
            eprintln!("bro: unknown --scale {other:?}; allowed: full, two-hour, tiny");
            std::process::exit(2)
        }
    };
    if let Some(n) = args.get("--env-steps") {
        match n.parse::<u64>() {
            Ok(n) if n > 0 && n % PAPER_ACTION_REPEAT == 0 => p.env_steps = n,
            _ => {
                eprintln!("bro: invalid --env-steps {n:?}; allowed: an even integer > 0");
                std::process::exit(2)
            }
        }
    }
    p
}

/// BRO (Fast), DAC and SAC.
fn arms() -> Vec<Arm> {
    // BRO first: its runs are the longest, so they start first.
    vec![
        Arm {
            algo: BRO,
            preset: Some("bro-fast".to_string()),
        },
        Arm {
            algo: DAC,
            preset: None,
        },
        Arm {
            algo: SAC,
            preset: None,
        },
    ]
}

/// DAC's and SAC's own settings (every arm after BRO's, of `arms`): the
/// paper's action repeat and replay ratio, their run length, warm-up and
/// evaluation period in agent steps.
fn per_arm(p: &Plan, arms: usize) -> Vec<(usize, String, Value)> {
    let int = |x: u64| Value::Integer(x as i64);
    let mut per_arm = Vec::new();
    for arm in 1..arms {
        let agent = |env: u64| int(env / PAPER_ACTION_REPEAT);
        per_arm.extend([
            (arm, "action_repeat".to_string(), int(PAPER_ACTION_REPEAT)),
            (arm, "trainer.replay_ratio".to_string(), int(3)),
            (arm, "trainer.total_steps".to_string(), agent(p.env_steps)),
            (
                arm,
                "trainer.initial_steps".to_string(),
                agent(p.other_initial),
            ),
            (
                arm,
                "trainer.eval_every".to_string(),
                agent(p.other_eval_every),
            ),
        ]);
    }
    per_arm
}
