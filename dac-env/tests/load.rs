//! Every task loads from the real model files with the spec's sizes, and the
//! registry rejects unknown names.

use dac_core::env::Env;
use dac_env::{TASKS, make, make_dmc};

/// (name, nq, nv, nu, na, obs) from the spec's table (dmc-tasks.md §3).
const SPEC: &[(&str, usize, usize, usize, usize, usize)] = &[
    ("cartpole-swingup_sparse", 2, 2, 1, 0, 5),
    ("cheetah-run", 9, 9, 6, 0, 17),
    ("fish-swim", 14, 13, 5, 0, 24),
    ("humanoid-run", 28, 27, 21, 0, 67),
    ("humanoid-stand", 28, 27, 21, 0, 67),
    ("humanoid-walk", 28, 27, 21, 0, 67),
    ("hopper-hop", 7, 7, 4, 0, 15),
    ("pendulum-swingup", 1, 1, 1, 0, 3),
    ("swimmer-swimmer6", 8, 8, 5, 0, 25),
    ("quadruped-run", 23, 22, 12, 12, 78),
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
    }
}

#[test]
fn action_bounds_come_from_the_model() {
    for &(name, ..) in SPEC {
        let env = make(name, 0).unwrap();
        let spec = env.action_spec();
        if name == "quadruped-run" {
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
