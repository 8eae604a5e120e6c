//! Every task loads from the real model files with dm_control's sizes, and the
//! registry rejects unknown names.

use dac_core::env::Env;
use dac_env::{TASKS, make, make_dmc};

/// (name, nq, nv, nu, na, obs) from docs/references.md, DMC §3.
const SPEC: &[(&str, usize, usize, usize, usize, usize)] = &[
    ("acrobot-swingup", 2, 2, 1, 0, 6),
    ("ball_in_cup-catch", 4, 4, 2, 0, 8),
    ("cartpole-balance", 2, 2, 1, 0, 5),
    ("cartpole-balance_sparse", 2, 2, 1, 0, 5),
    ("cartpole-swingup", 2, 2, 1, 0, 5),
    ("cartpole-swingup_sparse", 2, 2, 1, 0, 5),
    ("cheetah-run", 9, 9, 6, 0, 17),
    ("dog-run", 80, 79, 38, 38, 223),
    ("dog-stand", 80, 79, 38, 38, 223),
    ("dog-trot", 80, 79, 38, 38, 223),
    ("dog-walk", 80, 79, 38, 38, 223),
    ("finger-spin", 3, 3, 2, 0, 9),
    ("finger-turn_easy", 3, 3, 2, 0, 12),
    ("finger-turn_hard", 3, 3, 2, 0, 12),
    ("fish-swim", 14, 13, 5, 0, 24),
    ("hopper-hop", 7, 7, 4, 0, 15),
    ("hopper-stand", 7, 7, 4, 0, 15),
    ("humanoid-run", 28, 27, 21, 0, 67),
    ("humanoid-stand", 28, 27, 21, 0, 67),
    ("humanoid-walk", 28, 27, 21, 0, 67),
    ("pendulum-swingup", 1, 1, 1, 0, 3),
    ("quadruped-run", 23, 22, 12, 12, 78),
    ("quadruped-walk", 23, 22, 12, 12, 78),
    ("reacher-easy", 2, 2, 2, 0, 6),
    ("reacher-hard", 2, 2, 2, 0, 6),
    ("swimmer-swimmer6", 8, 8, 5, 0, 25),
    ("walker-run", 9, 9, 6, 0, 24),
    ("walker-stand", 9, 9, 6, 0, 24),
    ("walker-walk", 9, 9, 6, 0, 24),
];

/// (name, physics dt, n_sub_steps, RK4) from docs/references.md, DMC §3.
const TIMING: &[(&str, f64, usize, bool)] = &[
    ("acrobot", 0.01, 1, true),
    ("ball_in_cup", 0.002, 10, false),
    ("cartpole", 0.01, 1, true),
    ("cheetah", 0.01, 1, false),
    ("dog", 0.005, 3, false),
    ("finger", 0.01, 2, false),
    ("fish", 0.004, 10, false),
    ("hopper", 0.005, 4, false),
    ("humanoid", 0.005, 5, false),
    ("pendulum", 0.02, 1, false),
    ("quadruped", 0.005, 4, false),
    ("reacher", 0.02, 1, false),
    ("swimmer", 0.002, 15, false),
    ("walker", 0.0025, 10, false),
];

#[test]
fn every_task_loads_with_the_spec_sizes() {
    assert_eq!(TASKS.len(), SPEC.len());
    for &(name, nq, nv, nu, na, obs) in SPEC {
        let env = make_dmc(name, 0).unwrap_or_else(|e| panic!("{name}: {e}"));
        let sim = env.sim();
        assert_eq!(
            (sim.nq(), sim.nv(), sim.nu(), sim.na()),
            (nq, nv, nu, na),
            "{name}"
        );
        assert_eq!(env.observation_spec().dim, obs, "{name}");
        assert_eq!(env.action_spec().dim(), nu, "{name}");
        let info = dac_env::task_info(name).unwrap();
        assert_eq!((info.obs_dim, info.action_dim), (obs, nu), "{name}");
        let keys: usize = info.obs_keys.iter().map(|k| k.1).sum();
        assert_eq!(keys, obs, "{name}: observation keys add up to obs_dim");
        let domain = name.split('-').next().unwrap();
        let &(_, dt, n_sub, rk4) = TIMING.iter().find(|t| t.0 == domain).unwrap();
        assert_eq!(sim.timestep(), dt, "{name}");
        assert_eq!(info.n_sub_steps, n_sub, "{name}");
        assert_eq!(sim.is_rk4(), rk4, "{name}");
        // time limit / control timestep = 1000 steps (§1).
        let steps = dac_env::EPISODE_STEPS as f64 * dt * n_sub as f64;
        assert!(steps > 9.9 && steps < 40.1, "{name}: {steps} s episodes");
    }
}

#[test]
fn the_paper_sets_are_the_specs() {
    use dac_env::{PaperSet, tasks_in};
    let table2 = [
        "cartpole-swingup_sparse",
        "cheetah-run",
        "fish-swim",
        "hopper-hop",
        "humanoid-run",
        "humanoid-stand",
        "humanoid-walk",
        "pendulum-swingup",
        "quadruped-run",
        "swimmer-swimmer6",
    ];
    let table3 = [
        "acrobot-swingup",
        "ball_in_cup-catch",
        "cartpole-balance",
        "cartpole-balance_sparse",
        "cartpole-swingup",
        "cartpole-swingup_sparse",
        "finger-spin",
        "finger-turn_easy",
        "finger-turn_hard",
        "hopper-hop",
        "hopper-stand",
        "pendulum-swingup",
        "reacher-easy",
        "reacher-hard",
        "walker-run",
        "walker-stand",
        "walker-walk",
    ];
    let sorted = |mut v: Vec<&'static str>| {
        v.sort();
        v
    };
    assert_eq!(sorted(tasks_in(PaperSet::Table2)), table2);
    assert_eq!(sorted(tasks_in(PaperSet::Table3)), table3);
    assert_eq!(
        sorted(tasks_in(PaperSet::Dog)),
        ["dog-run", "dog-stand", "dog-trot", "dog-walk"]
    );
    let none: Vec<_> = TASKS
        .iter()
        .filter(|t| t.sets.is_empty())
        .map(|t| t.name)
        .collect();
    assert_eq!(none, ["quadruped-walk"]);
    assert_eq!(TASKS.len(), 29);
}

