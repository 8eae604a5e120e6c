//! BRO (`dac_core::Bro`): every loss's gradient through dac-core's chain
//! rule and the faer backend against central finite differences in f64,
//! faer-candle parity over whole updates, and the mechanisms of the
//! released code (docs/references.md, BRO §1-§3): the target averages the
//! members per quantile (no min), pi_o explores around pi_c's mean with
//! 0.75 of its std, and at init (shift near 0, KL below k*) beta_o rises
//! while the KL weight falls.

use dac_core::BroConfig;
use dac_core::config::{BroNetShape, CommonConfig};
use dac_core::replay::Batch;
use dac_core::state::TensorData;
use dac_core::{Agent, Backend, Bro};
use dac_nn::{Candle, Faer};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

type B = Faer<f64>;
const OBS: usize = 4;
const ACT: usize = 2;
const BATCH: usize = 5;

mod common;
use common::gradcheck::{check, fill_noise};

/// BRO at toy sizes: BroNets of width 8 (critic 2 blocks, actors 1), 7 quantiles.
fn small() -> BroConfig {
    let d = BroConfig::default();
    BroConfig {
        common: CommonConfig {
            critic_bronet: Some(BroNetShape {
                width: 8,
                blocks: 2,
            }),
            actor_bronet: Some(BroNetShape {
                width: 6,
                blocks: 1,
            }),
            batch_size: BATCH,
            ..d.common
        },
        quantiles: 7,
        optimistic_bronet: BroNetShape {
            width: 6,
            blocks: 1,
        },
        ..d
    }
}

fn bro<Bk: Backend>(backend: Bk, config: BroConfig, seed: u64) -> Bro<Bk> {
    Bro::new(backend, config.check().unwrap(), OBS, ACT, seed)
}

fn random_batch(seed: u64) -> Batch {
    common::random_batch(seed, BATCH, OBS, ACT)
}

#[test]
fn quantile_critic_loss_gradient() {
    let mut a = bro(B::new(1), small(), 3);
    let batch = random_batch(1);
    fill_noise(2, &mut a.core.noise);
    a.critic_loss_grad(&batch);
    let c = &a.core;
    let analytic = c.critic.model.grads_to_host(&c.backend);
    let base = c.critic.model.to_host(&c.backend);
    check("BRO quantile critic loss", &base, &analytic, |p| {
        a.core.critic.model.load(&a.core.backend, p);
        a.critic_loss_grad(&batch).0
    });
}

#[test]
fn conservative_actor_loss_gradient() {
    let mut a = bro(B::new(1), small(), 4);
    a.core.log_alpha.value = 0.3f64.ln();
    let batch = random_batch(5);
    fill_noise(6, &mut a.core.noise);
    a.actor_loss_grad(&batch);
    let c = &a.core;
    let analytic = c.actor.model.grads_to_host(&c.backend);
    let base = c.actor.model.to_host(&c.backend);
    check("BRO pi_c loss", &base, &analytic, |p| {
        a.core.actor.model.load(&a.core.backend, p);
        a.actor_loss_grad(&batch).0
    });
}

#[test]
fn optimistic_actor_loss_gradient_with_its_kl_term() {
    // A larger shift head so that the KL term matters, and beta_o, tau away
    // from their initial values.
    let config = BroConfig {
        shift_gain: 1.0,
        ..small()
    };
    let mut a = bro(B::new(1), config, 7);
    a.adjusters.optimism.value = 0.4;
    a.adjusters.kl_weight.value = 0.2;
    let batch = random_batch(9);
    fill_noise(10, &mut a.core.noise);
    fill_noise(11, &mut a.optimistic_noise);
    let (_, kl) = a.optimistic_loss_grad(&batch);
    assert!(kl > 1e-3, "the KL term is exercised ({kl})");
    let b = &a.core.backend;
    let analytic = a.optimistic.model.grads_to_host(b);
    let base = a.optimistic.model.to_host(b);
    // The head's bias is held at zero: its gradient is zero, the rest moves.
    let spec = a.optimistic.spec.clone();
    let bias = spec
        .tensors()
        .into_iter()
        .find(|t| t.name == format!("layer{}.bias", spec.layers() - 1))
        .unwrap();
    assert!(
        analytic[bias.offset..bias.offset + bias.len()]
            .iter()
            .all(|&g| g == 0.0)
    );
    let mut skip_bias = analytic.clone();
    let mut loss_at = |p: &[f64]| {
        a.optimistic.model.load(&a.core.backend, p);
        a.optimistic_loss_grad(&batch).0
    };
    // Finite differences of the bias are not zero (it is a real input of
    // the loss); compare them on the other parameters only.
    let mut base_nb = base.clone();
    for i in bias.offset..bias.offset + bias.len() {
        skip_bias[i] = 0.0;
        base_nb[i] = 0.0;
    }
    let idx: Vec<usize> = (0..base.len())
        .filter(|i| !(bias.offset..bias.offset + bias.len()).contains(i))
        .collect();
    let sub = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    check(
        "BRO pi_o loss (-Q_ub + tau KL)",
        &sub(&base),
        &sub(&analytic),
        |q| {
            let mut p = base.clone();
            for (&i, &x) in idx.iter().zip(q) {
                p[i] = x;
            }
            loss_at(&p)
        },
    );
}

