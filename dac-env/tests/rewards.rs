//! `tolerance` for every sigmoid, and each task's reward and observation on
//! hand-constructed states, against values worked out by hand from the spec
//! (shared/spec/dmc-tasks.md §2–3).

use dac_core::env::Env;
use dac_env::tolerance::{Sigmoid, check_value_at_margin, tolerance};
use dac_env::{DmcEnv, make_dmc};

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: got {a}, expected {b}"
    );
}

#[test]
fn tolerance_in_bounds_is_one_and_margin_zero_is_an_indicator() {
    for s in [
        Sigmoid::Gaussian,
        Sigmoid::Hyperbolic,
        Sigmoid::LongTail,
        Sigmoid::Reciprocal,
        Sigmoid::Cosine,
        Sigmoid::Linear,
        Sigmoid::Quadratic,
        Sigmoid::TanhSquared,
    ] {
        assert_eq!(tolerance(0.5, 0.0, 1.0, 0.3, s, 0.1), 1.0, "{s:?}");
        assert_eq!(tolerance(1.0, 0.0, 1.0, 0.3, s, 0.1), 1.0, "{s:?}");
        assert_eq!(tolerance(1.5, 0.0, 1.0, 0.0, s, 0.1), 0.0, "{s:?}");
        assert_eq!(tolerance(1.0, 0.0, 1.0, 0.0, s, 0.1), 1.0, "{s:?}");
        // At one margin from either bound the value is value_at_margin.
        close(
            tolerance(1.3, 0.0, 1.0, 0.3, s, 0.1),
            0.1,
            &format!("{s:?} above"),
        );
        close(
            tolerance(-0.3, 0.0, 1.0, 0.3, s, 0.1),
            0.1,
            &format!("{s:?} below"),
        );
        assert!(check_value_at_margin(0.1, s).is_ok());
        assert!(check_value_at_margin(1.0, s).is_err());
    }
}

#[test]
fn tolerance_sigmoid_values_by_hand() {
    // d = 2 (x = 3, bounds (0, 1), margin 1), v = 0.1 unless stated.
    let t = |s, v| tolerance(3.0, 0.0, 1.0, 1.0, s, v);
    // gaussian: exp(-½ (2k)²), k² = -2 ln 0.1 → 0.1^4.
    close(t(Sigmoid::Gaussian, 0.1), 1e-4, "gaussian");
    // hyperbolic: 1/cosh(2 arccosh 10) = 1/(2·10² − 1).
    close(t(Sigmoid::Hyperbolic, 0.1), 1.0 / 199.0, "hyperbolic");
    // long_tail: 1/((2·3)² + 1).
    close(t(Sigmoid::LongTail, 0.1), 1.0 / 37.0, "long_tail");
    // reciprocal: 1/(2·9 + 1).
    close(t(Sigmoid::Reciprocal, 0.1), 1.0 / 19.0, "reciprocal");
    // tanh_squared: 1 − tanh(2 artanh √0.9)²; tanh(2a) = 2t/(1+t²), t = √0.9.
    let tt = 2.0 * 0.9f64.sqrt() / 1.9;
    close(t(Sigmoid::TanhSquared, 0.1), 1.0 - tt * tt, "tanh_squared");
    // Finite-support sigmoids are 0 at d·k ≥ 1.
    assert_eq!(t(Sigmoid::Linear, 0.0), 0.0);
    assert_eq!(t(Sigmoid::Quadratic, 0.0), 0.0);
    assert_eq!(t(Sigmoid::Cosine, 0.0), 0.0);
    // d = 0.5 (x = 1.5).
    let h = |s, v| tolerance(1.5, 0.0, 1.0, 1.0, s, v);
    close(h(Sigmoid::Linear, 0.0), 0.5, "linear");
    close(h(Sigmoid::Linear, 0.5), 0.75, "linear v .5");
    close(h(Sigmoid::Quadratic, 0.0), 0.75, "quadratic");
    close(h(Sigmoid::Cosine, 0.0), 0.5, "cosine");
    close(
        h(Sigmoid::Gaussian, 0.1),
        0.1f64.powf(0.25),
        "gaussian d=.5",
    );
    // The closed forms of §2.
    close(
        tolerance(4.0, 10.0, f64::INFINITY, 10.0, Sigmoid::Linear, 0.0),
        0.4,
        "clip(x/10)",
    );
    close(
        tolerance(1.5, 2.0, f64::INFINITY, 1.0, Sigmoid::Linear, 0.5),
        0.75,
        "clip(x/2)",
    );
    close(
        tolerance(0.5, 0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0),
        0.75,
        "1 - c²",
    );
}

