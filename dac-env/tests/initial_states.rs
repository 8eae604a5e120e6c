//! Initial-state distributions (each domain's `initialize_episode` in
//! dm_control's `suite/<domain>.py`; docs/references.md, DMC §3-4): ranges, collision-free starts,
//! per-episode model edits.

use dac_core::env::Env;
use dac_env::make_dmc;
use dac_env::sim::ObjKind;

fn reset(env: &mut dac_env::DmcEnv, seed: u64) {
    let mut obs = vec![0.0f32; env.observation_spec().dim];
    env.reset(Some(seed), &mut obs).unwrap();
}

#[test]
fn cartpole_starts_near_hanging_down() {
    let mut env = make_dmc("cartpole-swingup_sparse", 0).unwrap();
    for seed in 0..20 {
        reset(&mut env, seed);
        let q = env.sim().qpos();
        assert!(q[0].abs() < 0.06, "slider {}", q[0]);
        assert!((q[1] - std::f64::consts::PI).abs() < 0.06, "hinge {}", q[1]);
    }
}

#[test]
fn cheetah_settles_with_time_reset() {
    let mut env = make_dmc("cheetah-run", 0).unwrap();
    reset(&mut env, 3);
    assert_eq!(
        env.sim().time(),
        0.0,
        "time reset after the 200 settling steps"
    );
    assert_ne!(env.sim().qpos()[0], 0.0, "rootx moved while settling");
}

#[test]
fn humanoid_and_quadruped_start_without_contacts() {
    for name in ["humanoid-stand", "quadruped-run"] {
        let mut env = make_dmc(name, 0).unwrap();
        for seed in 0..5 {
            reset(&mut env, seed);
            assert_eq!(env.sim().ncon(), 0, "{name} seed {seed}");
            let q = &env.sim().qpos()[3..7];
            let n: f64 = q.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-9, "{name}: unit root quaternion");
        }
    }
    // Humanoid: U(0,1)⁴ normalised → all components positive; root at 1.5 m.
    let mut env = make_dmc("humanoid-walk", 0).unwrap();
    reset(&mut env, 9);
    assert!(env.sim().qpos()[3..7].iter().all(|&x| x >= 0.0));
    assert_eq!(env.sim().qpos()[2], 1.5);
    // Quadruped: start height is a multiple of 0.01 with hinges at zero.
    let mut env = make_dmc("quadruped-run", 0).unwrap();
    reset(&mut env, 2);
    let z = env.sim().qpos()[2];
    assert!((z * 100.0 - (z * 100.0).round()).abs() < 1e-6, "z = {z}");
    assert!(env.sim().qpos()[7..].iter().all(|&x| x == 0.0));
}

#[test]
fn fish_and_swimmer_targets_move_each_episode() {
    let mut fish = make_dmc("fish-swim", 0).unwrap();
    let t = fish.sim().id(ObjKind::Geom, "target").unwrap();
    let mut seen = Vec::new();
    for seed in 0..10 {
        reset(&mut fish, seed);
        let p = &fish.sim().geom_pos()[3 * t..3 * t + 3];
        assert!(p[0].abs() <= 0.4 && p[1].abs() <= 0.4 && (0.1..=0.3).contains(&p[2]));
        seen.push(p[0]);
        // Joint angles within ±0.2.
        assert!(fish.sim().qpos()[7..].iter().all(|x| x.abs() <= 0.2));
    }
    seen.dedup();
    assert_eq!(seen.len(), 10);
    let mut swimmer = make_dmc("swimmer-swimmer6", 0).unwrap();
    let t = swimmer.sim().id(ObjKind::Geom, "target").unwrap();
    let l = swimmer.sim().id(ObjKind::Light, "target_light").unwrap();
    for seed in 0..10 {
        reset(&mut swimmer, seed);
        let s = swimmer.sim();
        let (x, y) = (s.geom_pos()[3 * t], s.geom_pos()[3 * t + 1]);
        assert!(x.abs() <= 2.0 && y.abs() <= 2.0);
        assert_eq!((s.light_pos()[3 * l], s.light_pos()[3 * l + 1]), (x, y));
        let lim = 60f64.to_radians() + 1e-12;
        assert!(s.qpos()[3..].iter().all(|a| a.abs() <= lim));
    }
}

