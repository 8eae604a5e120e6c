//! Each baseline's own mechanism, checked directly on the agent: TD3's
//! delayed actor and targets and its target-policy smoothing; RedQ's
//! random target subset; OAC's optimistic shift of the exploration mean;
//! DAC's ablation switches (fixed beta_ub and tau, no KL penalty).

use dac_core::config::CommonConfig;
use dac_core::{Agent, Oac, Redq, Td3};
use dac_core::{OacConfig, OacShift, RedqConfig, TargetUpdate, Td3Config};
use dac_nn::Faer;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

mod common;

const OBS: usize = 4;
const ACT: usize = 2;
const BATCH: usize = 16;

fn td3(target_update: TargetUpdate) -> Td3<Faer<f64>> {
    let config = Td3Config {
        common: CommonConfig {
            actor_hidden: vec![16],
            critic_hidden: vec![16],
            critic_layer_norm: false,
            batch_size: BATCH,
            ..CommonConfig::default()
        },
        target_update,
        ..Td3Config::default()
    };
    Td3::new(Faer::new(1), config.check().unwrap(), OBS, ACT, 3)
}

/// Over 10 gradient steps the critic moves 10 times, the actor 5 times (on
/// the 2nd, 4th, ... step), the targets 5 times with the actor or 10 times
/// when they move every step.
#[test]
fn td3_actor_and_targets_move_on_every_second_step() {
    for (target_update, target_moves) in
        [(TargetUpdate::WithActor, 5), (TargetUpdate::EveryStep, 10)]
    {
        let mut agent = td3(target_update);
        // A second backend converts parameters to host values.
        let b = Faer::<f64>::new(1);
        let host = |p: &<Faer<f64> as dac_core::Backend>::Params| {
            let mut v = vec![0.0; dac_core::Backend::spec(&b, p).num_params()];
            dac_core::Backend::params_to_host(&b, p, &mut v);
            v
        };
        let mut last = [
            host(&agent.critic.model.params),
            host(&agent.actor.model.params),
            host(&agent.critic.target),
            host(&agent.actor.target),
        ];
        let mut moves = [0; 4];
        let mut actor_steps_at = Vec::new();
        for t in 1..=10 {
            agent.update(&common::random_batch(t, BATCH, OBS, ACT));
            let now = [
                host(&agent.critic.model.params),
                host(&agent.actor.model.params),
                host(&agent.critic.target),
                host(&agent.actor.target),
            ];
            for i in 0..4 {
                if now[i] != last[i] {
                    moves[i] += 1;
                    if i == 1 {
                        actor_steps_at.push(t);
                    }
                }
            }
            last = now;
        }
        assert_eq!(
            moves,
            [10, 5, target_moves, target_moves],
            "{target_update:?}"
        );
        assert_eq!(actor_steps_at, vec![2, 4, 6, 8, 10]);
    }
}

/// `a' - mu_t(s')` lies in [-0.5, 0.5] before the action clip, the clip is
/// reached with large noise, and `a'` lies in [-1, 1].
#[test]
fn td3_target_noise_is_clipped_and_actions_stay_in_bounds() {
    let mut agent = td3(TargetUpdate::WithActor);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    for x in &mut agent.noise {
        let n: f64 = StandardNormal.sample(&mut rng);
        *x = 10.0 * n;
    }
    let batch = common::random_batch(2, BATCH, OBS, ACT);
    agent.critic_loss_grad(&batch);
    let mut at_clip = 0;
    for (&a, &mu) in agent.next_action.iter().zip(&agent.actor.target_action) {
        assert!((-1.0..=1.0).contains(&a), "{a}");
        if a.abs() < 1.0 {
            let d = a - mu;
            assert!(
                d.abs() <= 0.5 + 1e-12,
                "smoothing noise {d} beyond the clip"
            );
            if (d.abs() - 0.5).abs() < 1e-12 {
                at_clip += 1;
            }
        }
    }
    assert!(at_clip > 0, "large noise never reached the clip");
    // Exploration: noisy, clipped to [-1, 1]; evaluation: deterministic.
    let obs = &batch.obs[..OBS];
    let (mut a1, mut a2, mut e) = ([0.0f32; ACT], [0.0f32; ACT], [0.0f32; ACT]);
    agent.act(obs, &mut a1);
    agent.act(obs, &mut a2);
    assert_eq!(a1, a2);
    let mut differs = false;
    for _ in 0..50 {
        agent.explore(obs, &mut e);
        assert!(e.iter().all(|x| (-1.0..=1.0).contains(x)));
        differs |= e != a1;
    }
    assert!(differs, "exploration adds no noise");
}

