//! Initial-state distributions (spec §3): ranges, collision-free starts,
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
