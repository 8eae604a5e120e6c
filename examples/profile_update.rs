//! Runs updates at cheetah-run sizes in a loop, for profilers:
//! `cargo build --release --example profile_update && perf record target/release/examples/profile_update`
//! (arguments: updates, threads; `DAC_PROFILE_SIZES=humanoid` for humanoid
//! sizes; `DAC_PROFILE_ALGO=sac`, `td3`, `bro` or any other registered
//! algorithm for its update at its default configuration, BRO at its
//! released sizes; `DAC_PROFILE_PRESET=released` or any other preset for
//! its algorithm's update with the preset's settings, as the paired timing
//! against the authors' code in docs/results.md uses).

use dac_core::replay::Batch;
use dac_nn::Faer;
use dac_run::backend::AnyBackend;
use dac_run::registry::Registry;

fn main() {
    let (obs, act) = match std::env::var("DAC_PROFILE_SIZES").as_deref() {
        Ok("humanoid") => (67, 21),
        _ => (17, 6),
    };
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    let threads: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let registry = Registry::builtin();
    let (algo, table) = match std::env::var("DAC_PROFILE_PRESET") {
        Ok(preset) => {
            let (algo, p) = registry
                .preset(&preset)
                .unwrap_or_else(|e| panic!("DAC_PROFILE_PRESET: {e}"));
            let mut table = algo.defaults();
            if let Some(toml::Value::Table(own)) = p.table().remove(algo.name()) {
                dac_run::config::merge(&mut table, own);
            }
            (algo, table)
        }
        Err(_) => {
            let name = std::env::var("DAC_PROFILE_ALGO").unwrap_or_else(|_| "dac".into());
            let algo = registry.algorithm_named(&name).unwrap_or_else(|| {
                let known: Vec<_> = registry.algorithms().iter().map(|a| a.name()).collect();
                panic!(
                    "DAC_PROFILE_ALGO: {name:?} is not one of {}",
                    known.join(", ")
                )
            });
            (algo, algo.defaults())
        }
    };
    let name = algo.name();
    let recipe = algo
        .recipe(&table)
        .expect("an algorithm's defaults and presets check");
    let batch_size = recipe.common().batch_size;
    let faer = Faer::<f32>::new(threads);
    let macs = faer.mac_counter();
    let backend = AnyBackend::Faer(faer);
    let mut agent = recipe.build(backend, obs, act, 0);
    let name = name.to_uppercase();
    let mut batch = Batch::new(batch_size, obs, act);
    for (i, x) in batch
        .obs
        .iter_mut()
        .chain(batch.next_obs.iter_mut())
        .enumerate()
    {
        *x = ((i * 37) % 101) as f32 / 50.0 - 1.0;
    }
    for (i, x) in batch.action.iter_mut().enumerate() {
        *x = ((i * 13) % 41) as f32 / 20.0 - 1.0;
    }
    batch.mask.fill(1.0);
    let (m0, start) = (macs.get(), std::time::Instant::now());
    for _ in 0..n {
        agent.update(&batch);
    }
    let dt = start.elapsed().as_secs_f64() / n as f64;
    // The products' FLOPs per update (2 per multiply-add), so a preset's
    // networks show in the line as well as in the time.
    let gflop = 2.0 * (macs.get() - m0) as f64 / n.max(1) as f64 / 1e9;
    println!("{:.3} ms per {name} update ({gflop:.4} GFLOP)", dt * 1e3);
}