#[test]
fn limited_joints_start_within_their_ranges() {
    for name in ["hopper-hop", "humanoid-run", "swimmer-swimmer6"] {
        let mut env = make_dmc(name, 0).unwrap();
        reset(&mut env, 4);
        let s = env.sim();
        for j in 0..s.njnt() {
            if s.jnt_limited()[j] != 0 {
                let q = s.qpos()[s.jnt_qposadr()[j] as usize];
                let (lo, hi) = (s.jnt_range()[2 * j], s.jnt_range()[2 * j + 1]);
                assert!(
                    lo <= q && q <= hi,
                    "{name} joint {j}: {q} not in [{lo}, {hi}]"
                );
            }
        }
    }
}

/// Mean and standard deviation.
fn stats(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// Samples look like U(lo, hi): inside the range and reaching both ends
/// (within 2.5 % of the width: missed by chance with probability 0.975^n),
/// mean within 4 standard errors, spread within 15 % of (hi − lo)/√12.
fn assert_uniform(what: &str, x: &[f64], lo: f64, hi: f64) {
    let (m, s) = stats(x);
    let sd = (hi - lo) / 12f64.sqrt();
    assert!(
        x.iter().all(|&a| lo <= a && a <= hi),
        "{what}: outside [{lo}, {hi}]"
    );
    let edge = 0.025 * (hi - lo);
    let (min, max) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    assert!(
        min < lo + edge && max > hi - edge,
        "{what}: [{min}, {max}] does not span [{lo}, {hi}]"
    );
    let se = sd / (x.len() as f64).sqrt();
    assert!((m - (lo + hi) / 2.0).abs() < 4.0 * se, "{what}: mean {m}");
    assert!(
        (s / sd - 1.0).abs() < 0.15,
        "{what}: std {s}, expected {sd}"
    );
}

/// Samples look like N(mu, sigma²): mean within 4 standard errors, spread
/// within 15 %.
fn assert_normal(what: &str, x: &[f64], mu: f64, sigma: f64) {
    let (m, s) = stats(x);
    let se = sigma / (x.len() as f64).sqrt();
    assert!((m - mu).abs() < 4.0 * se, "{what}: mean {m}, expected {mu}");
    assert!(
        (s / sigma - 1.0).abs() < 0.15,
        "{what}: std {s}, expected {sigma}"
    );
}

const SEEDS: u64 = 300;

/// `f(env)` after each of `SEEDS` seeded resets, one column per value.
fn sample(name: &str, f: impl Fn(&dac_env::DmcEnv) -> Vec<f64>) -> Vec<Vec<f64>> {
    let mut env = make_dmc(name, 0).unwrap();
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for seed in 0..SEEDS {
        reset(&mut env, 1000 + seed);
        let v = f(&env);
        if cols.is_empty() {
            cols = vec![Vec::new(); v.len()];
        }
        for (c, x) in cols.iter_mut().zip(v) {
            c.push(x);
        }
    }
    cols
}

#[test]
fn acrobot_and_reacher_initial_states() {
    use std::f64::consts::PI;
    let c = sample("acrobot-swingup", |e| e.sim().qpos().to_vec());
    assert_uniform("acrobot shoulder", &c[0], -PI, PI);
    assert_uniform("acrobot elbow", &c[1], -PI, PI);
    for (name, size) in [("reacher-easy", 0.05), ("reacher-hard", 0.015)] {
        let c = sample(name, |e| {
            let s = e.sim();
            let t = s.id(ObjKind::Geom, "target").unwrap();
            let p = &s.geom_pos()[3 * t..3 * t + 3];
            let (r, a) = ((p[0] * p[0] + p[1] * p[1]).sqrt(), p[0].atan2(p[1]));
            let a = if a < 0.0 { a + 2.0 * PI } else { a };
            vec![s.qpos()[0], s.qpos()[1], r, a, p[2], s.geom_size()[3 * t]]
        });
        assert_uniform("reacher shoulder", &c[0], -PI, PI);
        let w = 160f64.to_radians();
        assert_uniform("reacher wrist", &c[1], -w, w);
        assert_uniform("reacher target radius", &c[2], 0.05, 0.2);
        assert_uniform("reacher target angle", &c[3], 0.0, 2.0 * PI);
        assert!(c[4].iter().all(|&z| z == 0.01), "target z stays 0.01");
        assert!(c[5].iter().all(|&x| x == size), "{name}: target size");
    }
}

#[test]
fn ball_in_cup_starts_the_ball_free() {
    let mut env = make_dmc("ball_in_cup-catch", 0).unwrap();
    let mut x = Vec::new();
    for seed in 0..SEEDS {
        reset(&mut env, seed);
        let q = env.sim().qpos();
        assert_eq!((q[0], q[1]), (0.0, 0.0), "cup at rest");
        assert_eq!(env.sim().ncon(), 0, "no contact");
        assert!((0.2..0.5).contains(&q[3]), "ball z {}", q[3]);
        x.push(q[2]);
    }
    // Rejection of touching starts removes little: still close to U(−.2, .2).
    assert_uniform("ball x", &x, -0.2, 0.2);
}

#[test]
fn cartpole_balance_and_swingup_initial_states() {
    use std::f64::consts::PI;
    for name in ["cartpole-balance", "cartpole-balance_sparse"] {
        let c = sample(name, |e| [e.sim().qpos(), e.sim().qvel()].concat());
        assert_uniform("balance slider", &c[0], -0.1, 0.1);
        assert_uniform("balance hinge", &c[1], -0.034, 0.034);
        assert_normal("balance slider velocity", &c[2], 0.0, 0.01);
        assert_normal("balance hinge velocity", &c[3], 0.0, 0.01);
    }
    for name in ["cartpole-swingup", "cartpole-swingup_sparse"] {
        let c = sample(name, |e| [e.sim().qpos(), e.sim().qvel()].concat());
        assert_normal("swingup slider", &c[0], 0.0, 0.01);
        assert_normal("swingup hinge", &c[1], PI, 0.01);
        assert_normal("swingup velocity", &c[2], 0.0, 0.01);
        assert_normal("swingup velocity", &c[3], 0.0, 0.01);
    }
}

#[test]
fn finger_initial_states_and_targets() {
    use std::f64::consts::PI;
    let lim = 110f64.to_radians();
    for name in ["finger-spin", "finger-turn_easy", "finger-turn_hard"] {
        let mut env = make_dmc(name, 0).unwrap();
        let target = env.sim().id(ObjKind::Site, "target").unwrap();
        let hinge = env.sim().joint_dof_adr("hinge").unwrap();
        let mut cols = vec![Vec::new(); 4];
        for seed in 0..SEEDS {
            reset(&mut env, seed);
            let s = env.sim();
            assert_eq!(s.ncon(), 0, "{name}: contact-free start");
            for (c, &q) in cols.iter_mut().zip(s.qpos()) {
                c.push(q);
            }
            let p = &s.site_pos()[3 * target..3 * target + 3];
            cols[3].push((p[0] - 0.2).atan2(p[2] - 0.4));
            if name == "finger-spin" {
                assert_eq!(s.dof_damping()[hinge], 0.03);
                assert_eq!(s.site_rgba()[4 * target + 3], 0.0, "target hidden");
            } else {
                let r = ((p[0] - 0.2).powi(2) + (p[2] - 0.4).powi(2)).sqrt();
                assert!(
                    (r - 0.13).abs() < 1e-12,
                    "{name}: target on the 0.13 circle"
                );
                let radius = if name.ends_with("easy") { 0.07 } else { 0.03 };
                assert_eq!(s.site_size()[3 * target], radius);
                assert_eq!(s.dof_damping()[hinge], 0.5, "turn keeps the damping");
            }
        }
        // Contact rejection trims the joint ranges' corners only a little.
        assert!(cols[0].iter().all(|x| x.abs() <= lim) && cols[1].iter().all(|x| x.abs() <= lim));
        let (m, s) = stats(&cols[0]);
        assert!(
            m.abs() < 0.3 && (s - 2.0 * lim / 12f64.sqrt()).abs() < 0.3,
            "{name}: proximal {m} {s}"
        );
        assert_uniform("finger hinge", &cols[2], -PI, PI);
        if name != "finger-spin" {
            assert_uniform("finger target angle", &cols[3], -PI, PI);
        }
    }
}

#[test]
fn walker_and_hopper_stand_initial_states() {
    use std::f64::consts::PI;
    let d = f64::to_radians;
    for name in ["walker-stand", "walker-walk", "walker-run"] {
        let c = sample(name, |e| e.sim().qpos().to_vec());
        assert!(
            c[0].iter().chain(&c[1]).all(|&x| x == 0.0),
            "rootz, rootx stay 0"
        );
        assert_uniform("walker rooty", &c[2], -PI, PI);
        for side in [3, 6] {
            assert_uniform("walker hip", &c[side], d(-20.0), d(100.0));
            assert_uniform("walker knee", &c[side + 1], d(-150.0), 0.0);
            assert_uniform("walker ankle", &c[side + 2], d(-45.0), d(45.0));
        }
        if name != "walker-stand" {
            break; // the three share the code; one more is enough
        }
    }
    let c = sample("hopper-stand", |e| e.sim().qpos().to_vec());
    assert!(
        c[0].iter().chain(&c[1]).all(|&x| x == 0.0),
        "rootx, rootz stay 0"
    );
    assert_uniform("hopper rooty", &c[2], -PI, PI);
    assert_uniform("hopper waist", &c[3], d(-30.0), d(30.0));
    assert_uniform("hopper hip", &c[4], d(-170.0), d(10.0));
    assert_uniform("hopper knee", &c[5], d(5.0), d(150.0));
    assert_uniform("hopper ankle", &c[6], d(-45.0), d(45.0));
}

#[test]
fn quadruped_walk_starts_as_run_does() {
    let mut walk = make_dmc("quadruped-walk", 0).unwrap();
    let mut run = make_dmc("quadruped-run", 0).unwrap();
    for seed in [0, 7] {
        reset(&mut walk, seed);
        reset(&mut run, seed);
        assert_eq!(walk.physics_state(), run.physics_state(), "seed {seed}");
    }
}

#[test]
fn dog_initial_states() {
    use std::f64::consts::PI;
    let c = sample("dog-stand", |e| {
        let s = e.sim();
        let q = s.qpos();
        let yaw = 2.0 * q[6].atan2(q[3]);
        let yaw = if yaw < 0.0 { yaw + 2.0 * PI } else { yaw };
        let mut v = vec![yaw, q[4], q[5], q[0], q[1], q[2]];
        v.extend_from_slice(s.qvel());
        v.extend_from_slice(s.act());
        v.push(
            q[7..]
                .iter()
                .zip(s.qpos0()[7..].iter())
                .map(|(a, b)| (a - b).abs())
                .sum(),
        );
        v
    });
    assert_uniform("dog yaw", &c[0], 0.0, 2.0 * PI);
    assert!(c[1].iter().chain(&c[2]).all(|&x| x == 0.0), "yaw only");
    assert!(c[3].iter().all(|&x| x == 0.040403) && c[5].iter().all(|&x| x == 0.41522));
    assert!(c[4].iter().all(|&x| x == 0.0), "root position stays qpos0");
    let v = &c[6..6 + 79];
    for (dof, col) in v.iter().enumerate() {
        if [0, 1, 5].contains(&dof) {
            assert_normal(&format!("dog qvel[{dof}]"), col, 0.0, 2.0);
        } else {
            assert!(col.iter().all(|&x| x == 0.0), "qvel[{dof}] = 0");
        }
    }
    for (i, col) in c[85..85 + 38].iter().enumerate() {
        assert_uniform(&format!("dog act[{i}]"), col, -1.0, 1.0);
    }
    assert!(c[123].iter().all(|&x| x == 0.0), "hinges at qpos0");
    // One seed, one start; the four tasks share the code.
    let mut run = make_dmc("dog-run", 0).unwrap();
    let mut stand = make_dmc("dog-stand", 0).unwrap();
    reset(&mut run, 5);
    reset(&mut stand, 5);
    assert_eq!(run.physics_state(), stand.physics_state());
}
