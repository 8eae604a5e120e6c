//! The stepping sequence (docs/references.md, DMC §1): `mj_step2`, `mj_step` × (n−1),
//! `mj_step1`, so acceleration-stage sensors are those of the state before
//! the last physics sub-step.

use dac_core::env::Env;
use dac_env::make_dmc;

#[test]
fn acceleration_sensors_are_from_before_the_last_sub_step() {
    let mut a = make_dmc("quadruped-run", 3).unwrap();
    let mut obs = vec![0.0f32; 78];
    a.reset(None, &mut obs).unwrap();
    // Let it fall onto the floor so the feet carry load.
    for _ in 0..60 {
        a.step(&[0.0; 12], &mut obs).unwrap();
    }
    // One control step by hand, keeping the state before the last sub-step.
    let sim = a.sim_mut();
    sim.ctrl_mut().fill(0.3);
    sim.step2().unwrap();
    sim.step().unwrap();
    sim.step().unwrap();
    let (q, v, act) = (sim.qpos().to_vec(), sim.qvel().to_vec(), sim.act().to_vec());
    sim.step().unwrap();
    sim.step1().unwrap();
    let stale = sim.sensordata().to_vec();
    let slot = sim.sensor_slot("force_toe_front_left").unwrap();
    // mj_forward at the earlier state on a second copy of the model.
    let mut b = make_dmc("quadruped-run", 3).unwrap();
    b.reset(None, &mut obs).unwrap();
    let s = b.sim_mut();
    s.qpos_mut().copy_from_slice(&q);
    s.qvel_mut().copy_from_slice(&v);
    s.act_mut().copy_from_slice(&act);
    s.ctrl_mut().fill(0.3);
    s.forward().unwrap();
    let fresh = s.sensordata().to_vec();
    let f = |d: &[f64]| d[slot.adr..slot.adr + 3].to_vec();
    let (fs, ff) = (f(&stale), f(&fresh));
    let norm: f64 = fs.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(norm > 1e-3, "toe force {fs:?}: the foot should be loaded");
    for (x, y) in fs.iter().zip(&ff) {
        assert!(
            (x - y).abs() <= 1e-4 * (1.0 + norm),
            "stale {fs:?} vs forward at s_(n-1) {ff:?}"
        );
    }
}

#[test]
fn env_step_is_the_legacy_sequence() {
    // The environment's step equals Sim::legacy_step(n) with ctrl = action,
    // bit for bit, for an Euler task (hopper, n = 4) and the RK4 cartpole.
    for (name, nu) in [("hopper-hop", 4), ("cartpole-swingup_sparse", 1)] {
        let mut a = make_dmc(name, 8).unwrap();
        let mut b = make_dmc(name, 8).unwrap();
        let dim = a.observation_spec().dim;
        let (mut oa, mut ob) = (vec![0.0f32; dim], vec![0.0f32; dim]);
        a.reset(None, &mut oa).unwrap();
        b.reset(None, &mut ob).unwrap();
        let n = a.info().n_sub_steps;
        for t in 0..20 {
            let action: Vec<f32> = (0..nu)
                .map(|i| ((t * 7 + i * 3) % 11) as f32 / 5.5 - 1.0)
                .collect();
            a.step(&action, &mut oa).unwrap();
            let s = b.sim_mut();
            for (c, &x) in s.ctrl_mut().iter_mut().zip(&action) {
                *c = f64::from(x);
            }
            s.legacy_step(n).unwrap();
            assert_eq!(a.sim().qpos(), b.sim().qpos(), "{name} step {t}");
            assert_eq!(
                a.sim().sensordata(),
                b.sim().sensordata(),
                "{name} step {t}"
            );
        }
        // And it matches n × mj_step + mj_step1 up to round-off.
        let mut c = make_dmc(name, 8).unwrap();
        c.reset(None, &mut ob).unwrap();
        let s = c.sim_mut();
        for t in 0..20 {
            let action: Vec<f32> = (0..nu)
                .map(|i| ((t * 7 + i * 3) % 11) as f32 / 5.5 - 1.0)
                .collect();
            for (c, &x) in s.ctrl_mut().iter_mut().zip(&action) {
                *c = f64::from(x);
            }
            for _ in 0..n {
                s.step().unwrap();
            }
            s.step1().unwrap();
        }
        for (x, y) in a.sim().qpos().iter().zip(c.sim().qpos()) {
            assert!((x - y).abs() < 1e-6, "{name}: {x} vs {y}");
        }
    }
}