/// RedQ draws 2 distinct members of 10 per gradient step; the pair changes
/// between steps and, over many, every member is drawn about equally often.
#[test]
fn redq_subsets_are_distinct_pairs_that_change() {
    let config = RedqConfig {
        common: CommonConfig {
            actor_hidden: vec![8],
            critic_hidden: vec![8],
            critic_layer_norm: false,
            num_critics: 10,
            batch_size: BATCH,
            ..CommonConfig::default()
        },
        ..RedqConfig::default()
    };
    let mut agent = Redq::new(Faer::<f64>::new(1), config.check().unwrap(), OBS, ACT, 3);
    let mut counts = [0usize; 10];
    let mut changes = 0;
    let mut last = Vec::new();
    for t in 0..20 {
        agent.update(&common::random_batch(t, BATCH, OBS, ACT));
        let s = agent.subset().to_vec();
        assert_eq!(s.len(), 2);
        assert_ne!(s[0], s[1], "{s:?}");
        changes += usize::from(s != last);
        last = s;
    }
    assert!(
        changes >= 15,
        "the subset changed only {changes} times in 20 steps"
    );
    for _ in 0..5_000 {
        agent.draw_subset();
        for &i in agent.subset() {
            counts[i] += 1;
        }
    }
    // Each member: expected 1,000 of 10,000 draws.
    assert!(
        counts.iter().all(|&c| (850..1150).contains(&c)),
        "{counts:?}"
    );
}

fn oac(shift: OacShift) -> Oac<Faer<f64>> {
    let config = OacConfig {
        common: CommonConfig {
            actor_hidden: vec![16, 16],
            critic_hidden: vec![16, 16],
            critic_layer_norm: false,
            batch_size: BATCH,
            ..CommonConfig::default()
        },
        shift,
        ..OacConfig::default()
    };
    let mut agent = Oac::new(Faer::new(1), config.check().unwrap(), OBS, ACT, 5);
    // A few updates so that the two critics disagree and the std is not
    // the initial one.
    for t in 0..5 {
        agent.update(&common::random_batch(t, BATCH, OBS, ACT));
    }
    agent
}

