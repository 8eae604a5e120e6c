//! Environment throughput: agent steps per second with random actions at
//! action repeat 2 (dac-core's `ActionRepeat`) for every task, next to raw
//! `mj_step` calls per second on the same model, so the wrapper's overhead
//! (legacy stepping, warning/finiteness checks, observation, reward) shows.
//!
//! `cargo bench -p dac-env --bench env_step` (set `DAC_BENCH_SECS` to change
//! the measuring time per task, default 2 s, split over interleaved rounds;
//! `DAC_BENCH_TASKS=a,b` to measure only those tasks, default all of them).

use std::time::{Duration, Instant};

use dac_core::env::{ActionRepeat, Env};
use dac_env::{TASKS, make_dmc};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const REPEAT: usize = 2;
const ROUNDS: u32 = 6;

/// Agent steps in `budget` through `ActionRepeat<DmcEnv>`.
fn wrapper_round(
    env: &mut ActionRepeat<dac_env::DmcEnv>,
    rng: &mut Xoshiro256PlusPlus,
    obs: &mut [f32],
    budget: Duration,
) -> (u64, Duration) {
    let spec = env.action_spec();
    let mut unit = vec![0.0f32; spec.dim()];
    let mut action = vec![0.0f32; spec.dim()];
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed() < budget {
        for _ in 0..50 {
            for u in &mut unit {
                *u = rng.random_range(-1.0f32..=1.0);
            }
            spec.rescale_from_unit(&unit, &mut action);
            match env.step(&action, obs) {
                Ok(o) if !o.done() => {}
                _ => env.reset(None, obs).expect("reset"),
            }
            steps += 1;
        }
    }
    (steps, start.elapsed())
}

/// What the raw loop calls per control step.
#[derive(Clone, Copy, PartialEq)]
enum Raw {
    /// `mj_step` × n_sub.
    MjStep,
    /// dm_control's legacy sequence (`Sim::legacy_step(n_sub)`).
    Legacy,
}

/// Physics steps in `budget` straight on the `Sim` of the same model, with
/// the same random actions (a new one every `REPEAT` control steps) and an
/// episode reset every 1000 control steps, as the wrapper sees them.
fn raw_round(
    env: &mut dac_env::DmcEnv,
    rng: &mut Xoshiro256PlusPlus,
    obs: &mut [f32],
    mode: Raw,
    budget: Duration,
) -> (u64, Duration) {
    let spec = env.action_spec();
    let n_sub = env.info().n_sub_steps;
    let mut unit = vec![0.0f32; spec.dim()];
    let mut action = vec![0.0f32; spec.dim()];
    let start = Instant::now();
    let mut calls = 0u64;
    let mut control_steps = 0usize;
    while start.elapsed() < budget {
        for _ in 0..50 {
            for u in &mut unit {
                *u = rng.random_range(-1.0f32..=1.0);
            }
            spec.rescale_from_unit(&unit, &mut action);
            let sim = env.sim_mut();
            for (c, &a) in sim.ctrl_mut().iter_mut().zip(&action) {
                *c = f64::from(a);
            }
            let mut ok = true;
            for _ in 0..REPEAT {
                ok &= match mode {
                    Raw::MjStep => (0..n_sub).all(|_| sim.step().is_ok()),
                    Raw::Legacy => sim.legacy_step(n_sub).is_ok(),
                };
            }
            calls += (n_sub * REPEAT) as u64;
            control_steps += REPEAT;
            if !ok || control_steps >= dac_env::EPISODE_STEPS {
                control_steps = 0;
                env.reset(None, obs).expect("reset");
            }
        }
    }
    (calls, start.elapsed())
}

fn main() {
    let secs: f64 = std::env::var("DAC_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2.0);
    let per_round = Duration::from_secs_f64(secs / (3.0 * f64::from(ROUNDS)));
    println!(
        "{:<24} {:>5} {:>13} {:>14} {:>14} {:>14} {:>10} {:>10}",
        "task",
        "n_sub",
        "agent steps/s",
        "wrapper phys/s",
        "raw mj_step/s",
        "raw legacy/s",
        "vs mj_step",
        "vs legacy"
    );
    let only: Option<Vec<String>> = std::env::var("DAC_BENCH_TASKS")
        .ok()
        .map(|s| s.split(',').map(|t| t.trim().to_string()).collect());
    let chosen = TASKS
        .iter()
        .filter(|t| only.as_ref().is_none_or(|o| o.iter().any(|n| n == t.name)));
    for t in chosen {
        let mut wrapped = ActionRepeat::new(make_dmc(t.name, 0).expect("make"), REPEAT).unwrap();
        let mut raw = make_dmc(t.name, 0).expect("make");
        let mut legacy = make_dmc(t.name, 0).expect("make");
        let mut obs = vec![0.0f32; t.obs_dim];
        wrapped.reset(None, &mut obs).unwrap();
        raw.reset(None, &mut obs).unwrap();
        legacy.reset(None, &mut obs).unwrap();
        // One action stream per loop, from the same seed: the same actions.
        let mut rngs = [1u64, 1, 1].map(Xoshiro256PlusPlus::seed_from_u64);
        let mut totals = [(0u64, Duration::ZERO); 3];
        // Interleave rounds so background load hits all three alike.
        for _ in 0..ROUNDS {
            let r = [
                wrapper_round(&mut wrapped, &mut rngs[0], &mut obs, per_round),
                raw_round(&mut raw, &mut rngs[1], &mut obs, Raw::MjStep, per_round),
                raw_round(&mut legacy, &mut rngs[2], &mut obs, Raw::Legacy, per_round),
            ];
            for (tot, (n, d)) in totals.iter_mut().zip(r) {
                tot.0 += n;
                tot.1 += d;
            }
        }
        let rate = |i: usize| totals[i].0 as f64 / totals[i].1.as_secs_f64();
        let agent = rate(0);
        let wrapper_phys = agent * (REPEAT * t.n_sub_steps) as f64;
        let (raw_rate, legacy_rate) = (rate(1), rate(2));
        println!(
            "{:<24} {:>5} {:>13.0} {:>14.0} {:>14.0} {:>14.0} {:>9.1}% {:>9.1}%",
            t.name,
            t.n_sub_steps,
            agent,
            wrapper_phys,
            raw_rate,
            legacy_rate,
            100.0 * (raw_rate / wrapper_phys - 1.0),
            100.0 * (legacy_rate / wrapper_phys - 1.0),
        );
    }
    println!(
        "(action repeat {REPEAT}; overhead = raw rate / wrapper physics rate - 1; \
         \"legacy\" = mj_step2, mj_step x (n-1), mj_step1 as dm_control steps)"
    );
}
