//! Whole episodes with random actions on every task: finite observations,
//! rewards in [0, 1], truncation after 1000 steps, determinism per seed.

use dac_core::env::{Env, EnvError};
use dac_env::{EPISODE_STEPS, TASKS, make};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Runs `steps` steps of one episode with uniform random actions (the whole
/// episode when `steps` is [`EPISODE_STEPS`]); returns every observation and
/// reward (bit patterns) for comparison.
fn rollout(name: &str, seed: u64, action_seed: u64, steps: usize) -> (Vec<u32>, Vec<u64>) {
    let mut env = make(name, seed).unwrap();
    let spec = env.action_spec();
    let mut obs = vec![0.0f32; env.observation_spec().dim];
    env.reset(None, &mut obs).unwrap();
    let mut all_obs: Vec<u32> = obs.iter().map(|x| x.to_bits()).collect();
    let mut rewards = Vec::new();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(action_seed);
    let mut unit = vec![0.0f32; spec.dim()];
    let mut action = vec![0.0f32; spec.dim()];
    for t in 0..steps {
        for u in &mut unit {
            *u = rng.random_range(-1.0f32..=1.0);
        }
        spec.rescale_from_unit(&unit, &mut action);
        let out = env
            .step(&action, &mut obs)
            .unwrap_or_else(|e| panic!("{name} seed {seed} step {t}: {e}"));
        assert!(
            (0.0..=1.0).contains(&out.reward),
            "{name} step {t}: reward {}",
            out.reward
        );
        assert!(obs.iter().all(|x| x.is_finite()), "{name} step {t}");
        assert!(!out.terminated, "{name}: no task terminates");
        assert_eq!(out.truncated, t + 1 == EPISODE_STEPS, "{name} step {t}");
        all_obs.extend(obs.iter().map(|x| x.to_bits()));
        rewards.push(out.reward.to_bits());
    }
    if steps == EPISODE_STEPS {
        assert!(matches!(
            env.step(&action, &mut obs),
            Err(EnvError::NeedsReset)
        ));
    }
    (all_obs, rewards)
}

#[test]
fn random_rollouts_stay_finite_and_rewards_in_unit_interval() {
    for t in TASKS {
        let (_, rewards) = rollout(t.name, 3, 4, EPISODE_STEPS);
        assert_eq!(rewards.len(), EPISODE_STEPS);
    }
}

#[test]
fn one_seed_gives_identical_rollouts() {
    for t in TASKS {
        // Dog and humanoid are the slow models: a shorter stretch suffices.
        let steps = if t.obs_dim > 60 { 150 } else { 500 };
        let a = rollout(t.name, 11, 12, steps);
        let b = rollout(t.name, 11, 12, steps);
        assert!(a == b, "{}: two rollouts with one seed differ", t.name);
    }
}

#[test]
fn two_seeds_give_different_initial_states() {
    for t in TASKS {
        let mut env = make(t.name, 0).unwrap();
        let dim = env.observation_spec().dim;
        let (mut a, mut b, mut c) = (vec![0.0f32; dim], vec![0.0f32; dim], vec![0.0f32; dim]);
        env.reset(Some(1), &mut a).unwrap();
        env.reset(Some(2), &mut b).unwrap();
        env.reset(Some(1), &mut c).unwrap();
        assert_ne!(
            a, b,
            "{}: seeds 1 and 2 give the same initial observation",
            t.name
        );
        assert_eq!(a, c, "{}: reseeding with 1 does not repeat", t.name);
        // reset(None) continues the generator: a new initial state.
        env.reset(None, &mut c).unwrap();
        assert_ne!(a, c, "{}: reset(None) repeated the state", t.name);
    }
}
