//! One run on every core (issue 15): what a parallel region costs here, and
//! how much faster one DAC or SAC update is on 2 (and, where the machine has
//! them, 4 and 8) threads than on one.
//!
//! Prints the CPU model, the pool's synchronisation costs (an empty
//! fork-join with the workers spinning, a barrier, a wake-up after the
//! workers parked), then for each update the median time per update on each
//! thread count and the speedup over one thread. The thread counts are
//! measured interleaved (rounds of 1, 2, ... threads, each 20 updates) so
//! that a change in the machine's load hits every count alike; the speedup
//! is the median of the per-round ratios. Each round also runs two
//! one-thread agents side by side, one per core, and reports their
//! throughput over one agent alone: the most any split of one update can
//! reach on these cores at that moment (the host's other tenants, the
//! shared caches and memory bandwidth included), so a low two-thread
//! figure can be told apart from a busy host. Run it on a quiet machine:
//! `cargo bench --bench threads` (or `-- --quick`).

use std::time::Instant;

use dac_core::config::CommonConfig;
use dac_core::replay::Batch;
use dac_core::{Agent, Dac, Sac};
use dac_core::{DacConfig, SacConfig};
use dac_nn::Faer;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const BATCH: usize = 256;
const SIZES: [(&str, usize, usize); 2] = [("cheetah", 17, 6), ("humanoid", 67, 21)];

fn batch(obs: usize, act: usize) -> Batch {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut b = Batch::new(BATCH, obs, act);
    for x in b.obs.iter_mut().chain(b.next_obs.iter_mut()) {
        *x = rng.random_range(-1.0..1.0);
    }
    for x in &mut b.action {
        *x = rng.random_range(-1.0..1.0);
    }
    for (r, m) in b.reward.iter_mut().zip(&mut b.mask) {
        *r = rng.random_range(0.0..1.0);
        *m = 1.0;
    }
    b
}

fn agent(algo: &str, threads: usize, obs: usize, act: usize) -> Box<dyn Agent + Send> {
    let common = CommonConfig {
        actor_hidden: vec![256, 256],
        critic_hidden: vec![256, 256],
        batch_size: BATCH,
        ..CommonConfig::default()
    };
    let backend = Faer::<f32>::new(threads);
    match algo {
        "dac" => {
            let c = DacConfig {
                common,
                ..DacConfig::default()
            };
            Box::new(Dac::new(backend, c.check().unwrap(), obs, act, 0))
        }
        _ => {
            let common = CommonConfig {
                critic_layer_norm: false,
                ..common
            };
            let c = SacConfig { common }.check().unwrap();
            Box::new(Sac::new(backend, c, obs, act, 0))
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let counts: Vec<usize> = [1, 2, 4, 8]
        .into_iter()
        .filter(|&t| t <= cores.max(2))
        .collect();
    println!("cpu: {} ({cores} usable cores)", cpu_model());
    println!(
        "workers spin {:?} before they park",
        dac_nn::probe::spin_time()
    );
    for &t in counts.iter().filter(|&&t| t >= 2) {
        let c = dac_nn::probe::sync_costs(t, if quick { 2_000 } else { 20_000 });
        println!(
            "sync, {t} threads: fork-join {:.2} us, barrier {:.2} us, wake-up after idle {:.1} us",
            c.fork_join_ns / 1e3,
            c.barrier_ns / 1e3,
            c.wake_after_idle_ns / 1e3
        );
    }
    let (rounds, per_round) = if quick { (3, 5) } else { (15, 20) };
    for (name, obs, act) in SIZES {
        for algo in ["dac", "sac"] {
            let b = batch(obs, act);
            let mut agents: Vec<_> = counts.iter().map(|&t| agent(algo, t, obs, act)).collect();
            let mut pair = [agent(algo, 1, obs, act), agent(algo, 1, obs, act)];
            for a in agents.iter_mut().chain(pair.iter_mut()) {
                for _ in 0..10 {
                    a.update(&b);
                }
            }
            let mut times = vec![Vec::new(); counts.len()];
            let mut ratios = vec![Vec::new(); counts.len()];
            let mut side_by_side = Vec::new();
            for _ in 0..rounds {
                let mut round = Vec::new();
                for a in agents.iter_mut() {
                    let t = Instant::now();
                    for _ in 0..per_round {
                        a.update(&b);
                    }
                    round.push(t.elapsed().as_secs_f64() * 1e3 / per_round as f64);
                }
                for (i, &ms) in round.iter().enumerate() {
                    times[i].push(ms);
                    ratios[i].push(round[0] / ms);
                }
                // Two one-thread agents at once: updates per second over one alone.
                let t = Instant::now();
                std::thread::scope(|s| {
                    for a in pair.iter_mut() {
                        let b = &b;
                        s.spawn(move || {
                            for _ in 0..per_round {
                                a.update(b);
                            }
                        });
                    }
                });
                let ms = t.elapsed().as_secs_f64() * 1e3 / per_round as f64;
                side_by_side.push(2.0 * round[0] / ms);
            }
            let line: Vec<String> = counts
                .iter()
                .zip(times.iter_mut().zip(ratios.iter_mut()))
                .map(|(t, (ms, r))| format!("{t}T {:.2} ms ({:.2}x)", median(ms), median(r)))
                .collect();
            println!(
                "{algo} update, {name} sizes: {}; two 1T agents side by side: {:.2}x",
                line.join(", "),
                median(&mut side_by_side)
            );
        }
    }
}
