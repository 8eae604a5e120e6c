//! The paper's Figure 1a protocol: SAC and DAC at replay ratio 3 on the ten
//! DMC tasks of Table 2, 10 seeds, 10^6 environment steps, evaluation every
//! 10^4 steps (5 episodes), the paper's hyperparameters (Table 1) otherwise.
//! Runs a sweep (one run directory per algorithm x task x seed, resumable:
//! rerun the same command after an interruption), then aggregates with
//! RLiable statistics and draws the figure.
//!
//! ```text
//! cargo run --release --example figure1a -- --preset two-hour --out runs/figure1a-2h
//! cargo run --release --example figure1a -- --preset full --out runs/figure1a --workers 2
//! cargo run --release --example figure1a -- --preset tiny --out runs/figure1a-tiny
//! ```
//!
//! Presets (see docs/reproduction.md):
//! - `full`: the paper's protocol, 200 runs of 10^6 steps (weeks on 2 cores);
//! - `two-hour`: 3 tasks (cheetah-run, pendulum-swingup,
//!   cartpole-swingup_sparse), 2 seeds, 60,000 steps with 10,000 random
//!   warm-up steps, evaluation every 5,000: under two hours on 2 cores;
//! - `tiny`: 2 tasks, 2 seeds, 4,000 steps (1,000 warm-up), evaluation every
//!   1,000 with 2 episodes: a few minutes, to check the pipeline end to end.
//!
//! Writes `<out>/<algo>/<task>/seed<seed>/` run directories,
//! `<out>/aggregate/` (curves.csv, aggregate.csv, per_task.csv, scores.csv,
//! summary.json and the PNGs) and `<out>/figure1a.png` (normalised mean
//! return over tasks x seeds with 95% stratified bootstrap bands).

use std::path::PathBuf;
use std::time::Instant;

use dac_cli::aggregate::{self, Options};
use dac_cli::config::Algo;
use dac_cli::plot;
use dac_cli::sweep::{self, Outcome, Sweep, TABLE2};
use toml::Value;

struct Preset {
    tasks: Vec<&'static str>,
    seeds: u64,
    steps: u64,
    initial: u64,
    eval_every: u64,
    eval_episodes: u64,
}

fn preset(name: &str) -> Option<Preset> {
    Some(match name {
        "full" => Preset {
            tasks: TABLE2.to_vec(),
            seeds: 10,
            steps: 1_000_000,
            initial: 10_000,
            eval_every: 10_000,
            eval_episodes: 5,
        },
        "two-hour" => Preset {
            tasks: vec!["cheetah-run", "pendulum-swingup", "cartpole-swingup_sparse"],
            seeds: 2,
            steps: 60_000,
            initial: 10_000,
            eval_every: 5_000,
            eval_episodes: 5,
        },
        "tiny" => Preset {
            tasks: vec!["cheetah-run", "pendulum-swingup"],
            seeds: 2,
            steps: 4_000,
            initial: 1_000,
            eval_every: 1_000,
            eval_episodes: 2,
        },
        _ => return None,
    })
}

fn usage() -> ! {
    eprintln!(
        "usage: figure1a [--preset full|two-hour|tiny] [--out DIR] [--workers N] [--resamples N]"
    );
    std::process::exit(2)
}

fn main() -> anyhow::Result<()> {
    let (mut name, mut out, mut workers, mut resamples) =
        ("two-hour".to_string(), None, 2usize, 50_000usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| usage());
        match a.as_str() {
            "--preset" => name = val(),
            "--out" => out = Some(PathBuf::from(val())),
            "--workers" => workers = val().parse().unwrap_or_else(|_| usage()),
            "--resamples" => resamples = val().parse().unwrap_or_else(|_| usage()),
            _ => usage(),
        }
    }
    let p = preset(&name).unwrap_or_else(|| usage());
    let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/figure1a-{name}")));
    let int = |x: u64| Value::Integer(x as i64);
    let sweep = Sweep {
        algos: vec![Algo::Dac, Algo::Sac],
        tasks: p.tasks.iter().map(|t| t.to_string()).collect(),
        seeds: (0..p.seeds).collect(),
        base: None,
        overrides: vec![
            ("trainer.total_steps".into(), int(p.steps)),
            ("trainer.initial_steps".into(), int(p.initial)),
            ("trainer.replay_ratio".into(), int(3)),
            ("trainer.eval_every".into(), int(p.eval_every)),
            ("trainer.eval_episodes".into(), int(p.eval_episodes)),
            ("checkpoint_every".into(), int(50_000)),
            ("threads".into(), int(1)),
        ],
        out: out.clone(),
    };
    let cells = sweep.cells()?;
    println!(
        "figure1a preset {name}: {} runs ({} tasks x {} seeds x SAC, DAC), {} steps each, {workers} workers -> {}",
        cells.len(),
        p.tasks.len(),
        p.seeds,
        p.steps,
        out.display()
    );
    let start = Instant::now();
    let outcomes = sweep::run(&cells, workers, false)?;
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

    let found = aggregate::find_runs(&out, false)?;
    if let Some(x) = found.excluded.first() {
        anyhow::bail!(
            "{} runs unusable; first: {}: {}",
            found.excluded.len(),
            x.dir.display(),
            x.reason
        );
    }
    let mut options = Options::default();
    options.bootstrap.resamples = resamples;
    let report = aggregate::aggregate(&found.runs, &options)?;
    let agg = out.join("aggregate");
    aggregate::write(&report, &agg)?;
    plot::all(&agg, &agg)?;
    std::fs::copy(agg.join("curves_all_mean.png"), out.join("figure1a.png"))?;
    for r in &report.aggregate {
        println!(
            "{:<4} {:<15} {:>7.4}  95% CI [{:.4}, {:.4}]",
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
        "wrote {} and {}",
        agg.display(),
        out.join("figure1a.png").display()
    );
    Ok(())
}
