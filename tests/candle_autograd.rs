//! An independent check of dac-core's hand-written chain rule.
//!
//! Every DAC loss is written here from scratch in candle ops, end to end:
//! the MLPs (member by member, LayerNorm with biased variance and eps 1e-6),
//! the Tanh-Normal head (`log_std = -10 + 6 (1 + tanh(raw))`, the density
//! `log N(u; mean, t std)` minus the stable log-det
//! `2 (log 2 - u - softplus(-2u))`), the ensemble mean and population std,
//! the TD target, the critic loss, the conservative actor loss, the
//! optimistic actor loss with eq. 8's KL, and the three scalar losses in
//! their log-parameter form. candle's autograd differentiates them with
//! respect to the parameters; the gradients must equal what dac-core's
//! chain rule produces (`SoftCore::critic_loss_grad`,
//! `SoftCore::actor_loss_grad`, `Dac::optimistic_loss_grad`, then
//! `grads_to_host`), on both `Faer<f64>` and `Candle<f64>`, to
//! `max |a - b| / max |a| < 1e-8` (observed ~1e-15: both are exact
//! derivatives of the same f64 function, differing only in the order of
//! floating-point operations). The loss values and the entropy and KL
//! estimates must agree too.
//!
//! The agents' noise buffer (`core.noise`) is set explicitly and the same
//! noise enters the candle graph.
//!
//! TD3, RedQ and OAC are checked the same way in
//! tests/candle_autograd_baselines.rs, BRO in tests/candle_autograd_bro.rs;
//! the pieces all three write their losses with are in
//! tests/common/candle_graph.rs.

mod common;

use common::candle_graph::*;
use dac_core::losses::{OPTIMISM_FLOOR, kl_weight_loss, optimism_loss, temperature_loss};
use dac_core::replay::Batch;
use dac_core::{Backend, CopySchedule, Dac, DacConfig, MlpSpec};
use dac_nn::candle::candle_core::{Device, Result, Tensor, Var};
use dac_nn::{Candle, Faer, Vjp};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

// ---------------------------------------------------------------------------
// DAC's losses in candle ops.

/// Everything the losses read, taken from an agent.
struct Inputs {
    critic: Vec<f64>,
    target: Vec<f64>,
    actor: Vec<f64>,
    optimistic: Vec<f64>,
    critic_spec: MlpSpec,
    actor_spec: MlpSpec,
    log_alpha: f64,
    log_shifted_beta: f64,
    log_tau: f64,
    config: DacConfig,
    target_entropy: f64,
}

fn inputs<B: Backend<Scalar = f64>>(dac: &Dac<B>) -> Inputs {
    let c = &dac.core;
    let be = &c.backend;
    let mut target = vec![0.0; c.critic.spec.num_params()];
    be.params_to_host(&c.critic.target, &mut target);
    Inputs {
        critic: c.critic.model.to_host(be),
        target,
        actor: c.actor.model.to_host(be),
        optimistic: dac.optimistic.model.to_host(be),
        critic_spec: c.critic.spec.clone(),
        actor_spec: c.actor.spec.clone(),
        log_alpha: c.log_alpha.value,
        log_shifted_beta: dac.adjusters.optimism.value,
        log_tau: dac.adjusters.kl_weight.value,
        config: dac.config().clone(),
        target_entropy: c.target_entropy,
    }
}

