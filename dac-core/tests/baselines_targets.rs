//! The baselines whose mechanism sits in the TD target, checked so that the
//! test fails when the mechanism is removed:
//! - ND-TOP (Moskovitz et al., 2021; App. G.1): the bandit's arithmetic
//!   (window, decay, `exp(w)` normalisation, learning rate, softmax) and the
//!   episode's arm reaching both the critic target and the actor's bound.
//! - RedQ (Chen et al., 2021): a new target subset per gradient step that
//!   reaches the TD target, and the actor (and temperature) every
//!   `actor_every` gradient steps.
//!
//! f64 backend throughout; `baselines.rs` has TD3, OAC and BRO.

use dac_core::bandit::{Bandit, BanditConfig};
use dac_core::config::CommonConfig;
use dac_core::{Agent, Redq, RedqConfig, Td3Config, Td3Objective};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

mod common;

use common::baselines::{ACT, BATCH, F, OBS, params, random_batch, small, td3};

// ------------------------------------------------------------- ND-TOP

/// The bandit's update, written out: f = R - R_prev; the window keeps the
/// last 5; f_hat = (f - mean) / (population std + 1e-4) (0 with one value);
/// the played arm's w decays by 0.9 and gains 0.1 f_hat / max(exp(w), 1e-4);
/// the arms are drawn by softmax(w).
#[test]
fn bandit_arithmetic_decay_normalisation_and_learning_rate() {
    let mut b = Bandit::new(BanditConfig::default(), 11);
    let mut w = [0.0f64; 2];
    let mut window: Vec<f64> = Vec::new();
    let mut prev = 0.0;
    let returns = [
        10.0, 30.0, 25.0, 60.0, 40.0, 45.0, 90.0, 20.0, 70.0, 65.0, 80.0, 30.0, 95.0, 100.0,
    ];
    let mut decayed_nonzero = 0;
    for (i, &r) in returns.iter().enumerate() {
        let k = b.arm();
        let f = r - prev;
        prev = r;
        window.push(f);
        if window.len() > 5 {
            window.remove(0);
        }
        let n = window.len() as f64;
        let mean = window.iter().sum::<f64>() / n;
        let sd = (window.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let f_hat = if window.len() > 1 {
            (f - mean) / (sd + 1e-4)
        } else {
            0.0
        };
        decayed_nonzero += usize::from(w[k] != 0.0);
        w[k] *= 0.9;
        w[k] += 0.1 * f_hat / w[k].exp().max(1e-4);
        b.update(r);
        for (j, (&got, &want)) in b.weights().iter().zip(&w).enumerate() {
            assert!(
                (got - want).abs() < 1e-12,
                "update {i}, arm {j}: w = {got}, want {want}"
            );
        }
        if i == 1 {
            // By hand: F = [10, 20], f = 20, mean 15, std 5.
            assert!((w[k] - 0.1 * 5.0 / 5.0001).abs() < 1e-15);
        }
        let z = w[0].exp() + w[1].exp();
        let p = b.probabilities();
        assert!((p[0] - w[0].exp() / z).abs() < 1e-12 && (p[1] - w[1].exp() / z).abs() < 1e-12);
    }
    assert!(
        decayed_nonzero >= 3,
        "the sequence must update arms whose weight is not 0 (decay and exp(w) unexercised)"
    );
    assert!(
        w[0] != 0.0 && w[1] != 0.0,
        "both arms must be played: {w:?}"
    );
}

/// Over 30 episodes, the arm the bandit draws for each episode is the beta
/// of that episode's critic target and of the actor's bound: ND-TOP's
/// losses equal those of a TD3 with the bound objective whose beta is set to
/// the arm, and differ from that TD3's at the other arm.
#[test]
fn nd_top_episode_arm_reaches_the_critic_target_and_the_actor_bound() {
    let mut top = td3(
        Td3Config {
            common: small(),
            ..Td3Config::nd_top()
        },
        8,
    );
    let mut bound = td3(
        Td3Config {
            common: small(),
            objective: Td3Objective::Bound,
            bandit: None,
            ..Td3Config::default()
        },
        8,
    );
    assert_eq!(top.bandit.as_ref().unwrap().beta(), top.beta);
    let arms = [-1.0, 0.0];
    let mut played = [0usize; 2];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    for episode in 0..30 {
        let batch = random_batch(200 + episode);
        let arm = top.bandit.as_ref().unwrap().arm();
        played[arm] += 1;
        let (beta, other) = (arms[arm], arms[1 - arm]);
        bound.beta = beta;
        let (ct, cb) = (
            top.critic_loss_grad(&batch).0,
            bound.critic_loss_grad(&batch).0,
        );
        assert_eq!(
            ct, cb,
            "episode {episode}: the critic target's beta is not the arm's {beta}"
        );
        let (at, ab) = (top.actor_loss_grad(&batch), bound.actor_loss_grad(&batch));
        assert_eq!(
            at, ab,
            "episode {episode}: the actor's beta is not the arm's {beta}"
        );
        bound.beta = other;
        assert_ne!(
            cb,
            bound.critic_loss_grad(&batch).0,
            "the arms give one target"
        );
        assert_ne!(ab, bound.actor_loss_grad(&batch), "the arms give one bound");
        bound.beta = beta;
        // Two gradient steps (one actor step) in the episode, in step.
        for u in 0..2 {
            let b = random_batch(1000 + 2 * episode + u);
            top.update(&b);
            bound.update(&b);
        }
        top.on_episode_end(rng.random_range(-100.0..100.0));
    }
    assert!(played.iter().all(|&p| p >= 5), "arms played {played:?}");
}

// --------------------------------------------------------------- RedQ

fn redq(actor_every: usize, seed: u64) -> Redq<F> {
    let config = RedqConfig {
        common: CommonConfig {
            num_critics: 10,
            ..small()
        },
        actor_every,
        ..RedqConfig::default()
    };
    Redq::new(F::new(1), config.check().unwrap(), OBS, ACT, seed)
}

/// Each gradient step draws its own pair of target members, and the pair
/// is what enters the TD target: the same pair gives the same loss, other
/// pairs other losses.
#[test]
fn redq_draws_a_subset_per_update_and_the_target_uses_it() {
    let mut agent = redq(1, 3);
    let mut subsets = Vec::new();
    for t in 0..20 {
        agent.update(&random_batch(t));
        subsets.push(agent.subset().to_vec());
    }
    let changes = subsets.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        changes >= 15,
        "the subset changed {changes} times in 20 updates"
    );
    let batch = random_batch(99);
    let mut loss_of = std::collections::BTreeMap::new();
    for _ in 0..60 {
        agent.draw_subset();
        let mut s = agent.subset().to_vec();
        s.sort();
        let loss = agent.critic_loss_grad(&batch).0;
        if let Some(&l) = loss_of.get(&s) {
            assert_eq!(
                l, loss,
                "subset {s:?}: the loss is not a function of the subset"
            );
        }
        loss_of.insert(s, loss);
    }
    let mut distinct: Vec<f64> = loss_of.values().copied().collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    // Subsets that share the member lowest on every row share the target,
    // so not every pair has its own loss; the pair must still matter.
    assert!(
        loss_of.len() >= 10 && 2 * distinct.len() >= loss_of.len(),
        "{} subsets, {} losses: the subset does not reach the target",
        loss_of.len(),
        distinct.len()
    );
}

