//! The Figure 4 ablations that change DAC's update (App. G.3), each
//! against the same trained agent without it: +KL adds the KL to pi_c's
//! loss, -pi keeps one actor at a fixed optimism, +Det takes a hard TD
//! target at pi_c's mean. f64 backend, as dac_behaviour.rs.

use common::dac_agent::*;
use dac_core::losses;
use dac_core::{Agent, CopySchedule, Dac, DacConfig, OptimisticInit};
use dac_nn::Faer;
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

mod common;

/// A trained DAC and a copy of it in the same state (parameters, Adam,
/// adjusters, noise stream) with one ablation's switches set by `change`.
fn trained_pair(change: fn(&mut DacConfig)) -> (Agent64, Agent64) {
    let mut plain = agent(OptimisticInit::Independent, CopySchedule::Never, 11);
    train(&mut plain, 10);
    let mut c = config(OptimisticInit::Independent, CopySchedule::Never);
    change(&mut c);
    let mut ablated = Dac::new(Faer::<f64>::new(1), c.check().unwrap(), OBS, ACT, 12);
    ablated.import_state(&plain.export_state()).unwrap();
    (plain, ablated)
}

/// The first two noise draws of the next gradient step (TD target, pi_c).
fn next_step_noise(dac: &Agent64) -> (Vec<f64>, Vec<f64>) {
    let mut rng: Xoshiro256PlusPlus = dac.export_state().meta.rngs["noise"].clone();
    let mut draw = || -> Vec<f64> {
        (0..BATCH * ACT)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect()
    };
    let first = draw();
    (first, draw())
}

#[test]
fn plus_kl_adds_the_kl_to_pi_cs_loss_and_nothing_else() {
    let (mut plain, mut plus) = trained_pair(|d| d.kl_on_conservative = true);
    let mut o = snapshot_actor(&plus, true);
    let mut c = snapshot_actor(&plus, false);
    let weight = plus.tau().min(plus.config().kl_weight_cap);
    let batch = random_batch(21);
    let kl = kl_per_dim(&mut o, &mut c, &batch.obs) * ACT as f64;
    assert!(kl > 1e-3, "the actors must differ: KL {kl}");
    let m0 = plain.update(&batch).clone();
    let m1 = plus.update(&batch).clone();
    // The critic step comes first and is untouched.
    assert_eq!(m0.critic_loss, m1.critic_loss);
    // pi_c's loss is eq. 2 plus min(tau, 20) KL(pi_o before, pi_c before).
    let extra = m1.actor_loss - m0.actor_loss;
    assert!(
        (extra - weight * kl).abs() < 1e-12 * (weight * kl),
        "pi_c's loss grew by {extra}, want min(tau, 20) KL = {}",
        weight * kl
    );
    assert_eq!(m0.temperature(), m1.temperature());
    // So pi_c moved differently, and through it pi_o's KL anchor.
    assert_ne!(pi_c(&plain), pi_c(&plus));
    assert_ne!(m0.optimistic().unwrap().kl, m1.optimistic().unwrap().kl);
}