/// Eq. 1 in candle: (loss, d loss / d critic).
fn critic_loss(inp: &Inputs, batch: &Batch, noise: &[f64]) -> Result<(f64, Vec<f64>)> {
    let c = &inp.config.common;
    let critic = Net::new(&inp.critic_spec, &inp.critic)?;
    let target = Net::new(&inp.critic_spec, &inp.target)?;
    let actor = Net::new(&inp.actor_spec, &inp.actor)?;
    let noise = Tensor::from_slice(noise, (BATCH, ACT), &Device::Cpu)?;
    let next_obs = host(&batch.next_obs, BATCH, OBS)?;
    let pi = policy(&actor.forward(&next_obs)?[0], &noise, 1.0)?;
    let q_next = target.forward(&Tensor::cat(&[&next_obs, &pi.action], 1)?)?;
    let (_, mean, std) = ensemble(&q_next)?;
    let q_lb = (mean + (std * c.pessimism)?)?;
    let soft = (q_lb - (pi.log_prob * inp.log_alpha.exp())?)?;
    let reward = Tensor::from_vec(
        batch.reward.iter().map(|&x| x as f64).collect::<Vec<_>>(),
        BATCH,
        &Device::Cpu,
    )?;
    let mask = Tensor::from_vec(
        batch.mask.iter().map(|&x| x as f64).collect::<Vec<_>>(),
        BATCH,
        &Device::Cpu,
    )?;
    // The target is a constant of the loss.
    let y = (reward + ((mask * soft)? * c.discount)?)?.detach();
    let obs = host(&batch.obs, BATCH, OBS)?;
    let action = host(&batch.action, BATCH, ACT)?;
    let (q, _, _) = ensemble(&critic.forward(&Tensor::cat(&[&obs, &action], 1)?)?)?;
    let loss = (q.broadcast_sub(&y.unsqueeze(1)?)?.sqr()?.sum_all()? / BATCH as f64)?;
    let store = loss.backward()?;
    Ok((scalar(&loss)?, critic.grads(&store)?))
}

/// Eq. 2 in candle: (loss, entropy estimate, d loss / d actor).
fn actor_loss(inp: &Inputs, batch: &Batch, noise: &[f64]) -> Result<(f64, f64, Vec<f64>)> {
    let critic = Net::new(&inp.critic_spec, &inp.critic)?;
    let actor = Net::new(&inp.actor_spec, &inp.actor)?;
    let noise = Tensor::from_slice(noise, (BATCH, ACT), &Device::Cpu)?;
    let obs = host(&batch.obs, BATCH, OBS)?;
    let pi = policy(&actor.forward(&obs)?[0], &noise, 1.0)?;
    let (_, mean, std) = ensemble(&critic.forward(&Tensor::cat(&[&obs, &pi.action], 1)?)?)?;
    let bound = (mean + (std * inp.config.common.pessimism)?)?.mean_all()?;
    let mean_log_prob = pi.log_prob.mean_all()?;
    let loss = ((&mean_log_prob * inp.log_alpha.exp())? - bound)?;
    let store = loss.backward()?;
    Ok((
        scalar(&loss)?,
        -scalar(&mean_log_prob)?,
        actor.grads(&store)?,
    ))
}

/// Eq. 7 in candle: (loss, KL / |A|, d loss / d optimistic actor).
fn optimistic_loss(inp: &Inputs, batch: &Batch, noise: &[f64]) -> Result<(f64, f64, Vec<f64>)> {
    let critic = Net::new(&inp.critic_spec, &inp.critic)?;
    let actor = Net::new(&inp.actor_spec, &inp.actor)?;
    let optimistic = Net::new(&inp.actor_spec, &inp.optimistic)?;
    let noise = Tensor::from_slice(noise, (BATCH, ACT), &Device::Cpu)?;
    let obs = host(&batch.obs, BATCH, OBS)?;
    let weight = inp.log_tau.exp().min(inp.config.kl_weight_cap);
    let beta_ub = inp.log_shifted_beta.exp() - 1.0;
    let pc = policy(&actor.forward(&obs)?[0], &noise, 1.0)?;
    let po = policy(
        &optimistic.forward(&obs)?[0],
        &noise,
        inp.config.std_multiplier,
    )?;
    let (_, mean, std) = ensemble(&critic.forward(&Tensor::cat(&[&obs, &po.action], 1)?)?)?;
    let upper = (mean + (std * beta_ub)?)?.mean_all()?;
    // Eq. 8, KL(N_o || N_c) on the unscaled stds, pi_c held fixed.
    let (mc, lc) = (pc.mean.detach(), pc.log_std.detach());
    let (mo, lo) = (&po.mean, &po.log_std);
    let ratio = ((lo - &lc)? * 2.0)?.exp()?;
    let dm2 = (mo - &mc)?.sqr()?;
    let inv_var_c = (&lc * -2.0)?.exp()?;
    let term =
        (((&lc - lo)? + (ratio * 0.5)?)? + ((dm2 * inv_var_c)? * 0.5)?)?.affine(1.0, -0.5)?;
    let kl = (term.sum_all()? / BATCH as f64)?;
    let loss = ((&kl * weight)? - upper)?;
    let store = loss.backward()?;
    Ok((
        scalar(&loss)?,
        scalar(&kl)? / ACT as f64,
        optimistic.grads(&store)?,
    ))
}

