//! What the update benchmarks share: the sizes, every registered
//! algorithm's agent as the registry builds it (its defaults: DAC, SAC,
//! TD3, ND-TOP and OAC at batch 256 with (256, 256) networks, RedQ with 10
//! critics, BRO at batch 128 with its BroNets), the FLOPs of an update as
//! the faer backend counts them, and a fixed batch. Each bench uses part of
//! it.
#![allow(dead_code)]

use dac_core::Agent;
use dac_core::replay::Batch;
use dac_nn::Faer;
use dac_run::backend::AnyBackend;
use dac_run::{Algo, RunConfig};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

pub const SIZES: [(&str, usize, usize); 2] = [("cheetah", 17, 6), ("humanoid", 67, 21)];

/// Every algorithm of the registry, in its order: the benchmarks name none.
pub fn algorithms() -> &'static [Algo] {
    dac_run::registry::current().algorithms()
}

/// `algo` with its registry defaults on `backend`, for `obs` observations
/// and `act` actions.
pub fn agent(backend: AnyBackend, obs: usize, act: usize, algo: Algo) -> Box<dyn Agent> {
    let recipe = algo.recipe(&algo.defaults()).unwrap();
    recipe.build(backend, obs, act, 0)
}

/// The agent of the registry's preset `preset` on `backend`.
pub fn preset_agent(backend: AnyBackend, obs: usize, act: usize, preset: &str) -> Box<dyn Agent> {
    let set = [("preset".to_string(), toml::Value::String(preset.into()))];
    let config = RunConfig::resolve(None, &set).unwrap();
    config.recipe().unwrap().build(backend, obs, act, 0)
}

/// Updates an update's FLOPs are averaged over, and the unit of every
/// timed batch of updates: a multiple of every actor delay (TD3 and ND-TOP
/// step their actor every 2nd update), so that a count or a time covers
/// whole cycles of an algorithm's update and matches its averaged FLOPs.
pub const COUNTED_UPDATES: u64 = 6;

/// FLOPs (2 per multiply-add) of one update of the agent `make` builds, as
/// the faer backend counts the products it runs (`Faer::mac_counter`: every
/// layer's `x W`, its weight gradient where one is taken, and its input
/// gradient where one is propagated), averaged over [`COUNTED_UPDATES`]
/// updates after a first one.
pub fn update_flops(
    make: impl FnOnce(AnyBackend) -> Box<dyn Agent>,
    obs: usize,
    act: usize,
) -> u64 {
    let faer = Faer::<f32>::new(1);
    let macs = faer.mac_counter();
    let mut agent = make(AnyBackend::Faer(faer));
    let batch = random_batch_of(agent.batch_size(), obs, act);
    agent.update(&batch);
    let before = macs.get();
    for _ in 0..COUNTED_UPDATES {
        agent.update(&batch);
    }
    2 * (macs.get() - before) / COUNTED_UPDATES
}

/// A batch of `size` rows of fixed pseudo-random transitions.
pub fn random_batch_of(size: usize, obs: usize, act: usize) -> Batch {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut b = Batch::new(size, obs, act);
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

/// The first value of `key` in /proc/cpuinfo.
fn cpuinfo(key: &str) -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .find(|l| l.split(':').next().map(str::trim) == Some(key))
        .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
}

/// The `model name` of /proc/cpuinfo (what `lscpu` prints) with its family
/// and model numbers, which tell apart cores a virtual machine names alike.
pub fn cpu_model() -> String {
    let name = cpuinfo("model name").unwrap_or_else(|| "unknown".into());
    match (cpuinfo("cpu family"), cpuinfo("model")) {
        (Some(f), Some(m)) => format!("{name} (family {f}, model {m})"),
        _ => name,
    }
}