#[test]
fn minus_pi_keeps_one_actor_at_a_fixed_optimism() {
    let (_, mut single) = trained_pair(|d| {
        d.single_actor = true;
        d.init_optimism = 0.3;
        d.copy_schedule = CopySchedule::Every { every: 1 };
    });
    // import_state brought the adjusters' trained values; -pi starts from
    // beta_ub_0 as a fresh run would.
    single.reset_adjusters();
    let beta = single.beta_ub();
    assert!((beta - 0.3).abs() < 1e-12);
    let before_o = pi_o(&single);
    let alpha = single.core.alpha();
    let mut c_before = snapshot_actor(&single, false);
    let batch = random_batch(22);
    let (_, noise2) = next_step_noise(&single);
    let m = single.update(&batch).clone();
    let d = m.dac().unwrap();
    assert_eq!((d.beta_ub, d.optimistic.as_ref()), (beta, None));
    // pi_c's loss: alpha log pi_c - (Q_mu + beta_ub Q_sigma), through the
    // critic just updated, a ~ pi_c before its step.
    let b = Faer::<f64>::new(1);
    let k = single.config().common.num_critics;
    c_before.forward(&b, &batch.obs, &noise2, 1.0);
    single
        .core
        .critic
        .forward(&b, &batch.obs, &c_before.sample.action);
    let mut g = vec![0.0; k * BATCH];
    let q_ub = losses::bound_mean(&single.core.critic.q, k, BATCH, beta, 1.0, &mut g);
    let mean_log_pi = c_before.sample.log_prob.iter().sum::<f64>() / BATCH as f64;
    let want = alpha * mean_log_pi - q_ub;
    assert!(
        (m.actor_loss - want).abs() < 1e-12 * want.abs(),
        "actor loss {} vs the fixed upper bound {want}",
        m.actor_loss
    );
    // More steps and a copy step: pi_o and beta_ub never move.
    train(&mut single, 5);
    single.on_agent_step(10);
    assert_eq!(pi_o(&single), before_o);
    assert_eq!(single.beta_ub(), beta);
    // pi_c explores with the scaled std; pi_o plays no part.
    let obs = [0.05f32, -0.04, 0.03];
    let (mu_c, std_c) = mean_std(&mut single.core.actor, &b, &obs);
    let (mu_o, _) = mean_std(&mut single.optimistic, &b, &obs);
    let n = 20_000;
    let (mut sum, mut sum2) = ([0.0f64; ACT], [0.0f64; ACT]);
    let mut a = [0.0f32; ACT];
    for _ in 0..n {
        single.explore(&obs, &mut a);
        for i in 0..ACT {
            let u = (a[i] as f64).atanh();
            sum[i] += u;
            sum2[i] += u * u;
        }
    }
    let f_sigma = single.config().std_multiplier;
    for i in 0..ACT {
        let mean = sum[i] / n as f64;
        let sd = (sum2[i] / n as f64 - mean * mean).sqrt();
        let se = f_sigma * std_c[i] / (n as f64).sqrt();
        assert!(
            (mean - mu_c[i]).abs() < 5.0 * se,
            "dim {i}: {mean} vs {}",
            mu_c[i]
        );
        assert!((mu_o[i] - mu_c[i]).abs() > 50.0 * se, "actors alike");
        assert!(
            (sd / (f_sigma * std_c[i]) - 1.0).abs() < 0.04,
            "dim {i}: sd {sd}"
        );
    }
}

#[test]
fn plus_det_takes_a_hard_td_target_at_pi_cs_mean() {
    let (mut plain, mut det) = trained_pair(|d| d.deterministic_conservative = true);
    let mut before = agent(OptimisticInit::Independent, CopySchedule::Never, 99);
    before.import_state(&det.export_state()).unwrap();
    let batch = random_batch(23);
    let m0 = plain.update(&batch).clone();
    let m1 = det.update(&batch).clone();
    // Eq. 1 with a' = tanh(mu_c(s')) (zero noise) and no entropy term.
    let mut c = snapshot_actor(&before, false);
    let zero = vec![0.0; BATCH * ACT];
    let want = td_loss_with(&mut before, &mut c, &batch, &zero, 0.0);
    assert!(
        (m1.critic_loss - want).abs() < 1e-12 * want.abs(),
        "critic loss {} vs the hard target {want}",
        m1.critic_loss
    );
    let soft_at_mean = td_loss(&mut before, &mut c, &batch, &zero);
    assert!(
        (soft_at_mean - want).abs() > 1e-9,
        "the entropy term must matter"
    );
    assert!(
        (m0.critic_loss - want).abs() > 1e-9,
        "the soft target differs"
    );
    // pi_o still explores, stochastically.
    let obs = [0.1f32, 0.2, -0.1];
    let (mut a1, mut a2) = ([0.0f32; ACT], [0.0f32; ACT]);
    det.explore(&obs, &mut a1);
    det.explore(&obs, &mut a2);
    assert_ne!(a1, a2);
}
