//! A diverging simulation (bad state → MuJoCo warning, or non-finite values)
//! is reported as `EnvError::Diverged`, nothing is written to the
//! observation, and the environment needs a reset.

use dac_core::env::{Env, EnvError};
use dac_env::{TASKS, make_dmc};

#[test]
fn huge_velocity_is_a_divergence_on_every_task() {
    for t in TASKS {
        let mut env = make_dmc(t.name, 5).unwrap();
        let dim = env.observation_spec().dim;
        let mut obs = vec![0.0f32; dim];
        env.reset(None, &mut obs).unwrap();
        env.sim_mut().qvel_mut()[0] = 1e12; // beyond mjMAXVAL → BADQVEL
        let mut out = vec![-7.0f32; dim];
        let action = vec![0.0f32; t.action_dim];
        match env.step(&action, &mut out) {
            Err(EnvError::Diverged { reason }) => {
                assert!(reason.contains(t.name), "{reason}");
                assert!(
                    reason.contains("BADQ") || reason.contains("non-finite"),
                    "{reason}"
                );
            }
            other => panic!("{}: expected Diverged, got {other:?}", t.name),
        }
        assert!(out.iter().all(|&x| x == -7.0), "{}: obs written", t.name);
        assert!(matches!(
            env.step(&action, &mut out),
            Err(EnvError::NeedsReset)
        ));
        env.reset(None, &mut obs).unwrap();
        env.step(&action, &mut obs).unwrap();
    }
}

#[test]
fn nan_position_is_a_divergence() {
    let mut env = make_dmc("cheetah-run", 1).unwrap();
    let mut obs = vec![0.0f32; 17];
    env.reset(None, &mut obs).unwrap();
    env.sim_mut().qpos_mut()[2] = f64::NAN;
    let err = env.step(&[0.0; 6], &mut obs).unwrap_err();
    assert!(matches!(err, EnvError::Diverged { .. }), "{err}");
    assert!(obs.iter().all(|x| x.is_finite()));
}

#[test]
fn the_warning_text_names_the_warning() {
    let mut env = make_dmc("hopper-hop", 1).unwrap();
    let mut obs = vec![0.0f32; 15];
    env.reset(None, &mut obs).unwrap();
    env.sim_mut().qpos_mut()[1] = f64::INFINITY;
    let err = env.step(&[0.0; 4], &mut obs).unwrap_err().to_string();
    assert!(err.contains("BADQPOS"), "{err}");
}
