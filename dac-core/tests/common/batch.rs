//! The seeded replay batch of dac-core's integration tests (and of the
//! root crate's tests/candle_autograd*.rs, through tests/common/mod.rs).

use dac_core::replay::Batch;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

/// A seeded replay batch: Gaussian observations, actions inside (-0.9, 0.9),
/// rewards in [0, 1), and row 2 terminal (mask 0) so both TD branches run.
pub fn random_batch(seed: u64, batch: usize, obs: usize, act: usize) -> Batch {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut b = Batch::new(batch, obs, act);
    for x in b.obs.iter_mut().chain(b.next_obs.iter_mut()) {
        *x = rng.sample::<f32, _>(StandardNormal);
    }
    for x in &mut b.action {
        *x = rng.random_range(-0.9f32..0.9);
    }
    for (i, (r, m)) in b.reward.iter_mut().zip(&mut b.mask).enumerate() {
        *r = rng.random_range(0.0f32..1.0);
        *m = if i == 2 { 0.0 } else { 1.0 };
    }
    b
}
