//! Each task's reward and observation on hand-constructed states, against
//! values worked out by hand from dm_control's `suite/<domain>.py`
//! (docs/references.md, DMC §2-3); `tolerance.rs` has the reward
//! sigmoids themselves.

use common::close;
use dac_core::env::Env;
use dac_env::sim::ObjKind;
use dac_env::{DmcEnv, make_dmc};

mod common;

/// Sets a state with `f`, runs `mj_forward`, returns (observation, reward).
fn at(env: &mut DmcEnv, f: impl FnOnce(&mut dac_env::Sim)) -> (Vec<f64>, f64) {
    let mut obs = vec![0.0f32; env.observation_spec().dim];
    env.reset(Some(0), &mut obs).unwrap();
    let sim = env.sim_mut();
    sim.reset_data().unwrap();
    f(sim);
    sim.forward().unwrap();
    let mut o = vec![0.0; env.observation_spec().dim];
    env.observe_f64(&mut o).unwrap();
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

#[test]
fn acrobot_reward_is_tip_distance_tolerance() {
    let mut env = make_dmc("acrobot-swingup", 0).unwrap();
    // Both arms up: the tip (0, 0, 4) is the target's centre.
    let (o, r) = at(&mut env, |_| {});
    assert_eq!(r, 1.0);
    assert_eq!(&o[..4], &[0.0, 0.0, 1.0, 1.0], "xz, xz, zz, zz");
    // Elbow at 90°: tip at (±1, 0, 3), √2 from the target; outside the
    // 0.2 radius by d = √2 − 0.2 margins (margin 1): 0.1^(d²).
    let (o, r) = at(&mut env, |s| {
        s.qpos_mut()[1] = std::f64::consts::FRAC_PI_2;
        s.qvel_mut()[0] = 0.4;
        s.qvel_mut()[1] = -0.7;
    });
    let d = 2f64.sqrt() - 0.2;
    close(r, 0.1f64.powf(d * d), "elbow 90°");
    close(o[1].abs(), 1.0, "lower arm xz");
    close(o[3], 0.0, "lower arm zz");
    assert_eq!(&o[4..6], &[0.4, -0.7], "velocity = qvel");
}

#[test]
fn ball_in_cup_reward_is_ball_in_target_box() {
    let mut env = make_dmc("ball_in_cup-catch", 0).unwrap();
    // The target box is centred 0.05 below the cup at z 0.6; the ball's
    // body starts at z 0.2. In the box: |dx|, |dz| < 0.05 − 0.025.
    let place = |env: &mut DmcEnv, cup_x: f64, dx: f64, dz: f64| {
        at(env, |s| {
            s.qpos_mut()
                .copy_from_slice(&[cup_x, 0.0, cup_x + dx, 0.35 + dz]);
            s.qvel_mut().copy_from_slice(&[0.1, 0.2, 0.3, 0.4]);
        })
    };
    let (o, r) = place(&mut env, 0.1, 0.0, 0.0);
    assert_eq!(r, 1.0);
    close(o[2], 0.1, "ball_x");
    assert_eq!(&o[4..8], &[0.1, 0.2, 0.3, 0.4], "velocity = qvel");
    assert_eq!(place(&mut env, 0.0, 0.024, 0.0).1, 1.0);
    assert_eq!(place(&mut env, 0.0, 0.026, 0.0).1, 0.0, "x outside");
    assert_eq!(place(&mut env, 0.0, 0.0, -0.024).1, 1.0);
    assert_eq!(place(&mut env, 0.0, 0.0, -0.026).1, 0.0, "z outside");
}

#[test]
fn cartpole_dense_reward_is_the_product_of_four_terms() {
    // upright (zz+1)/2 · small_control (4 + 1 − u²)/5 · small_velocity
    // (1 + 0.1^((ω/5)²))/2 · centered (1 + 0.1^((x/2)²))/2.
    let f = |x: f64, th: f64, u: f64, w: f64| {
        let small_control = (4.0 + if u.abs() < 1.0 { 1.0 - u * u } else { 0.0 }) / 5.0;
        (th.cos() + 1.0) / 2.0 * small_control * (1.0 + 0.1f64.powf((w / 5.0).powi(2))) / 2.0
            * (1.0 + 0.1f64.powf((x / 2.0).powi(2)))
            / 2.0
    };
    for name in ["cartpole-balance", "cartpole-swingup"] {
        let mut env = make_dmc(name, 0).unwrap();
        let (_, r) = at(&mut env, |_| {});
        close(r, 1.0, "upright, centred, still, u = 0");
        for &(x, th, u, w) in &[
            (1.0, 0.5, 0.5, 2.5),
            (-2.0, 2.0, -0.3, -6.0),
            (0.3, 0.1, 1.5, 0.0),
        ] {
            let (o, r) = at(&mut env, |s| {
                s.qpos_mut().copy_from_slice(&[x, th]);
                s.qvel_mut().copy_from_slice(&[0.9, w]);
                s.ctrl_mut()[0] = u;
            });
            close(r, f(x, th, u, w), &format!("{name} at {x} {th} {u} {w}"));
            close(o[1], th.cos(), "zz");
            close(o[2], th.sin(), "xz");
        }
        let (_, r) = at(&mut env, |s| s.qpos_mut()[1] = std::f64::consts::PI);
        assert!(r.abs() < 1e-15, "hanging down: {r}");
    }
    let mut env = make_dmc("cartpole-balance_sparse", 0).unwrap();
    assert_eq!(at(&mut env, |s| s.qpos_mut()[0] = 0.25).1, 1.0);
    assert_eq!(at(&mut env, |s| s.qpos_mut()[0] = 0.26).1, 0.0);
    assert_eq!(
        at(&mut env, |s| s.qpos_mut()[1] = 0.1).1,
        1.0,
        "cos .1 ≥ .995"
    );
    assert_eq!(
        at(&mut env, |s| s.qpos_mut()[1] = 0.11).1,
        0.0,
        "cos .11 < .995"
    );
}

#[test]
fn finger_rewards_and_observations_by_hand() {
    let mut spin = make_dmc("finger-spin", 0).unwrap();
    let (o, r) = at(&mut spin, |s| {
        s.qpos_mut()[2] = 0.3;
        s.qvel_mut().copy_from_slice(&[0.5, -0.25, -16.0]);
    });
    assert_eq!(r, 1.0, "hinge velocity -16 ≤ -15");
    let q = spin.sim().qpos().to_vec();
    assert_eq!(&o[..2], &q[..2], "jointpos sensors");
    // The tip site sits 0.13 above the spinner's axis, which turns about −y.
    close(o[2], -0.13 * 0.3f64.sin(), "tip x");
    close(o[3], 0.13 * 0.3f64.cos(), "tip z");
    assert_eq!(&o[4..7], &[0.5, -0.25, -16.0], "velocity sensors");
    assert!(o[7] >= 0.0 && o[8] >= 0.0, "log1p(touch)");
    assert_eq!(at(&mut spin, |s| s.qvel_mut()[2] = -14.0).1, 0.0);
    assert_eq!(
        at(&mut spin, |s| s.qvel_mut()[2] = 16.0).1,
        0.0,
        "wrong way"
    );
    let hinge = spin.sim().joint_dof_adr("hinge").unwrap();
    assert_eq!(spin.sim().dof_damping()[hinge], 0.03, "spin damping edit");
    for (name, radius) in [("finger-turn_easy", 0.07), ("finger-turn_hard", 0.03)] {
        let mut env = make_dmc(name, 0).unwrap();
        let target = env.sim().id(ObjKind::Site, "target").unwrap();
        // The tip at hinge angle 0 is at (0.2, 0, 0.53); the target `dx` off it.
        let place = |env: &mut DmcEnv, dx: f64| {
            at(env, |s| {
                s.site_pos_mut()[3 * target..3 * target + 3].copy_from_slice(&[
                    0.2 + dx,
                    0.0,
                    0.53,
                ]);
            })
        };
        let (o, r) = place(&mut env, 0.0);
        assert_eq!(r, 1.0, "{name}: tip at the target centre");
        assert_eq!(env.sim().site_size()[3 * target], radius, "{name} radius");
        close(o[9], 0.0, "target_position x");
        close(o[10], 0.13, "target_position z");
        close(o[11], -radius, "dist_to_target");
        let (o, r) = place(&mut env, radius - 0.001);
        assert_eq!(r, 1.0, "{name}: just inside");
        close(o[11], -0.001, "dist_to_target");
        let (o, r) = place(&mut env, radius + 0.01);
        assert_eq!(r, 0.0, "{name}: outside");
        close(o[11], 0.01, "dist_to_target");
    }
}

#[test]
fn hopper_stand_reward_is_standing_times_small_control() {
    let mut env = make_dmc("hopper-stand", 0).unwrap();
    let (_, r) = at(&mut env, |s| s.qvel_mut()[0] = 3.0);
    close(r, 1.0, "upright, no control (speed does not count)");
    let (_, r) = at(&mut env, |s| {
        s.ctrl_mut().copy_from_slice(&[0.5, 0.5, 1.2, 0.0])
    });
    // mean(0.75, 0.75, 0, 1) = 0.625 → (4 + 0.625)/5.
    close(r, 0.925, "small_control");
    let (_, r) = at(&mut env, |s| s.qpos_mut()[2] = std::f64::consts::FRAC_PI_2);
    assert_eq!(r, 0.0, "lying down");
}

#[test]
fn quadruped_walk_reward_by_hand() {
    let mut env = make_dmc("quadruped-walk", 0).unwrap();
    let lift = |s: &mut dac_env::Sim| s.qpos_mut()[2] = 1.0;
    for (vx, want) in [(0.0, 0.5), (0.25, 0.75), (0.6, 1.0), (-0.6, 0.0)] {
        let (o, r) = at(&mut env, |s| {
            lift(s);
            s.qvel_mut()[0] = vx;
        });
        close(o[44], vx, "velocimeter x");
        close(r, want, &format!("walk at {vx}: clip(vx + 0.5, 0, 1)"));
    }
    let (_, r) = at(&mut env, |s| {
        lift(s);
        // 90° about y: torso zz = 0 → upright (1 + 0)/2.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        s.qpos_mut()[3..7].copy_from_slice(&[h, 0.0, h, 0.0]);
    });
    close(r, 0.5 * 0.5, "on its side, still");
}

#[test]
fn reacher_reward_is_finger_in_target() {
    for (name, size) in [("reacher-easy", 0.05), ("reacher-hard", 0.015)] {
        let mut env = make_dmc(name, 0).unwrap();
        let target = env.sim().id(ObjKind::Geom, "target").unwrap();
        // Arm straight along x: the finger is at (0.24, 0).
        let place = |env: &mut DmcEnv, dx: f64| {
            at(env, |s| {
                s.geom_pos_mut()[3 * target] = 0.24 + dx;
                s.geom_pos_mut()[3 * target + 1] = 0.0;
                s.qvel_mut().copy_from_slice(&[0.3, -0.2]);
            })
        };
        let radii = size + 0.01;
        let (o, r) = place(&mut env, radii - 0.002);
        assert_eq!(env.sim().geom_size()[3 * target], size, "{name}: size edit");
        assert_eq!(r, 1.0, "{name} inside");
        close(o[2], radii - 0.002, "to_target x");
        close(o[3], 0.0, "to_target y");
        assert_eq!(&o[4..6], &[0.3, -0.2]);
        assert_eq!(place(&mut env, radii + 0.002).1, 0.0, "{name} outside");
    }
}

#[test]
fn walker_rewards_by_hand() {
    let mut stand = make_dmc("walker-stand", 0).unwrap();
    let (o, r) = at(&mut stand, |_| {});
    close(o[14], 1.3, "torso height");
    close(r, 1.0, "upright at 1.3 m");
    // Torso at 0.6 m: one margin (0.6) below 1.2 → standing 0.1.
    let (_, r) = at(&mut stand, |s| s.qpos_mut()[0] = -0.7);
    close(r, (3.0 * 0.1 + 1.0) / 4.0, "low torso");
    // Upside down about its own origin: zz = −1 → upright 0.
    let (o, r) = at(&mut stand, |s| s.qpos_mut()[2] = std::f64::consts::PI);
    close(r, 0.75, "inverted torso");
    close(o[0], -1.0, "torso xx");
    close(o[1], 0.0, "torso xz");
    for (name, speed) in [("walker-walk", 1.0), ("walker-run", 8.0)] {
        let mut env = make_dmc(name, 0).unwrap();
        for vx in [0.5, 3.0, 10.0] {
            let (o, r) = at(&mut env, |s| s.qvel_mut()[1] = vx);
            let m = (vx / speed).min(1.0);
            close(r, (5.0 * m + 1.0) / 6.0, &format!("{name} at {vx}"));
            close(o[16], vx, "velocity = qvel");
        }
    }
}

// Long: one dog instance (slow to load) carries every term of the reward and
// observation, each checked in a few lines against its formula.
#[test]
fn dog_rewards_and_observations_by_hand() {
    // One instance per speed; the stand factors are shared.
    let mut env = make_dmc("dog-walk", 0).unwrap();
    let lift = |s: &mut dac_env::Sim, z: f64, yaw: f64| {
        s.qpos_mut()[2] = z;
        let (sn, c) = (yaw / 2.0).sin_cos();
        s.qpos_mut()[3..7].copy_from_slice(&[c, 0.0, 0.0, sn]);
    };
    // Upright factor of one zz (linear, bounds cos 30°, margin cos 30° + 1).
    let cos30 = 30f64.to_radians().cos();
    let up = |zz: f64| {
        if zz >= cos30 {
            1.0
        } else {
            1.0 - (cos30 - zz) / (cos30 + 1.0)
        }
    };
    // In the air (2 m): torso and pelvis factors 1, no touch → touch 0.9.
    let (o, r) = at(&mut env, |s| {
        lift(s, 2.0, 0.0);
        s.qvel_mut()[0] = 1.5;
        s.act_mut().fill(0.3);
    });
    let zp = &o[148..157];
    let stand = 0.9 * up(zp[2]) * up(zp[5]) * up(zp[8]);
    close(o[146], 2.0, "torso height");
    close(o[157], 1.5, "torso com velocity x (torso frame = world)");
    assert_eq!(&o[181..185], &[0.0; 4], "no touch in the air");
    assert!(
        o[185..223].iter().all(|&a| a == 0.3),
        "actuator_state = act"
    );
    let q = env.sim().qpos().to_vec();
    assert_eq!(&o[..73], &q[7..80], "joint_angles");
    close(r, stand, "walk at 1.5 m/s: forward factor 1");
    // Turned 90° about z: world y is the torso's x.
    let (o, r) = at(&mut env, |s| {
        lift(s, 2.0, std::f64::consts::FRAC_PI_2);
        s.qvel_mut()[1] = 1.5;
    });
    close(o[157], 1.5, "forward velocity in the torso frame");
    close(r, stand, "walk, turned");
    // Faster than 2 s: forward = (4·tol + 1)/5 with tol = 1 − (fv − 2)/1.
    let (_, r) = at(&mut env, |s| {
        lift(s, 2.0, 0.0);
        s.qvel_mut()[0] = 2.5;
    });
    close(r, stand * (4.0 * 0.5 + 1.0) / 5.0, "walk at 2.5");
    let mut trot = make_dmc("dog-trot", 0).unwrap();
    let (_, r) = at(&mut trot, |s| {
        lift(s, 2.0, 0.0);
        s.qvel_mut()[0] = 1.5;
    });
    close(r, stand * (4.0 * 0.5 + 1.0) / 5.0, "trot at 1.5: half way");
    // Low torso: torso factor gaussian((0.373698 − z)/0.373698).
    let mut stand_env = make_dmc("dog-stand", 0).unwrap();
    let (_, r) = at(&mut stand_env, |s| lift(s, 2.0, 0.0));
    close(r, stand, "stand in the air");
    // Sagging from the default pose onto the floor (torso below its stand
    // height, paws loaded): every factor from the state's values.
    let mut obs = vec![0.0f32; 223];
    stand_env.reset(Some(3), &mut obs).unwrap();
    stand_env.sim_mut().reset_data().unwrap();
    stand_env.sim_mut().forward().unwrap();
    for _ in 0..20 {
        stand_env.step(&[0.0; 38], &mut obs).unwrap();
    }
    let mut o = vec![0.0; 223];
    stand_env.observe_f64(&mut o).unwrap();
    let (ht, hp) = (0.373698, 0.42854841);
    let g = |z: f64, h: f64| {
        if z >= h {
            1.0
        } else {
            0.1f64.powf(((h - z) / h).powi(2))
        }
    };
    let w = 106.01392102602846;
    let touch: f64 = o[181..185].iter().sum();
    assert!(
        touch > 0.0 && touch < w,
        "paws loaded, less than the weight: {touch}"
    );
    let touch_factor = if touch >= w {
        1.0
    } else {
        0.9 + 0.1 * touch / w
    };
    let zp = &o[148..157];
    let want = g(o[146], ht) * g(o[147], hp) * up(zp[2]) * up(zp[5]) * up(zp[8]) * touch_factor;
    assert!(o[146] < ht, "fallen torso below the stand height");
    assert!(
        (stand_env.reward() - want).abs() < 1e-6 * (1.0 + want),
        "{} vs {want}",
        stand_env.reward()
    );
}
