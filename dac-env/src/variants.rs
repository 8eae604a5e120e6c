//! Task variants: `TASK@key=value[,key=value]` names, and the reward
//! wrapper they build (the cheetah-run variants of the paper's Figure 3).
//!
//! - `reward_scale=c`: the reward is multiplied by `c`;
//! - `reward_noise=σ`: Gaussian noise `σ·N(0, 1)` is added to the reward
//!   (after scaling), drawn from the wrapper's own generator, seeded from
//!   the environment's seed and reseeded with it at `reset(Some(seed))`, so
//!   one seed gives one noise sequence and the task's own draws are
//!   unchanged.

use dac_core::env::{ActionSpec, Env, EnvError, EnvSnapshot, ObservationSpec, StepOutcome};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The variant keys, in the order errors list them.
pub const VARIANT_KEYS: &[&str] = &["reward_scale", "reward_noise"];

/// A parsed task name: the base task (aliases resolved) and its variant.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSpec {
    /// The base task's DMC name (e.g. `"cheetah-run"`).
    pub base: &'static str,
    /// The variant (identity when the name has no `@`).
    pub variant: Variant,
}

/// Reward transformations applied on top of a task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variant {
    /// Factor on the reward (1: unchanged).
    pub reward_scale: f64,
    /// Standard deviation of the additive Gaussian reward noise (0: none).
    pub reward_noise: f64,
}

impl Default for Variant {
    fn default() -> Self {
        Variant {
            reward_scale: 1.0,
            reward_noise: 0.0,
        }
    }
}

impl Variant {
    /// Whether this variant changes nothing.
    pub fn is_identity(&self) -> bool {
        *self == Variant::default()
    }
}

fn bad(name: &str, what: String) -> EnvError {
    EnvError::Other(format!("task {name:?}: {what}"))
}

/// Parses `TASK[@key=value[,key=value]]`; `resolve` maps the base name to
/// its canonical DMC name (or the unknown-task error).
pub(crate) fn parse(
    name: &str,
    resolve: impl Fn(&str) -> Result<&'static str, EnvError>,
) -> Result<TaskSpec, EnvError> {
    let (base, rest) = match name.split_once('@') {
        Some((b, r)) => (b, Some(r)),
        None => (name, None),
    };
    let base = resolve(base)?;
    let mut variant = Variant::default();
    let Some(rest) = rest else {
        return Ok(TaskSpec { base, variant });
    };
    let allowed = VARIANT_KEYS.join(", ");
    if rest.is_empty() {
        return Err(bad(
            name,
            format!("nothing after '@'; expected key=value with keys {allowed}"),
        ));
    }
    let mut seen: Vec<&str> = Vec::new();
    for item in rest.split(',') {
        let Some((key, value)) = item.split_once('=') else {
            return Err(bad(
                name,
                format!("variant {item:?} is not key=value; allowed keys: {allowed}"),
            ));
        };
        let key = key.trim();
        if !VARIANT_KEYS.contains(&key) {
            return Err(bad(
                name,
                format!("unknown variant key {key:?}; allowed keys: {allowed}"),
            ));
        }
        if seen.contains(&key) {
            return Err(bad(name, format!("variant key {key:?} given twice")));
        }
        seen.push(key);
        let v: f64 = value
            .trim()
            .parse()
            .map_err(|_| bad(name, format!("{key} = {value:?} is not a number")))?;
        match key {
            "reward_scale" if v.is_finite() => variant.reward_scale = v,
            "reward_noise" if v.is_finite() && v >= 0.0 => variant.reward_noise = v,
            "reward_scale" => {
                return Err(bad(
                    name,
                    format!("reward_scale = {v}; allowed: a finite number"),
                ));
            }
            _ => {
                return Err(bad(
                    name,
                    format!("reward_noise = {v}; allowed: a finite number >= 0"),
                ));
            }
        }
    }
    Ok(TaskSpec { base, variant })
}

/// Mixes the environment seed into the noise stream's seed (SplitMix64
/// finaliser), so the noise generator is independent of the task's.
fn noise_seed(seed: u64) -> u64 {
    let mut z = seed ^ 0x6E01_5E5E_ED00_0001;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Applies a [`Variant`] to the rewards of any environment.
#[derive(Debug)]
pub struct RewardVariant<E> {
    inner: E,
    variant: Variant,
    rng: Xoshiro256PlusPlus,
}

impl<E: Env> RewardVariant<E> {
    /// Wraps `inner`; `seed` seeds the noise stream (use the env's seed).
    pub fn new(inner: E, variant: Variant, seed: u64) -> Self {
        RewardVariant {
            inner,
            variant,
            rng: Xoshiro256PlusPlus::seed_from_u64(noise_seed(seed)),
        }
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// The wrapped environment, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }

    /// The variant applied.
    pub fn variant(&self) -> Variant {
        self.variant
    }
}

impl<E: Env> Env for RewardVariant<E> {
    fn observation_spec(&self) -> ObservationSpec {
        self.inner.observation_spec()
    }

    fn action_spec(&self) -> ActionSpec {
        self.inner.action_spec()
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        if let Some(seed) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(noise_seed(seed));
        }
        self.inner.reset(seed, obs)
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        let mut out = self.inner.step(action, obs)?;
        out.reward *= self.variant.reward_scale;
        if self.variant.reward_noise > 0.0 {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            out.reward += self.variant.reward_noise * n;
        }
        Ok(out)
    }

    /// The inner environment's snapshot plus the noise generator.
    fn snapshot(&self) -> Option<EnvSnapshot> {
        let mut s = self.inner.snapshot()?;
        s.rngs.insert(NOISE_RNG.into(), self.rng.clone());
        Some(s)
    }

    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<(), EnvError> {
        let rng = snapshot.rng(NOISE_RNG)?.clone();
        self.inner.restore(snapshot)?;
        self.rng = rng;
        Ok(())
    }
}

/// The noise generator's entry in an [`EnvSnapshot`].
const NOISE_RNG: &str = "reward_noise";