/// RedQ's TD target is the minimum over its random pair (Chen et al. 2021,
/// Alg. 1 line 7), computed here from the critic's own outputs: `y = r +
/// gamma m (min_{i in M} Q_t,i(s', a') - alpha log pi(a'|s'))` and the loss
/// `sum_i mean_j (Q_i(s, a) - y)^2` over all ten members. The pair's mean
/// (or any member outside the pair) gives another loss.
#[test]
fn redq_target_is_the_minimum_over_its_pair() {
    let mut agent = redq(1, 6);
    for t in 0..5 {
        agent.update(&random_batch(t));
    }
    let batch = random_batch(77);
    for _ in 0..5 {
        agent.draw_subset();
        let pair = agent.subset().to_vec();
        let loss = agent.critic_loss_grad(&batch).0;
        let c = &agent.core;
        let (n, k) = (BATCH, c.critic.members());
        let (alpha, gamma) = (c.alpha(), c.config.discount);
        let loss_with = |bound: &dyn Fn(&[f64]) -> f64| {
            let mut total = 0.0;
            for j in 0..n {
                let q_next: Vec<f64> = pair.iter().map(|&i| c.critic.q_target[i * n + j]).collect();
                let y = batch.reward[j] as f64
                    + gamma
                        * batch.mask[j] as f64
                        * (bound(&q_next) - alpha * c.actor.sample.log_prob[j]);
                total += (0..k)
                    .map(|i| (c.critic.q[i * n + j] - y).powi(2))
                    .sum::<f64>();
            }
            total / n as f64
        };
        let want = loss_with(&|q| q.iter().copied().fold(f64::INFINITY, f64::min));
        assert!(
            (loss - want).abs() < 1e-9 * want.abs().max(1.0),
            "pair {pair:?}: loss {loss}, with the pair's minimum {want}"
        );
        let mean = loss_with(&|q| q.iter().sum::<f64>() / q.len() as f64);
        assert!(
            (mean - want).abs() > 1e-6,
            "the test cannot tell min from mean"
        );
    }
}