/// The scalar losses of eqs. 3, 9 and 10 in their log-parameter form, in
/// candle: gradients with respect to log(alpha), log(beta_ub + 1), log(tau).
fn scalar_grads(inp: &Inputs, entropy: f64, kl_per_dim: f64) -> Result<[f64; 3]> {
    let dev = &Device::Cpu;
    let (pa, pb, pt) = (
        Var::new(inp.log_alpha, dev)?,
        Var::new(inp.log_shifted_beta, dev)?,
        Var::new(inp.log_tau, dev)?,
    );
    let target_kl = inp.config.target_kl;
    let alpha = (pa.exp()? * (entropy - inp.target_entropy))?;
    let shifted = pb.exp()?;
    let mut beta = (&shifted * (kl_per_dim - target_kl))?;
    if inp.log_shifted_beta.exp() - 1.0 < OPTIMISM_FLOOR {
        beta = (beta - &shifted)?;
    }
    let tau = (pt.exp()? * -(kl_per_dim - target_kl))?;
    let total = ((alpha + beta)? + tau)?;
    let store = total.backward()?;
    let g = |v: &Var| -> Result<f64> { scalar(store.get(v).expect("gradient")) };
    Ok([g(&pa)?, g(&pb)?, g(&pt)?])
}

// ---------------------------------------------------------------------------
// The comparison.

/// DAC on `backend` with pi_o moved off pi_c, the target off the critic,
/// and alpha, beta_ub and tau set; with the generator the checks draw
/// their noise from.
fn perturbed<B: Backend<Scalar = f64>>(
    backend: B,
    layer_norm: bool,
    seed: u64,
) -> (Dac<B>, Xoshiro256PlusPlus) {
    let config = DacConfig {
        common: small(layer_norm),
        copy_schedule: CopySchedule::Never,
        ..DacConfig::default()
    }
    .check()
    .unwrap();
    let mut dac = Dac::new(backend, config, OBS, ACT, seed);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 100);
    {
        let be = &dac.core.backend;
        let o: Vec<f64> = dac
            .optimistic
            .model
            .to_host(be)
            .iter()
            .zip(randn(&mut rng, dac.optimistic.spec.num_params(), 0.05))
            .map(|(a, b)| a + b)
            .collect();
        dac.optimistic.model.load(be, &o);
        let t: Vec<f64> = dac
            .core
            .critic
            .model
            .to_host(be)
            .iter()
            .zip(randn(&mut rng, dac.core.critic.spec.num_params(), 0.05))
            .map(|(a, b)| a + b)
            .collect();
        dac.core.critic.target = be.params_from_host(&dac.core.critic.spec, &t);
    }
    dac.core.log_alpha.value = 0.3f64.ln();
    dac.adjusters.optimism.value = 1.7f64.ln(); // beta_ub = 0.7
    dac.adjusters.kl_weight.value = 2.5f64.ln(); // tau = 2.5
    (dac, rng)
}

