//! Runs DAC updates at cheetah-run sizes in a loop, for profilers:
//! `cargo build --release --example profile_update && perf record target/release/examples/profile_update`.

use dac_core::config::DacConfig;
use dac_core::replay::Batch;
use dac_core::{Agent, Dac};
use dac_nn::Faer;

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
    let mut agent = Dac::new(
        Faer::<f32>::new(threads),
        DacConfig::default().check().unwrap(),
        obs,
        act,
        0,
    );
    let mut batch = Batch::new(256, obs, act);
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
    let start = std::time::Instant::now();
    for _ in 0..n {
        agent.update(&batch);
    }
    let dt = start.elapsed().as_secs_f64() / n as f64;
    println!("{:.3} ms per DAC update", dt * 1e3);
}
