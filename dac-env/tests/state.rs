//! The state API: `physics_state` / `set_physics_state` round-trip exactly
//! on every task, bad states are refused with the field named, the model
//! edits travel with the state, and the observation spec lists dm_control's
//! keys.

use dac_core::env::Env;
use dac_env::{DmcEnv, ModelField, TASKS, make_dmc};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Resets with `seed` and takes `steps` random steps.
fn advanced(name: &str, seed: u64, steps: usize) -> DmcEnv {
    let mut env = make_dmc(name, seed).unwrap();
    let mut obs = vec![0.0f32; env.info().obs_dim];
    env.reset(None, &mut obs).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let spec = env.action_spec();
    let mut a = vec![0.0f32; spec.dim()];
    for _ in 0..steps {
        let unit: Vec<f32> = (0..spec.dim())
            .map(|_| rng.random_range(-1.0..=1.0))
            .collect();
        spec.rescale_from_unit(&unit, &mut a);
        env.step(&a, &mut obs).unwrap();
    }
    env
}

#[test]
fn states_round_trip_and_continue_exactly_on_every_task() {
    for t in TASKS {
        let steps = if t.obs_dim > 60 { 5 } else { 30 };
        let mut a = advanced(t.name, 1, steps);
        let state = a.physics_state();
        assert_eq!(state.model.len(), a.model_edits().len(), "{}", t.name);
        // A second instance in another episode (other targets, other pose).
        let mut b = advanced(t.name, 2, 3);
        assert_ne!(b.physics_state(), state, "{}: seeds 1 and 2 differ", t.name);
        b.set_physics_state(&state).unwrap();
        b.set_step_count(a.step_count()).unwrap();
        assert_eq!(b.physics_state(), state, "{}: round trip", t.name);
        // b continues a's uninterrupted episode bit for bit.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let (mut fa, mut fb) = (vec![0.0f32; t.obs_dim], vec![0.0f32; t.obs_dim]);
        for k in 0..10 {
            let act: Vec<f32> = (0..t.action_dim)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect();
            let ra = a.step(&act, &mut fa).unwrap();
            let rb = b.step(&act, &mut fb).unwrap();
            assert_eq!(a.physics_state(), b.physics_state(), "{} step {k}", t.name);
            assert_eq!(fa, fb, "{} step {k}", t.name);
            assert_eq!(ra, rb, "{} step {k}", t.name);
        }
        assert_eq!(a.step_count(), b.step_count());
        // Right after set_physics_state both run mj_forward on one state:
        // exact (f64) observations and rewards agree, model edits included.
        let state = a.physics_state();
        a.set_physics_state(&state).unwrap();
        b.set_physics_state(&state).unwrap();
        let (mut oa, mut ob) = (vec![0.0; t.obs_dim], vec![0.0; t.obs_dim]);
        a.observe_f64(&mut oa).unwrap();
        b.observe_f64(&mut ob).unwrap();
        assert_eq!(oa, ob, "{}: observations", t.name);
        assert_eq!(a.reward().to_bits(), b.reward().to_bits(), "{}", t.name);
    }
}

#[test]
fn without_the_warm_start_a_contact_rich_task_drifts() {
    // The warm start is part of the state for a reason: quadruped on the
    // floor with a zeroed warm start ends up elsewhere.
    let mut a = advanced("quadruped-run", 1, 60);
    let mut state = a.physics_state();
    assert!(state.qacc_warmstart.iter().any(|&x| x != 0.0));
    state.qacc_warmstart.fill(0.0);
    let mut b = advanced("quadruped-run", 2, 3);
    b.set_physics_state(&state).unwrap();
    let act = vec![0.3f32; 12];
    let (mut fa, mut fb) = (vec![0.0f32; 78], vec![0.0f32; 78]);
    for _ in 0..5 {
        a.step(&act, &mut fa).unwrap();
        b.step(&act, &mut fb).unwrap();
    }
    assert_ne!(a.physics_state().qpos, b.physics_state().qpos);
}

