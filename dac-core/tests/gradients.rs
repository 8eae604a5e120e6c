//! Every loss of SAC, DAC (and its ablations), TD3 and RedQ differentiated by dac-core's chain rule through
//! the faer backend, against central finite differences in f64 on random
//! inputs. Criterion: the largest deviation between the analytic and the
//! numerical gradient, relative to the largest gradient entry, is < 1e-4.

use dac_core::config::CommonConfig;
use dac_core::replay::Batch;
use dac_core::{Backend, Dac, Sac};
use dac_core::{CopySchedule, DacConfig, SacConfig};
use dac_nn::Faer;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

type B = Faer<f64>;
const OBS: usize = 4;
const ACT: usize = 2;
const BATCH: usize = 6;

fn small(layer_norm: bool) -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![8, 7],
        critic_hidden: vec![9, 8],
        critic_layer_norm: layer_norm,
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

mod common;
use common::gradcheck::{check, fill_noise};

fn random_batch(seed: u64) -> Batch {
    common::random_batch(seed, BATCH, OBS, ACT)
}

#[test]
fn critic_td_loss_gradient_with_and_without_layer_norm() {
    for ln in [true, false] {
        let config = SacConfig { common: small(ln) }.check().unwrap();
        let mut sac = Sac::new(B::new(1), config, OBS, ACT, 3);
        let batch = random_batch(1);
        let c = &mut sac.core;
        fill_noise(2, &mut c.noise);
        c.critic_loss_grad(&batch);
        let analytic = c.critic.model.grads_to_host(&c.backend);
        let base = c.critic.model.to_host(&c.backend);
        check(
            &format!("critic TD loss (layer_norm={ln})"),
            &base,
            &analytic,
            |p| {
                c.critic.model.load(&c.backend, p);
                c.critic_loss_grad(&batch).0
            },
        );
    }
}

#[test]
fn conservative_actor_loss_gradient() {
    for ln in [true, false] {
        let config = SacConfig { common: small(ln) }.check().unwrap();
        let mut sac = Sac::new(B::new(1), config, OBS, ACT, 4);
        let batch = random_batch(5);
        let c = &mut sac.core;
        c.log_alpha.value = 0.3f64.ln();
        fill_noise(6, &mut c.noise);
        c.actor_loss_grad(&batch);
        let analytic = c.actor.model.grads_to_host(&c.backend);
        let base = c.actor.model.to_host(&c.backend);
        check(
            &format!("conservative actor loss (critic layer_norm={ln})"),
            &base,
            &analytic,
            |p| {
                c.actor.model.load(&c.backend, p);
                c.actor_loss_grad(&batch).0
            },
        );
    }
}

