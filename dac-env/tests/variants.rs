//! Task variants `TASK@key=value[,key=value]`: parsing with clear errors,
//! reward scaling, and additive Gaussian reward noise on its own seeded
//! stream (the cheetah-run variants of the paper's Figure 3).

use dac_core::env::Env;
use dac_env::{make, make_dmc, parse_task};

/// Rewards and observations (bits) of `steps` steps with a fixed action
/// sequence; `reseed` resets with `Some(seed)` instead of `None`.
fn run(name: &str, seed: u64, steps: usize, reseed: Option<u64>) -> (Vec<f64>, Vec<u32>) {
    let mut env = make(name, seed).unwrap();
    let dim = env.observation_spec().dim;
    let nu = env.action_spec().dim();
    let mut obs = vec![0.0f32; dim];
    env.reset(reseed, &mut obs).unwrap();
    let mut rewards = Vec::new();
    let mut all = Vec::new();
    for t in 0..steps {
        let a: Vec<f32> = (0..nu)
            .map(|i| (((t * 7 + i * 3) % 11) as f32 / 5.5) - 1.0)
            .collect();
        let out = env.step(&a, &mut obs).unwrap();
        rewards.push(out.reward);
        all.extend(obs.iter().map(|x| x.to_bits()));
    }
    (rewards, all)
}

#[test]
fn names_parse_into_base_and_variant() {
    let s = parse_task("cheetah-run@reward_scale=10").unwrap();
    assert_eq!(s.base, "cheetah-run");
    assert_eq!(
        (s.variant.reward_scale, s.variant.reward_noise),
        (10.0, 0.0)
    );
    let s = parse_task("cup-catch@reward_noise=0.5,reward_scale=2").unwrap();
    assert_eq!(s.base, "ball_in_cup-catch");
    assert_eq!((s.variant.reward_scale, s.variant.reward_noise), (2.0, 0.5));
    assert!(parse_task("walker-walk").unwrap().variant.is_identity());
    // A variant changes no size.
    let info = dac_env::task_info("cheetah-run@reward_noise=0.5").unwrap();
    assert_eq!((info.name, info.obs_dim), ("cheetah-run", 17));
}

#[test]
fn bad_variants_name_the_key_and_the_allowed_keys() {
    let err = |name: &str| make(name, 0).err().expect(name).to_string();
    let e = err("cheetah-run@reward_scal=10");
    assert!(
        e.contains("\"reward_scal\"") && e.contains("reward_scale, reward_noise"),
        "{e}"
    );
    let e = err("cheetah-run@reward_scale");
    assert!(
        e.contains("not key=value") && e.contains("reward_noise"),
        "{e}"
    );
    let e = err("cheetah-run@reward_scale=ten");
    assert!(
        e.contains("reward_scale") && e.contains("not a number"),
        "{e}"
    );
    let e = err("cheetah-run@reward_noise=-1");
    assert!(e.contains("reward_noise = -1") && e.contains(">= 0"), "{e}");
    let e = err("cheetah-run@reward_scale=inf");
    assert!(e.contains("finite"), "{e}");
    let e = err("cheetah-run@");
    assert!(e.contains("nothing after '@'"), "{e}");
    let e = err("cheetah-run@reward_scale=1,reward_scale=2");
    assert!(e.contains("given twice"), "{e}");
    let e = err("cheetah-walk@reward_scale=2");
    assert!(e.contains("unknown DMC task \"cheetah-walk\""), "{e}");
    let e = make_dmc("cheetah-run@reward_scale=2", 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("use dac_env::make"), "{e}");
}

#[test]
fn reward_scale_multiplies_and_leaves_the_task_alone() {
    let (base, obs) = run("walker-stand", 3, 200, None);
    let (scaled, obs_s) = run("walker-stand@reward_scale=10", 3, 200, None);
    assert_eq!(obs, obs_s, "same observations");
    assert!(base.iter().any(|&r| r > 0.0), "some reward to scale");
    for (b, s) in base.iter().zip(&scaled) {
        assert_eq!(*s, 10.0 * b);
    }
}

#[test]
fn reward_noise_is_gaussian_on_its_own_seeded_stream() {
    let (base, obs) = run("cheetah-run", 3, 1000, None);
    let (noisy, obs_n) = run("cheetah-run@reward_noise=0.5", 3, 1000, None);
    assert_eq!(obs, obs_n, "the task's own draws are untouched");
    let noise: Vec<f64> = noisy.iter().zip(&base).map(|(n, b)| n - b).collect();
    let n = noise.len() as f64;
    let mean = noise.iter().sum::<f64>() / n;
    let sd = (noise.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    assert!(mean.abs() < 4.0 * 0.5 / n.sqrt(), "noise mean {mean}");
    assert!((sd - 0.5).abs() < 0.05, "noise std {sd}");
    // One seed, one noise sequence; reseeding at reset repeats it.
    let (again, _) = run("cheetah-run@reward_noise=0.5", 3, 1000, None);
    assert_eq!(noisy, again);
    let (reseeded, _) = run("cheetah-run@reward_noise=0.5", 99, 1000, Some(3));
    assert_eq!(noisy, reseeded, "reset(Some(3)) reseeds the noise");
    let (other, _) = run("cheetah-run@reward_noise=0.5", 4, 1000, Some(3));
    assert_eq!(noisy, other);
    let (diff, _) = run("cheetah-run@reward_noise=0.5", 5, 50, None);
    assert_ne!(noisy[..50], diff[..], "another seed, other noise");
    // Scale first, then noise.
    let (both, _) = run(
        "cheetah-run@reward_scale=10,reward_noise=0.5",
        3,
        1000,
        None,
    );
    for ((b, s), z) in both.iter().zip(&base).zip(&noise) {
        assert!((b - (10.0 * s + z)).abs() < 1e-12);
    }
}