/// Builds DAC on `backend` (`perturbed`), sets the noise, and checks every
/// loss and gradient.
fn check<B: Backend<Scalar = f64>>(backend: B, layer_norm: bool, seed: u64) {
    let name = backend.name();
    let (mut dac, mut rng) = perturbed(backend, layer_norm, seed);
    let batch = random_batch(seed + 1);
    let inp = inputs(&dac);
    let tag = format!("{name}, layer_norm={layer_norm}");

    // Eq. 1.
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    dac.core.noise.copy_from_slice(&noise);
    let (loss, _, _) = dac.core.critic_loss_grad(&batch);
    let chain = dac.core.critic.model.grads_to_host(&dac.core.backend);
    let (g_loss, graph) = critic_loss(&inp, &batch, &noise).unwrap();
    close(&format!("critic loss ({tag})"), loss, g_loss);
    let e = rel(&chain, &graph);
    eprintln!("critic TD loss ({tag}): gradient rel. error {e:.2e}");
    assert!(e < TOL, "critic TD loss ({tag}): {e:.2e}");

    // Eq. 2.
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    dac.core.noise.copy_from_slice(&noise);
    let (loss, entropy) = dac.core.actor_loss_grad(&batch);
    let chain = dac.core.actor.model.grads_to_host(&dac.core.backend);
    let (g_loss, g_entropy, graph) = actor_loss(&inp, &batch, &noise).unwrap();
    close(&format!("actor loss ({tag})"), loss, g_loss);
    close(&format!("entropy ({tag})"), entropy, g_entropy);
    let e = rel(&chain, &graph);
    eprintln!("conservative actor loss ({tag}): gradient rel. error {e:.2e}");
    assert!(e < TOL, "conservative actor loss ({tag}): {e:.2e}");

    // Eq. 7.
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    dac.core.noise.copy_from_slice(&noise);
    let (loss, kl) = dac.optimistic_loss_grad(&batch);
    assert!(kl > 1e-4, "the KL term must be active, got {kl}");
    let chain = dac.optimistic.model.grads_to_host(&dac.core.backend);
    let (g_loss, g_kl, graph) = optimistic_loss(&inp, &batch, &noise).unwrap();
    close(&format!("optimistic loss ({tag})"), loss, g_loss);
    close(&format!("KL per dim ({tag})"), kl, g_kl);
    let e = rel(&chain, &graph);
    eprintln!("optimistic actor loss ({tag}): gradient rel. error {e:.2e}");
    assert!(e < TOL, "optimistic actor loss ({tag}): {e:.2e}");

    // Eqs. 3, 9, 10, from the entropy and KL dac-core measured.
    let chain = [
        temperature_loss(inp.log_alpha, entropy, inp.target_entropy).1,
        optimism_loss(inp.log_shifted_beta, kl, inp.config.target_kl).1,
        kl_weight_loss(inp.log_tau, kl, inp.config.target_kl).1,
    ];
    let graph = scalar_grads(&inp, g_entropy, g_kl).unwrap();
    for (what, a, b) in [
        ("alpha", chain[0], graph[0]),
        ("beta_ub", chain[1], graph[1]),
        ("tau", chain[2], graph[2]),
    ] {
        close(&format!("{what} loss gradient ({tag})"), a, b);
    }
}

#[test]
fn chain_rule_on_faer() {
    for ln in [true, false] {
        check(Faer::<f64>::new(1), ln, 3);
    }
}

#[test]
fn chain_rule_on_candle() {
    for ln in [true, false] {
        check(Candle::<f64>::cpu(), ln, 5);
        check(Candle::<f64>::cpu().with_vjp(Vjp::Autograd), ln, 7);
    }
}

/// Below the optimism floor the barrier term enters eq. 9's gradient.
#[test]
fn optimism_barrier_gradient() {
    let config = DacConfig {
        common: small(true),
        ..DacConfig::default()
    };
    let inp = Inputs {
        critic: vec![],
        target: vec![],
        actor: vec![],
        optimistic: vec![],
        critic_spec: MlpSpec {
            ensemble: 1,
            input: 1,
            hidden: vec![],
            output: 1,
            layer_norm: false,
            residual: false,
            output_bias: true,
        },
        actor_spec: MlpSpec {
            ensemble: 1,
            input: 1,
            hidden: vec![],
            output: 1,
            layer_norm: false,
            residual: false,
            output_bias: true,
        },
        log_alpha: 0.0,
        log_shifted_beta: (1e-4f64).ln(), // beta_ub = -0.9999
        log_tau: 0.0,
        target_entropy: -2.0,
        config,
    };
    let g = scalar_grads(&inp, 1.0, 0.9).unwrap();
    close(
        "beta_ub barrier",
        optimism_loss(inp.log_shifted_beta, 0.9, inp.config.target_kl).1,
        g[1],
    );
}

/// The comparison itself must see a wrong gradient: a 1e-6 relative
/// change of one entry is caught.
#[test]
fn comparison_rejects_a_perturbed_gradient() {
    let a = [0.3, -1.2, 2.0];
    let mut b = a;
    b[1] *= 1.0 + 1e-6;
    assert!(rel(&a, &b) > TOL);
    assert!(rel(&a, &a) == 0.0);
}