#[test]
fn optimistic_actor_loss_gradient_with_its_kl_term() {
    let config = DacConfig {
        common: small(true),
        copy_schedule: CopySchedule::Never,
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    let mut dac = Dac::new(B::new(1), config, OBS, ACT, 7);
    // Move pi_o away from pi_c so the KL term has a gradient, and pick
    // beta_ub and tau away from their initial values.
    let backend = B::new(1);
    let spec = dac.optimistic.spec.clone();
    let base = dac.optimistic.model.to_host(&backend);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
    let moved: Vec<f64> = base
        .iter()
        .map(|x| x + 0.01 * rng.sample::<f64, _>(StandardNormal))
        .collect();
    // Moving only the log-std head leaves the means equal, so the KL and its
    // gradient come from the std terms alone (the mean term dominates otherwise).
    let mut std_only = base.clone();
    let last = spec.layers() - 1;
    for t in spec
        .tensors()
        .into_iter()
        .filter(|t| t.name.starts_with(&format!("layer{last}.")))
    {
        let width = *t.shape.last().unwrap();
        for (i, x) in std_only[t.offset..t.offset + t.len()]
            .iter_mut()
            .enumerate()
        {
            if i % width >= ACT {
                *x += 0.3 * rng.sample::<f64, _>(StandardNormal);
            }
        }
    }
    dac.adjusters.optimism.value = 1.7f64.ln(); // beta_ub = 0.7
    dac.adjusters.kl_weight.value = 2.5f64.ln(); // tau = 2.5
    let batch = random_batch(9);
    fill_noise(10, &mut dac.core.noise);
    let cases = [
        ("Q_ub + tau KL", &moved),
        ("tau KL alone", &moved),
        ("tau KL alone, std terms", &std_only),
    ];
    for (term, start) in cases {
        if term.starts_with("tau KL alone") {
            // Zero the critic's output layer: Q is then constant in the
            // action and the gradient is the KL term's alone.
            let mut critic = dac.core.critic.model.to_host(&backend);
            let cspec = dac.core.critic.spec.clone();
            let w = cspec
                .tensors()
                .into_iter()
                .find(|t| t.name == format!("layer{}.weight", cspec.layers() - 1))
                .unwrap();
            critic[w.offset..w.offset + w.len()].fill(0.0);
            dac.core.critic.model.load(&backend, &critic);
        }
        dac.optimistic.model.load(&backend, start);
        let (_, kl) = dac.optimistic_loss_grad(&batch);
        assert!(kl > 1e-3, "the test needs a non-zero KL, got {kl}");
        eprintln!("{term}: KL per dimension {kl:.3}");
        let analytic = dac.optimistic.model.grads_to_host(&backend);
        check(
            &format!("optimistic actor loss ({term})"),
            start,
            &analytic,
            |p| {
                dac.optimistic.model.load(&backend, p);
                dac.optimistic_loss_grad(&batch).0
            },
        );
    }
}

/// The ablations' pi_c losses: "+KL" (eq. 2 plus `min(tau, 20) KL(pi_o ||
/// pi_c)`, differentiated in pi_c only) and "-pi" (the upper bound at a
/// fixed beta_ub), through `Dac::conservative_loss_grad`.
#[test]
fn ablated_conservative_actor_loss_gradients() {
    type Change = fn(&mut DacConfig);
    let cases: [(&str, Change); 2] = [
        ("+KL", |d| d.kl_on_conservative = true),
        ("-pi", |d| {
            d.single_actor = true;
            d.init_optimism = 0.7;
        }),
    ];
    let backend = B::new(1);
    for (name, change) in cases {
        let mut config = DacConfig {
            common: small(true),
            copy_schedule: CopySchedule::Never,
            ..DacConfig::default()
        };
        change(&mut config);
        let mut dac = Dac::new(B::new(1), config.check().unwrap(), OBS, ACT, 17);
        // pi_o away from pi_c so the KL has a gradient; tau away from 1.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(18);
        let moved: Vec<f64> = dac
            .optimistic
            .model
            .to_host(&backend)
            .iter()
            .map(|x| x + 0.05 * rng.sample::<f64, _>(StandardNormal))
            .collect();
        dac.optimistic.model.load(&backend, &moved);
        dac.adjusters.kl_weight.value = 2.5f64.ln();
        dac.core.log_alpha.value = 0.3f64.ln();
        let batch = random_batch(19);
        fill_noise(20, &mut dac.core.noise);
        let base = dac.core.actor.model.to_host(&backend);
        dac.conservative_loss_grad(&batch);
        let analytic = dac.core.actor.model.grads_to_host(&backend);
        check(
            &format!("conservative actor loss ({name})"),
            &base,
            &analytic,
            |p| {
                dac.core.actor.model.load(&backend, p);
                dac.conservative_loss_grad(&batch).0
            },
        );
    }
}

/// TD3's critic regression (target actor, smoothing noise and target
/// critics held fixed) and its actor loss, both objectives, through the
/// tanh of the deterministic actor.
#[test]
fn td3_critic_and_actor_loss_gradients() {
    use dac_core::Td3;
    use dac_core::{Td3Config, Td3Objective};
    for objective in [Td3Objective::FirstCritic, Td3Objective::Bound] {
        let config = Td3Config {
            common: small(false),
            objective,
            ..Td3Config::default()
        }
        .check()
        .unwrap();
        let mut td3 = Td3::new(B::new(1), config, OBS, ACT, 11);
        td3.beta = -0.6;
        let batch = random_batch(12);
        fill_noise(13, &mut td3.noise);
        td3.critic_loss_grad(&batch);
        let b = B::new(1);
        let analytic = td3.critic.model.grads_to_host(&b);
        let base = td3.critic.model.to_host(&b);
        check("TD3 critic loss", &base, &analytic, |p| {
            td3.critic.model.load(&b, p);
            td3.critic_loss_grad(&batch).0
        });
        td3.actor_loss_grad(&batch);
        let analytic = td3.actor.model.grads_to_host(&b);
        let base = td3.actor.model.to_host(&b);
        check(
            &format!("TD3 actor loss ({objective:?})"),
            &base,
            &analytic,
            |p| {
                td3.actor.model.load(&b, p);
                td3.actor_loss_grad(&batch)
            },
        );
    }
}

/// RedQ's critic loss with the target bound over a 2-of-5 subset (all
/// five members regress) and its actor loss on the mean of all members.
#[test]
fn redq_critic_and_actor_loss_gradients() {
    use dac_core::{Redq, RedqConfig};
    let config = RedqConfig {
        common: CommonConfig {
            num_critics: 5,
            ..small(false)
        },
        ..RedqConfig::default()
    }
    .check()
    .unwrap();
    let mut redq = Redq::new(B::new(1), config, OBS, ACT, 14);
    redq.draw_subset();
    let batch = random_batch(15);
    fill_noise(16, &mut redq.core.noise);
    redq.critic_loss_grad(&batch);
    let b = B::new(1);
    let analytic = redq.core.critic.model.grads_to_host(&b);
    let base = redq.core.critic.model.to_host(&b);
    check("RedQ critic loss", &base, &analytic, |p| {
        redq.core.critic.model.load(&b, p);
        redq.critic_loss_grad(&batch).0
    });
    redq.actor_loss_grad(&batch);
    let analytic = redq.core.actor.model.grads_to_host(&b);
    let base = redq.core.actor.model.to_host(&b);
    check("RedQ actor loss", &base, &analytic, |p| {
        redq.core.actor.model.load(&b, p);
        redq.actor_loss_grad(&batch).0
    });
}

#[test]
fn scalar_losses_gradients() {
    // alpha, beta_ub and tau losses as the agents evaluate them, against
    // central differences of the same loss in its log-parameter.
    use dac_core::losses::{kl_weight_loss, optimism_loss, temperature_loss};
    let h = 1e-6;
    for p in [-2.0, -0.1, 0.6] {
        for (signal, target) in [(0.1, 0.5), (1.3, 0.5), (-4.0, -1.0)] {
            let pairs = [
                (
                    temperature_loss(p, signal, target).1,
                    (temperature_loss(p + h, signal, target).0
                        - temperature_loss(p - h, signal, target).0)
                        / (2.0 * h),
                ),
                (
                    optimism_loss(p, signal, target).1,
                    (optimism_loss(p + h, signal, target).0
                        - optimism_loss(p - h, signal, target).0)
                        / (2.0 * h),
                ),
                (
                    kl_weight_loss(p, signal, target).1,
                    (kl_weight_loss(p + h, signal, target).0
                        - kl_weight_loss(p - h, signal, target).0)
                        / (2.0 * h),
                ),
            ];
            for (analytic, fd) in pairs {
                assert!(
                    (analytic - fd).abs() <= 1e-4 * analytic.abs().max(1e-3),
                    "{analytic} vs {fd}"
                );
            }
        }
    }
}

#[test]
fn backend_layout_round_trips() {
    let b = B::new(1);
    let spec = dac_core::MlpSpec {
        ensemble: 2,
        input: 3,
        hidden: vec![4],
        output: 1,
        layer_norm: true,
        residual: false,
        output_bias: true,
    };
    let v: Vec<f64> = (0..spec.num_params()).map(|i| i as f64 * 0.01).collect();
    let p = b.params_from_host(&spec, &v);
    let mut out = vec![0.0; v.len()];
    b.params_to_host(&p, &mut out);
    assert_eq!(v, out);
}
