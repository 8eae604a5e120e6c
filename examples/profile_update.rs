//! Runs updates at cheetah-run sizes in a loop, for profilers:
//! `cargo build --release --example profile_update && perf record target/release/examples/profile_update`
//! (arguments: updates, threads; `DAC_PROFILE_SIZES=humanoid` for humanoid
//! sizes; `DAC_PROFILE_ALGO=sac`, `td3` or `bro` for those updates at their
//! default configurations, BRO at its released sizes).

use dac_core::config::{BroConfig, DacConfig, SacConfig, Td3Config};
use dac_core::replay::Batch;
use dac_core::{Agent, Bro, Dac, Sac, Td3};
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
    let backend = Faer::<f32>::new(threads);
    let algo = std::env::var("DAC_PROFILE_ALGO").unwrap_or_else(|_| "dac".into());
    let (mut agent, batch_size, name): (Box<dyn Agent>, usize, &str) = match algo.as_str() {
        "bro" => {
            let config = BroConfig::default().check().unwrap();
            let b = config.common.batch_size;
            (Box::new(Bro::new(backend, config, obs, act, 0)), b, "BRO")
        }
        "sac" => {
            let config = SacConfig::default().check().unwrap();
            let b = config.common.batch_size;
            (Box::new(Sac::new(backend, config, obs, act, 0)), b, "SAC")
        }
        "td3" => {
            let config = Td3Config::default().check().unwrap();
            let b = config.common.batch_size;
            (Box::new(Td3::new(backend, config, obs, act, 0)), b, "TD3")
        }
        "dac" => {
            let config = DacConfig::default().check().unwrap();
            let b = config.common.batch_size;
            (Box::new(Dac::new(backend, config, obs, act, 0)), b, "DAC")
        }
        other => panic!("DAC_PROFILE_ALGO: {other:?} is not one of dac, sac, td3, bro"),
    };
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
    let start = std::time::Instant::now();
    for _ in 0..n {
        agent.update(&batch);
    }
    let dt = start.elapsed().as_secs_f64() / n as f64;
    println!("{:.3} ms per {name} update", dt * 1e3);
}