#[test]
fn cup_catch_is_an_alias_of_ball_in_cup_catch() {
    let info = dac_env::task_info("cup-catch").unwrap();
    assert_eq!(info.name, "ball_in_cup-catch");
    let env = make_dmc("cup-catch", 0).unwrap();
    assert_eq!(env.info().name, "ball_in_cup-catch");
}

#[test]
fn action_bounds_come_from_the_model() {
    // One dog task stands for the four (one model; loading it takes a second).
    for &(name, ..) in SPEC
        .iter()
        .filter(|s| !s.0.starts_with("dog-") || s.0 == "dog-run")
    {
        let env = make(name, 0).unwrap();
        let spec = env.action_spec();
        if name.starts_with("quadruped") {
            let hi: Vec<f32> = spec.high.clone();
            assert_eq!(&hi[..3], &[1.0, 1.1, 0.8]);
            assert_eq!(&spec.low[..3], &[-1.0, -1.0, -0.8]);
        } else {
            assert!(spec.low.iter().all(|&l| l == -1.0), "{name}");
            assert!(spec.high.iter().all(|&h| h == 1.0), "{name}");
        }
    }
}

#[test]
fn unknown_task_lists_the_allowed_names() {
    let err = make("cheetah-walk", 0)
        .err()
        .expect("must fail")
        .to_string();
    assert!(err.contains("cheetah-walk"), "{err}");
    for t in TASKS {
        assert!(err.contains(t.name), "{err} lacks {}", t.name);
    }
}

#[test]
fn step_before_reset_and_bad_actions_are_errors() {
    let mut env = make("cheetah-run", 0).unwrap();
    let mut obs = vec![0.0; 17];
    let a = vec![0.0; 6];
    assert!(matches!(
        env.step(&a, &mut obs),
        Err(dac_core::env::EnvError::NeedsReset)
    ));
    env.reset(Some(1), &mut obs).unwrap();
    assert!(matches!(
        env.step(&[0.0; 5], &mut obs),
        Err(dac_core::env::EnvError::InvalidAction(_))
    ));
    assert!(matches!(
        env.step(&[0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0], &mut obs),
        Err(dac_core::env::EnvError::InvalidAction(_))
    ));
    assert!(env.reset(None, &mut [0.0; 3]).is_err());
}

#[test]
fn edited_models_have_the_spec_sensors() {
    let q = make_dmc("quadruped-run", 0).unwrap();
    assert_eq!(q.sim().nsensor(), 12, "quadruped: rangefinders removed");
    let kinds = dac_env::sim::ObjKind::Geom;
    for gone in ["wall_px", "wall_py", "wall_nx", "wall_ny", "terrain"] {
        assert!(q.sim().id(kinds, gone).is_err(), "{gone} removed");
    }
    let floor = q.sim().id(kinds, "floor").unwrap();
    assert_eq!(
        &q.sim().geom_size()[3 * floor..3 * floor + 3],
        &[100.0, 100.0, 0.5]
    );
    let w = make_dmc("quadruped-walk", 0).unwrap();
    let floor = w.sim().id(kinds, "floor").unwrap();
    assert_eq!(
        &w.sim().geom_size()[3 * floor..3 * floor + 3],
        &[10.0, 10.0, 0.5],
        "walk: floor 20 x 0.5 m"
    );
    assert_eq!(
        (w.sim().nbody(), w.sim().njnt(), w.sim().ngeom()),
        (18, 17, 20)
    );
    assert_eq!(w.sim().nsensordata(), 36);
    // Dog: floor F = 15 x speed (min 15), ball, target, walls and two cameras gone.
    for (name, f) in [("dog-stand", 15.0), ("dog-trot", 45.0), ("dog-run", 135.0)] {
        let d = make_dmc(name, 0).unwrap();
        let s = d.sim();
        let floor = s.id(kinds, "floor").unwrap();
        assert_eq!(
            &s.geom_size()[3 * floor..3 * floor + 3],
            &[f, f, 0.1],
            "{name}"
        );
        for gone in ["target", "wall_px", "wall_nx", "wall_py", "wall_ny"] {
            assert!(s.id(kinds, gone).is_err(), "{name}: {gone} removed");
        }
        assert!(s.id(dac_env::sim::ObjKind::Body, "ball").is_err());
        assert_eq!(s.njnt(), 74, "{name}: root + 73 hinges");
    }
    let s = make_dmc("swimmer-swimmer6", 0).unwrap();
    assert_eq!((s.sim().nsensor(), s.sim().nsensordata()), (16, 48));
    assert_eq!(s.sim().nbody(), 1 + 6, "world + head + 5 segments");
    assert!(s.sim().id(dac_env::sim::ObjKind::Joint, "joint_4").is_ok());
    assert!(
        s.sim()
            .id(dac_env::sim::ObjKind::Actuator, "motor_0")
            .is_ok()
    );
    let lim =
        s.sim().jnt_range()[2 * s.sim().id(dac_env::sim::ObjKind::Joint, "joint_0").unwrap() + 1];
    assert!((lim - 60f64.to_radians()).abs() < 1e-12);
}
