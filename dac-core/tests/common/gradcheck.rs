//! The finite-difference check of tests/gradients.rs and tests/bro.rs: an
//! analytic gradient against central differences of its loss, and the
//! seeded standard-normal noise the losses read.

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

/// Fills `buf` with standard-normal draws from a generator seeded `seed`.
pub fn fill_noise(seed: u64, buf: &mut [f64]) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for x in buf {
        *x = rng.sample(StandardNormal);
    }
}

/// Checks `analytic` against central differences of `loss`, a function of
/// the canonical-layout parameter vector starting at `base`: the largest
/// deviation relative to the largest gradient entry is < 1e-4.
pub fn check(name: &str, base: &[f64], analytic: &[f64], mut loss: impl FnMut(&[f64]) -> f64) {
    assert_eq!(base.len(), analytic.len());
    let h = 1e-6;
    let scale = analytic.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    assert!(scale > 1e-8, "{name}: gradient is identically zero");
    let mut worst = 0.0f64;
    let mut p = base.to_vec();
    for i in 0..base.len() {
        p[i] = base[i] + h;
        let up = loss(&p);
        p[i] = base[i] - h;
        let down = loss(&p);
        p[i] = base[i];
        let fd = (up - down) / (2.0 * h);
        worst = worst.max((fd - analytic[i]).abs() / scale);
    }
    eprintln!(
        "{name}: max relative error {worst:.2e} over {} parameters",
        base.len()
    );
    assert!(worst < 1e-4, "{name}: relative error {worst:e}");
}