/// `mu_E - mu_T` has Mahalanobis length `sqrt(2 delta)` (or `delta` in the
/// released code's rule) and points along `Sigma g`; `g` is the derivative
/// of `Q_UB(s, tanh(mu))` in the pre-tanh mean (central differences).
#[test]
fn oac_shift_has_the_kl_bound_length_along_sigma_g() {
    for (shift, length) in [
        (OacShift::Sqrt2Delta, (2.0f64 * 3.69).sqrt()),
        (OacShift::Linear, 3.69),
    ] {
        let mut agent = oac(shift);
        for t in 0..4 {
            let batch = common::random_batch(100 + t, BATCH, OBS, ACT);
            let obs = &batch.obs[..OBS];
            agent.optimistic_shift(obs);
            let (mu, sd, g, mu_e) = (
                agent.mean.clone(),
                agent.std.clone(),
                agent.grad.clone(),
                agent.shifted_mean.clone(),
            );
            let maha = (0..ACT)
                .map(|i| ((mu_e[i] - mu[i]) / sd[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            // Exactly the bound's length, up to the eps in the denominator:
            // length * ||g|| / (||g|| + eps).
            let norm = (0..ACT).map(|i| (g[i] * sd[i]).powi(2)).sum::<f64>().sqrt();
            let want = length * norm / (norm + 1e-5);
            assert!(
                (maha - want).abs() < 1e-9 * want,
                "{shift:?}: length {maha} vs {want}"
            );
            assert!(
                norm > 1e-4,
                "the test needs a non-trivial gradient, got {norm}"
            );
            // Parallel to Sigma g: (mu_E - mu_T)_i / (sigma_i^2 g_i) is one constant.
            let ratios: Vec<f64> = (0..ACT)
                .map(|i| (mu_e[i] - mu[i]) / (sd[i] * sd[i] * g[i]))
                .collect();
            assert!(
                ratios
                    .iter()
                    .all(|r| (r - ratios[0]).abs() < 1e-9 * ratios[0].abs())
            );
            assert!(ratios[0] > 0.0, "the shift must increase the bound");
            // g against central differences of the bound.
            let h = 1e-6;
            for i in 0..ACT {
                let (mut up, mut down) = (mu.clone(), mu.clone());
                up[i] += h;
                down[i] -= h;
                let fd = (agent.upper_bound_grad(obs, &up) - agent.upper_bound_grad(obs, &down))
                    / (2.0 * h);
                assert!(
                    (fd - g[i]).abs() < 1e-6 * g[i].abs().max(1.0),
                    "g[{i}]: {} vs {fd}",
                    g[i]
                );
            }
        }
        // Exploration samples around mu_E; evaluation stays at tanh(mu_T).
        let batch = common::random_batch(7, BATCH, OBS, ACT);
        let obs = &batch.obs[..OBS];
        let mut a = [0.0f32; ACT];
        agent.act(obs, &mut a);
        agent.optimistic_shift(obs);
        for (&x, m) in a.iter().zip(&agent.mean) {
            assert!((x as f64 - m.tanh()).abs() < 1e-6);
        }
    }
}

/// The "-beta", "-tau" and "-KL" switches: fixed adjusters stay at their
/// initial values while the adjusted one moves; without the penalty pi_o's
/// loss is `-Q_ub` alone although the KL is still measured.
#[test]
fn dac_ablation_switches_fix_the_adjusters_and_drop_the_penalty() {
    use dac_core::Dac;
    use dac_core::DacConfig;
    let make = |f: fn(&mut DacConfig)| {
        let mut c = DacConfig {
            common: CommonConfig {
                actor_hidden: vec![16],
                critic_hidden: vec![16],
                batch_size: BATCH,
                ..CommonConfig::default()
            },
            ..DacConfig::default()
        };
        f(&mut c);
        let mut d = Dac::new(Faer::<f64>::new(1), c.check().unwrap(), OBS, ACT, 2);
        for t in 0..10 {
            d.update(&common::random_batch(t, BATCH, OBS, ACT));
        }
        d
    };
    let full = make(|_| {});
    assert!(full.beta_ub() != 0.0 && full.tau() != 1.0);
    let d = make(|c| c.adjust_optimism = false);
    assert_eq!(d.beta_ub(), 0.0);
    assert!(d.tau() != 1.0);
    let d = make(|c| c.adjust_kl_weight = false);
    assert_eq!(d.tau(), 1.0);
    assert!(d.beta_ub() != 0.0);
    let mut on = make(|_| {});
    let mut off = make(|c| c.kl_penalty = false);
    // Same state for both, pi_o moved off pi_c so the KL is not zero.
    off.import_state(&on.export_state()).unwrap();
    let batch = common::random_batch(50, BATCH, OBS, ACT);
    on.core.noise.fill(0.3);
    off.core.noise.fill(0.3);
    let (with_kl, kl_on) = on.optimistic_loss_grad(&batch);
    let (without, kl_off) = off.optimistic_loss_grad(&batch);
    assert!(kl_on > 0.0 && kl_on == kl_off, "{kl_on} {kl_off}");
    let weight = on.tau().min(20.0);
    let kl = kl_on * ACT as f64;
    assert!((with_kl - without - weight * kl).abs() < 1e-9 * with_kl.abs().max(1.0));
}