#[test]
fn model_edits_travel_with_the_state() {
    // (task, edited arrays) per docs/references.md, DMC §4.
    let expected: &[(&str, &[ModelField])] = &[
        ("fish-swim", &[ModelField::GeomPos]),
        (
            "swimmer-swimmer6",
            &[ModelField::GeomPos, ModelField::LightPos],
        ),
        (
            "finger-spin",
            &[
                ModelField::DofDamping,
                ModelField::SiteRgba,
                ModelField::SiteRgba,
            ],
        ),
        (
            "finger-turn_easy",
            &[ModelField::SitePos, ModelField::SiteSize],
        ),
        (
            "finger-turn_hard",
            &[ModelField::SitePos, ModelField::SiteSize],
        ),
        ("reacher-easy", &[ModelField::GeomSize, ModelField::GeomPos]),
        ("reacher-hard", &[ModelField::GeomSize, ModelField::GeomPos]),
    ];
    for t in TASKS.iter().filter(|t| !t.name.starts_with("dog")) {
        let env = make_dmc(t.name, 0).unwrap();
        let fields: Vec<ModelField> = env.model_edits().iter().map(|e| e.field).collect();
        let want = expected
            .iter()
            .find(|e| e.0 == t.name)
            .map(|e| e.1.to_vec())
            .unwrap_or_default();
        assert_eq!(fields, want, "{}", t.name);
    }
    // The reacher target of episode 1 moves into an instance in episode 2,
    // and with it the reward.
    let mut a = advanced("reacher-hard", 1, 0);
    let mut b = advanced("reacher-hard", 2, 0);
    let sa = a.physics_state();
    let target = |e: &DmcEnv| e.physics_state().model[1].values.clone();
    assert_ne!(target(&a), target(&b));
    b.set_physics_state(&sa).unwrap();
    assert_eq!(target(&b), sa.model[1].values);
    a.set_physics_state(&sa).unwrap();
    let (mut oa, mut ob) = (vec![0.0; 6], vec![0.0; 6]);
    a.observe_f64(&mut oa).unwrap();
    b.observe_f64(&mut ob).unwrap();
    assert_eq!(oa[2..4], ob[2..4], "to_target");
}

#[test]
fn bad_states_are_refused_naming_the_field() {
    let mut env = advanced("finger-turn_hard", 1, 4);
    let good = env.physics_state();
    let check = |env: &mut DmcEnv, s: dac_env::PhysicsState, needle: &str| {
        let err = env.set_physics_state(&s).unwrap_err().to_string();
        assert!(err.contains(needle), "{err} lacks {needle}");
        assert!(err.contains("finger-turn_hard"), "{err}");
        assert_eq!(env.physics_state(), good, "state unchanged after {needle}");
    };
    let mut s = good.clone();
    s.qpos.push(0.0);
    check(&mut env, s, "qpos has length 4, expected 3");
    let mut s = good.clone();
    s.qacc_warmstart.clear();
    check(&mut env, s, "qacc_warmstart has length 0, expected 3");
    let mut s = good.clone();
    s.qvel[1] = f64::NAN;
    check(&mut env, s, "qvel[1] is NaN");
    let mut s = good.clone();
    s.ctrl.push(1.0);
    check(&mut env, s, "ctrl has length 3");
    let mut s = good.clone();
    s.model.pop();
    check(
        &mut env,
        s,
        "expected [site_pos[target], site_size[target]]",
    );
    let mut s = good.clone();
    s.model[0].values.pop();
    check(&mut env, s, "site_pos[target] has 2 values, expected 3");
    let mut s = good.clone();
    s.time = f64::INFINITY;
    check(&mut env, s, "time is inf");
    assert!(env.set_step_count(1000).is_err());
}

#[test]
fn observation_keys_are_dm_controls() {
    let keys = |name: &str| -> Vec<(&'static str, std::ops::Range<usize>)> {
        dac_env::task_info(name)
            .unwrap()
            .observation_keys()
            .into_iter()
            .map(|k| (k.name, k.range))
            .collect()
    };
    assert_eq!(
        keys("reacher-easy"),
        [("position", 0..2), ("to_target", 2..4), ("velocity", 4..6)]
    );
    assert_eq!(
        keys("finger-turn_easy"),
        [
            ("position", 0..4),
            ("velocity", 4..7),
            ("touch", 7..9),
            ("target_position", 9..11),
            ("dist_to_target", 11..12)
        ]
    );
    assert_eq!(
        keys("walker-walk"),
        [
            ("orientations", 0..14),
            ("height", 14..15),
            ("velocity", 15..24)
        ]
    );
    let dog: Vec<&str> = keys("dog-trot").iter().map(|k| k.0).collect();
    assert_eq!(
        dog,
        [
            "joint_angles",
            "joint_velocites",
            "torso_pelvis_height",
            "z_projection",
            "torso_com_velocity",
            "inertial_sensors",
            "foot_forces",
            "touch_sensors",
            "actuator_state"
        ]
    );
    for t in TASKS {
        let k = t.observation_keys();
        assert_eq!(k.last().unwrap().range.end, t.obs_dim, "{}", t.name);
    }
    let env = make_dmc("walker-run", 0).unwrap();
    assert_eq!(env.observation_keys(), env.info().observation_keys());
}