/// RedQ's actor maximises the mean of all N critics (`actor_pessimism` 0,
/// Chen et al. 2021, Alg. 1 line 12), not the target's pessimistic bound:
/// its loss equals `mean(alpha log pi(a|s)) - mean_j mean_i Q_i(s, a_j)`
/// recomputed here from the critic's outputs at the actor's sample.
#[test]
fn redq_actor_maximises_the_mean_of_all_critics() {
    let mut agent = redq(1, 8);
    for t in 0..5 {
        agent.update(&random_batch(t));
    }
    assert_eq!(
        agent.core.config.pessimism, -1.0,
        "the target's min of the pair"
    );
    let batch = random_batch(88);
    let (loss, _) = agent.actor_loss_grad(&batch);
    let c = &agent.core;
    let (n, k) = (BATCH, c.critic.members());
    let mean_q = c.critic.q.iter().sum::<f64>() / (n * k) as f64;
    let mean_log_pi = c.actor.sample.log_prob.iter().sum::<f64>() / n as f64;
    let want = c.alpha() * mean_log_pi - mean_q;
    assert!(
        (loss - want).abs() < 1e-12,
        "actor loss {loss}, with all members' mean {want}"
    );
}

/// `actor_every = 3`: the actor and alpha move on gradient steps 3, 6, 9;
/// the critic on every step. `actor_every = 1`: the actor on every step.
#[test]
fn redq_actor_and_temperature_step_every_actor_every_updates() {
    for (every, want) in [(3usize, vec![3u64, 6, 9]), (1, (1..=9).collect())] {
        let mut agent = redq(every, 4);
        let snap = |a: &Redq<F>| {
            let s = a.export_state();
            (
                params(&s.tensors, "critic"),
                params(&s.tensors, "actor"),
                format!("{:?}", s.meta.scalars),
            )
        };
        let mut last = snap(&agent);
        let (mut critic, mut actor, mut alpha) = (Vec::new(), Vec::new(), Vec::new());
        for t in 1..=9 {
            agent.update(&random_batch(t));
            let now = snap(&agent);
            if now.0 != last.0 {
                critic.push(t);
            }
            if now.1 != last.1 {
                actor.push(t);
            }
            if now.2 != last.2 {
                alpha.push(t);
            }
            last = now;
        }
        assert_eq!(critic, (1..=9).collect::<Vec<_>>(), "every {every}");
        assert_eq!(actor, want, "actor, every {every}");
        assert_eq!(alpha, want, "alpha, every {every}");
    }
}