/// Sets a state with `f`, runs `mj_forward`, returns (observation, reward).
fn at(env: &mut DmcEnv, f: impl FnOnce(&mut dac_env::Sim)) -> (Vec<f64>, f64) {
    let mut obs = vec![0.0f32; env.observation_spec().dim];
    env.reset(Some(0), &mut obs).unwrap();
    let sim = env.sim_mut();
    sim.reset_data().unwrap();
    f(sim);
    sim.forward().unwrap();
    let mut o = vec![0.0; env.observation_spec().dim];
    env.observe(&mut o).unwrap();
    (o, env.reward())
}

#[test]
fn cheetah_reward_is_clipped_speed_over_ten() {
    let mut env = make_dmc("cheetah-run", 0).unwrap();
    for (v, r) in [(5.0, 0.5), (12.0, 1.0), (-3.0, 0.0), (0.0, 0.0)] {
        let (o, reward) = at(&mut env, |s| {
            s.qpos_mut()[3] = 0.2;
            s.qvel_mut()[0] = v;
        });
        close(reward, r, &format!("cheetah speed {v}"));
        assert_eq!(o[2], 0.2, "position = qpos[1:]");
        assert_eq!(o[8], v, "velocity = qvel");
    }
}

#[test]
fn cartpole_sparse_reward_and_observation() {
    let mut env = make_dmc("cartpole-swingup_sparse", 0).unwrap();
    let (o, r) = at(&mut env, |s| s.qpos_mut()[0] = 0.1);
    assert_eq!(r, 1.0);
    close(o[0], 0.1, "cart");
    close(o[1], 1.0, "zz");
    close(o[2], 0.0, "xz");
    let (_, r) = at(&mut env, |s| s.qpos_mut()[0] = 0.3);
    assert_eq!(r, 0.0, "cart outside ±0.25");
    let (o, r) = at(&mut env, |s| {
        s.qpos_mut()[1] = 0.2;
        s.qvel_mut()[1] = 0.7;
    });
    assert_eq!(r, 0.0, "cos 0.2 < 0.995");
    close(o[1], 0.2f64.cos(), "zz");
    close(o[2], 0.2f64.sin(), "xz");
    assert_eq!(o[4], 0.7);
}

#[test]
fn pendulum_reward_is_within_eight_degrees() {
    let mut env = make_dmc("pendulum-swingup", 0).unwrap();
    let (o, r) = at(&mut env, |s| s.qpos_mut()[0] = 7f64.to_radians());
    assert_eq!(r, 1.0);
    close(o[0], 7f64.to_radians().cos(), "zz");
    close(o[1], 7f64.to_radians().sin(), "xz");
    let (_, r) = at(&mut env, |s| s.qpos_mut()[0] = -9f64.to_radians());
    assert_eq!(r, 0.0);
}

#[test]
fn hopper_reward_is_standing_times_speed() {
    let mut env = make_dmc("hopper-hop", 0).unwrap();
    let (o, r) = at(&mut env, |s| s.qvel_mut()[0] = 1.0);
    close(r, 0.5, "upright, speed 1 → 1/2");
    assert_eq!(o[6], 1.0);
    assert!(o[13] >= 0.0 && o[14] >= 0.0, "log1p(touch) ≥ 0");
    let (_, r) = at(&mut env, |s| s.qvel_mut()[0] = 3.0);
    close(r, 1.0, "speed ≥ 2");
    // Lying flat: torso and foot centres of mass at similar heights.
    let (_, r) = at(&mut env, |s| {
        s.qpos_mut()[2] = std::f64::consts::FRAC_PI_2;
        s.qvel_mut()[0] = 3.0;
    });
    assert_eq!(r, 0.0);
}

#[test]
fn humanoid_rewards_by_hand() {
    // Default pose: head above 1.4 m, torso upright, ctrl = 0.
    let mut walk = make_dmc("humanoid-walk", 0).unwrap();
    let (o, r) = at(&mut walk, |s| s.qvel_mut()[0] = 0.5);
    assert!(o[21] >= 1.4, "head height {}", o[21]);
    close(o[36], 1.0, "torso zz");
    close(o[37], 0.5, "com velocity x");
    close(r, (5.0 * 0.5 + 1.0) / 6.0, "walk at 0.5 m/s");
    // small_control with ctrl = 0.5 everywhere: (4 + 0.75)/5.
    let (_, r) = at(&mut walk, |s| {
        s.qvel_mut()[0] = 2.0;
        s.ctrl_mut().fill(0.5);
    });
    close(r, 0.95, "walk, ctrl .5");
    let mut run = make_dmc("humanoid-run", 0).unwrap();
    let (_, r) = at(&mut run, |s| {
        s.qvel_mut()[0] = 0.6;
        s.qvel_mut()[1] = 0.8;
    });
    close(r, (5.0 * 0.1 + 1.0) / 6.0, "run at 1 m/s");
    let mut stand = make_dmc("humanoid-stand", 0).unwrap();
    let (_, r) = at(&mut stand, |s| s.qvel_mut()[0] = 2.0);
    close(r, (0.1 + 1.0) / 2.0, "stand, drifting at 2 m/s");
    // Extremities in the torso frame: identity orientation → world offsets.
    let (o, _) = at(&mut stand, |_| {});
    let sim = stand.sim();
    let torso = sim.id(dac_env::sim::ObjKind::Body, "torso").unwrap();
    let lh = sim.id(dac_env::sim::ObjKind::Body, "left_hand").unwrap();
    for c in 0..3 {
        close(
            o[22 + c],
            sim.xpos()[3 * lh + c] - sim.xpos()[3 * torso + c],
            "left hand",
        );
    }
    // Lying down: head low, torso horizontal.
    let (_, r) = at(&mut stand, |s| {
        s.qpos_mut()[2] = 0.1;
        let h = std::f64::consts::FRAC_1_SQRT_2;
        s.qpos_mut()[3..7].copy_from_slice(&[h, 0.0, h, 0.0]);
    });
    assert!(r < 0.05, "lying humanoid reward {r}");
}