fn f64s(t: &TensorData) -> Vec<f64> {
    match t {
        TensorData::F32(v) => v.iter().map(|&x| x as f64).collect(),
        TensorData::F64(v) => v.clone(),
    }
}

/// Runs `n` updates on seeded batches; returns every exported tensor as f64.
fn run<Bk: Backend>(backend: Bk, n: u64) -> Vec<(String, Vec<f64>)> {
    let mut a = bro(backend, small(), 11);
    for i in 0..n {
        a.update(&random_batch(100 + i));
    }
    let s = a.export_state();
    let mut out: Vec<(String, Vec<f64>)> = s
        .tensors
        .iter()
        .map(|(k, t)| (k.clone(), f64s(&t.data)))
        .collect();
    out.sort_by(|x, y| x.0.cmp(&y.0));
    out.push(("beta_o".into(), vec![a.beta_o()]));
    out.push(("tau".into(), vec![a.tau()]));
    out.push(("alpha".into(), vec![a.core.alpha()]));
    out
}

#[test]
fn faer_and_candle_agree_over_30_updates_f64() {
    let (f, c) = (run(Faer::<f64>::new(1), 30), run(Candle::<f64>::cpu(), 30));
    assert_eq!(f.len(), c.len());
    for ((name, x), (name2, y)) in f.iter().zip(&c) {
        assert_eq!(name, name2);
        let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let d = x
            .iter()
            .zip(y)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            / scale;
        assert!(d < 1e-9, "{name}: faer vs candle {d:.2e}");
    }
}

#[test]
fn target_is_the_members_mean_per_quantile_not_the_min() {
    // Make the two target members differ, then compare the TD loss against
    // the one computed from the members' mean: identical when pessimism is
    // 0, different with pessimism -1 (the min's analogue).
    let mut a = bro(B::new(1), small(), 12);
    let b = B::new(1);
    let spec = a.core.critic.spec.clone();
    let mut t = a.core.critic.model.to_host(&b);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(13);
    for x in &mut t {
        *x += 0.3 * rng.sample::<f64, _>(StandardNormal);
    }
    a.core.critic.target = b.params_from_host(&spec, &t);
    let batch = random_batch(14);
    fill_noise(15, &mut a.core.noise);
    let mean_loss = a.critic_loss_grad(&batch).0;
    // The same loss with the target replaced by the members' average member:
    // a target whose two members both equal (z1 + z2) / 2 is not reachable
    // by parameters, so check through the host formula instead.
    let c = &mut a.core;
    c.actor.forward(&c.backend, &batch.next_obs, &c.noise, 1.0);
    c.critic
        .forward_target(&c.backend, &batch.next_obs, &c.actor.sample.action);
    let z = c.critic.q_target.clone();
    let n = 7;
    let mut y = vec![0.0; BATCH * n];
    for r in 0..BATCH {
        for j in 0..n {
            let (z1, z2) = (z[r * n + j], z[(BATCH + r) * n + j]);
            assert!((z1 - z2).abs() > 1e-6, "members differ");
            y[r * n + j] = batch.reward[r] as f64
                + 0.99
                    * batch.mask[r] as f64
                    * ((z1 + z2) / 2.0 - c.alpha() * c.actor.sample.log_prob[r]);
        }
    }
    let mut taus = vec![0.0; n];
    dac_core::quantile::midpoint_fractions(&mut taus);
    let mut action = vec![0.0; batch.action.len()];
    for (d, &s) in action.iter_mut().zip(&batch.action) {
        *d = s as f64;
    }
    c.critic.forward(&c.backend, &batch.obs, &action);
    let mut g = vec![0.0; c.critic.q.len()];
    let want = dac_core::quantile::quantile_huber_loss(&c.critic.q, &y, &taus, 2, 1.0, &mut g);
    assert!((mean_loss - want).abs() < 1e-12, "{mean_loss} vs {want}");
    let mut p = a.config().clone();
    p.common.pessimism = -1.0;
    let mut pess = bro(B::new(1), p, 12);
    pess.core.critic.target = B::new(1).params_from_host(&spec, &t);
    fill_noise(15, &mut pess.core.noise);
    let pess_loss = pess.critic_loss_grad(&batch).0;
    assert!(
        (pess_loss - mean_loss).abs() > 1e-6,
        "pessimism changes the target"
    );
}

