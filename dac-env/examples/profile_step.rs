//! Steps one task with random actions for a while (a target for profilers):
//! `cargo run -p dac-env --release --example profile_step -- pendulum-swingup 2000000`.

use dac_core::env::Env;
use rand::{RngExt, SeedableRng};

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "pendulum-swingup".into());
    let steps: usize = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let mut env = dac_env::make(&name, 0).expect("make");
    let spec = env.action_spec();
    let mut obs = vec![0.0f32; env.observation_spec().dim];
    let mut action = vec![0.0f32; spec.dim()];
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0);
    env.reset(None, &mut obs).expect("reset");
    let start = std::time::Instant::now();
    for _ in 0..steps {
        for a in &mut action {
            *a = rng.random_range(-1.0f32..=1.0);
        }
        match env.step(&action, &mut obs) {
            Ok(o) if !o.done() => {}
            _ => env.reset(None, &mut obs).expect("reset"),
        }
    }
    let dt = start.elapsed().as_secs_f64();
    println!("{name}: {:.0} control steps/s", steps as f64 / dt);
}
