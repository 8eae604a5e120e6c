//! Shared test helpers: a tiny deterministic RNG, spec builders and the
//! finite-difference gradient checks (`gradcheck`).
#![allow(dead_code)]

pub mod gradcheck;

use dac_core::{MlpSpec, Real};

/// SplitMix64: deterministic, dependency-free.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    pub fn vec<T: Real>(&mut self, n: usize, scale: f64) -> Vec<T> {
        (0..n).map(|_| T::of(self.uniform() * scale)).collect()
    }
}

pub fn spec(
    ensemble: usize,
    input: usize,
    hidden: &[usize],
    output: usize,
    layer_norm: bool,
) -> MlpSpec {
    MlpSpec {
        ensemble,
        input,
        hidden: hidden.to_vec(),
        output,
        layer_norm,
        residual: false,
        output_bias: true,
    }
}

/// Canonical parameters with a sensible scale: weights ~ U(-1,1)/sqrt(fan_in)
/// * 1.5, biases small, LayerNorm scale around 1, shift small.
pub fn init_params<T: Real>(spec: &MlpSpec, rng: &mut Rng) -> Vec<T> {
    let mut v = vec![T::zero(); spec.num_params()];
    for t in spec.tensors() {
        let s = &mut v[t.offset..t.offset + t.len()];
        for x in s.iter_mut() {
            let u = rng.uniform();
            *x = T::of(if t.name.ends_with("weight") {
                1.5 * u / (t.shape[1] as f64).sqrt()
            } else if t.name.ends_with("ln_scale") {
                1.0 + 0.3 * u
            } else {
                0.2 * u
            });
        }
    }
    v
}

/// The critic shape of the design: k = 2, input 23, 256x256, LN.
pub fn critic() -> MlpSpec {
    spec(2, 23, &[256, 256], 1, true)
}

/// The actor shape: input 17, 256x256, output 12 (mean + log-std of 6).
pub fn actor() -> MlpSpec {
    spec(1, 17, &[256, 256], 12, false)
}