#[test]
fn explores_with_the_shifted_mean_and_three_quarters_of_pi_c_std() {
    // With the shift held at exactly zero (head weights zeroed), explore's
    // pre-tanh actions are N(mu_c, (0.75 std_c)^2): check mean and std.
    let mut a = bro(B::new(1), small(), 16);
    let b = B::new(1);
    let spec = a.optimistic.spec.clone();
    let mut v = a.optimistic.model.to_host(&b);
    let w = spec
        .tensors()
        .into_iter()
        .find(|t| t.name == format!("layer{}.weight", spec.layers() - 1))
        .unwrap();
    v[w.offset..w.offset + w.len()].fill(0.0);
    a.optimistic.model.load(&b, &v);
    let obs = [0.3f32, -0.2, 0.5, 0.1];
    let mut det = [0.0f32; ACT];
    a.core
        .actor
        .act(&a.core.backend, &obs, &[0.0; ACT], 0.0, &mut det);
    let (mu, sd) = (
        a.core.actor.last_act().mean.clone(),
        a.core.actor.last_act().std.clone(),
    );
    let n = 20_000;
    let (mut s1, mut s2) = ([0.0f64; ACT], [0.0f64; ACT]);
    let mut act = [0.0f32; ACT];
    for _ in 0..n {
        a.explore(&obs, &mut act);
        for k in 0..ACT {
            let u = (act[k] as f64).clamp(-0.999_999, 0.999_999).atanh();
            s1[k] += u;
            s2[k] += u * u;
        }
    }
    for k in 0..ACT {
        let m = s1[k] / n as f64;
        let s = (s2[k] / n as f64 - m * m).sqrt();
        let want = 0.75 * sd[k];
        assert!(
            (m - mu[k]).abs() < 5.0 * want / (n as f64).sqrt(),
            "mean {m} vs {}",
            mu[k]
        );
        assert!(
            (s / want - 1.0).abs() < 0.03,
            "std {s} vs 0.75 std_c = {want}"
        );
    }
}

#[test]
fn adjusters_follow_the_kl_against_its_target() {
    // A near-zero shift (head gain 1e-6): KL / |A| far below k* = 0.05, so
    // the first update raises beta_o and lowers tau. A large shift (gain 3):
    // KL above k*, and the opposite. (Adam's first step moves each raw
    // parameter by its learning rate against the gradient's sign.)
    for seed in [17, 18, 19] {
        for (gain, below) in [(1e-6, true), (3.0, false)] {
            let config = BroConfig {
                shift_gain: gain,
                ..small()
            };
            let mut a = bro(B::new(1), config, seed);
            let (b0, t0) = (a.beta_o(), a.tau());
            assert!((b0 - 1.0).abs() < 1e-12 && (t0 - 0.25).abs() < 1e-12);
            let kl = a.update(&random_batch(seed)).optimistic().unwrap().kl;
            assert_eq!(kl < 0.05, below, "gain {gain}: KL / |A| = {kl}");
            let (b1, t1) = (a.beta_o(), a.tau());
            if below {
                assert!(
                    b1 > b0 && t1 < t0,
                    "KL {kl}: beta {b0} -> {b1}, tau {t0} -> {t1}"
                );
            } else {
                assert!(
                    b1 < b0 && t1 > t0,
                    "KL {kl}: beta {b0} -> {b1}, tau {t0} -> {t1}"
                );
            }
        }
    }
}