#[test]
fn fish_reward_by_hand() {
    let mut env = make_dmc("fish-swim", 0).unwrap();
    let sim = env.sim();
    let mouth = sim.id(dac_env::sim::ObjKind::Geom, "mouth").unwrap();
    let target = sim.id(dac_env::sim::ObjKind::Geom, "target").unwrap();
    // Upright fish (qpos0 quaternion identity), target on the mouth: 1.
    let place = |env: &mut DmcEnv, dx: f64| {
        at(env, |s| {
            s.forward().unwrap();
            let m = dac_env::sim::vec3(s.geom_xpos(), mouth);
            s.geom_pos_mut()[3 * target..3 * target + 3].copy_from_slice(&[m[0] + dx, m[1], m[2]]);
        })
    };
    let (o, r) = place(&mut env, 0.0);
    close(r, 1.0, "on target");
    close(o[7], 1.0, "upright");
    // One margin (0.09) outside the 0.045 radius: in_target = 0.1.
    let (o, r) = place(&mut env, 0.135);
    close(r, (7.0 * 0.1 + 1.0) / 8.0, "one margin out");
    let n = (o[8] * o[8] + o[9] * o[9] + o[10] * o[10]).sqrt();
    close(n, 0.135, "|target|");
}

#[test]
fn swimmer_reward_by_hand() {
    let mut env = make_dmc("swimmer-swimmer6", 0).unwrap();
    let sim = env.sim();
    let nose = sim.id(dac_env::sim::ObjKind::Geom, "nose").unwrap();
    let target = sim.id(dac_env::sim::ObjKind::Geom, "target").unwrap();
    let place = |env: &mut DmcEnv, dy: f64| {
        at(env, |s| {
            s.forward().unwrap();
            let n = dac_env::sim::vec3(s.geom_xpos(), nose);
            s.geom_pos_mut()[3 * target..3 * target + 3].copy_from_slice(&[n[0], n[1] + dy, n[2]]);
        })
    };
    let (o, r) = place(&mut env, 0.05);
    close(r, 1.0, "inside the target");
    close((o[5] * o[5] + o[6] * o[6]).sqrt(), 0.05, "|to_target|");
    // d = (0.6 − 0.1)/0.5 = 1 → long_tail value 0.1; d = 2 → 1/37.
    let (_, r) = place(&mut env, 0.6);
    close(r, 0.1, "one margin");
    let (_, r) = place(&mut env, 1.1);
    close(r, 1.0 / 37.0, "two margins");
    // body_velocities: head_vel x, y and gyro z from sensordata[12..18].
    let (o, _) = at(&mut env, |s| {
        s.qvel_mut()[0] = 0.3;
        s.qvel_mut()[2] = 0.7;
    });
    let sd = env.sim().sensordata().to_vec();
    assert_eq!(&o[7..10], &[sd[12], sd[13], sd[17]]);
    close(o[9], 0.7, "head gyro z");
}

#[test]
fn quadruped_reward_by_hand() {
    let mut env = make_dmc("quadruped-run", 0).unwrap();
    let lift = |s: &mut dac_env::Sim| s.qpos_mut()[2] = 1.0;
    let (o, r) = at(&mut env, lift);
    close(o[47], 1.0, "torso upright");
    close(r, 0.5, "upright, standing still: (0 + 5)/10");
    let (o, r) = at(&mut env, |s| {
        lift(s);
        s.qvel_mut()[0] = 3.0;
        s.act_mut().fill(0.25);
    });
    close(o[44], 3.0, "velocimeter x");
    assert!(
        o[32..44].iter().all(|&a| a == 0.25),
        "act in egocentric_state"
    );
    close(r, 0.8, "3 m/s → (3 + 5)/10");
    let (o, r) = at(&mut env, |s| {
        lift(s);
        s.qpos_mut()[3..7].copy_from_slice(&[0.0, 1.0, 0.0, 0.0]);
        s.qvel_mut()[0] = 3.0;
    });
    close(o[47], -1.0, "upside down");
    close(r, 0.0, "upside down → upright factor 0");
}
