//! dac-core's chain rule for TD3, RedQ and OAC against candle's autograd,
//! as tests/candle_autograd.rs checks DAC's: TD3's critic regression
//! (target-policy smoothing, the bound of the target critics) and its actor
//! loss (both objectives, through the tanh of the deterministic actor),
//! RedQ's (the min over a random pair of target members, the actor on the
//! mean of all members), and OAC's exploration gradient in the pre-tanh
//! mean, each written from scratch in candle ops, on `Faer<f64>`,
//! `Candle<f64>` and candle's autograd VJP.

mod common;

use common::candle_graph::*;
use dac_core::config::CommonConfig;
use dac_core::replay::Batch;
use dac_core::{Backend, Oac, OacConfig, Redq, RedqConfig, Td3, Td3Config, Td3Objective};
use dac_nn::candle::candle_core::{Device, Result, Tensor, Var};
use dac_nn::{Candle, Faer, Vjp};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

// ---------------------------------------------------------------------------
// TD3: the critic regression with target-policy smoothing and the actor's
// two objectives, through a deterministic tanh actor.

/// (critic loss, its gradient, actor loss, its gradient) in candle.
fn td3_losses<B: Backend<Scalar = f64>>(
    td3: &Td3<B>,
    batch: &Batch,
    noise: &[f64],
) -> Result<(f64, Vec<f64>, f64, Vec<f64>)> {
    let be = &td3.backend;
    let host_params = |p: &B::Params| {
        let mut v = vec![0.0; be.spec(p).num_params()];
        be.params_to_host(p, &mut v);
        v
    };
    let c = td3.config();
    let (cspec, aspec) = (&td3.critic.spec, &td3.actor.spec);
    let critic = Net::new(cspec, &host_params(&td3.critic.model.params))?;
    let target = Net::new(cspec, &host_params(&td3.critic.target))?;
    let actor = Net::new(aspec, &host_params(&td3.actor.model.params))?;
    let actor_t = Net::new(aspec, &host_params(&td3.actor.target))?;
    let (sd, clip) = (c.target_noise_std, c.target_noise_clip);
    let eps: Vec<f64> = noise.iter().map(|n| (sd * n).clamp(-clip, clip)).collect();
    let eps = Tensor::from_vec(eps, (BATCH, ACT), &Device::Cpu)?;
    let next_obs = host(&batch.next_obs, BATCH, OBS)?;
    let a_next = (actor_t.forward(&next_obs)?[0].tanh()? + eps)?.clamp(-1.0, 1.0)?;
    let q_next = target.forward(&Tensor::cat(&[&next_obs, &a_next], 1)?)?;
    let (_, mean, std) = ensemble(&q_next)?;
    let bound = (mean + (std * td3.beta)?)?;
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
    let y = (reward + ((mask * bound)? * c.common.discount)?)?.detach();
    let obs = host(&batch.obs, BATCH, OBS)?;
    let action = host(&batch.action, BATCH, ACT)?;
    let (q, _, _) = ensemble(&critic.forward(&Tensor::cat(&[&obs, &action], 1)?)?)?;
    let closs = (q.broadcast_sub(&y.unsqueeze(1)?)?.sqr()?.sum_all()? / BATCH as f64)?;
    let cgrad = critic.grads(&closs.backward()?)?;
    // The actor's loss with the critic fixed.
    let fixed = Net::new(cspec, &host_params(&td3.critic.model.params))?;
    let a = actor.forward(&obs)?[0].tanh()?;
    let (q, mean, std) = ensemble(&fixed.forward(&Tensor::cat(&[&obs, &a], 1)?)?)?;
    let value = match c.objective {
        Td3Objective::FirstCritic => q.narrow(1, 0, 1)?.mean_all()?,
        Td3Objective::Bound => (mean + (std * td3.beta)?)?.mean_all()?,
    };
    let aloss = value.neg()?;
    let agrad = actor.grads(&aloss.backward()?)?;
    Ok((scalar(&closs)?, cgrad, scalar(&aloss)?, agrad))
}

fn td3_check<B: Backend<Scalar = f64>>(make: impl Fn() -> B, seed: u64) {
    for objective in [Td3Objective::FirstCritic, Td3Objective::Bound] {
        let config = Td3Config {
            common: small(false),
            objective,
            ..Td3Config::default()
        }
        .check()
        .unwrap();
        let mut td3 = Td3::new(make(), config, OBS, ACT, seed);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 100);
        {
            // Targets off the online networks, so a mix-up would show.
            let be = &td3.backend;
            let moved = |v: Vec<f64>, rng: &mut Xoshiro256PlusPlus| {
                let n = randn(rng, v.len(), 0.05);
                v.iter().zip(n).map(|(a, b)| a + b).collect::<Vec<_>>()
            };
            let t = moved(td3.critic.model.to_host(be), &mut rng);
            td3.critic.target = be.params_from_host(&td3.critic.spec, &t);
            let t = moved(td3.actor.model.to_host(be), &mut rng);
            td3.actor.target = be.params_from_host(&td3.actor.spec, &t);
        }
        td3.beta = -0.6;
        let batch = random_batch(seed + 1);
        let noise = randn(&mut rng, BATCH * ACT, 1.0);
        td3.noise.copy_from_slice(&noise);
        let (closs, _, _) = td3.critic_loss_grad(&batch);
        let cchain = td3.critic.model.grads_to_host(&td3.backend);
        let aloss = td3.actor_loss_grad(&batch);
        let achain = td3.actor.model.grads_to_host(&td3.backend);
        let (g_closs, cgraph, g_aloss, agraph) = td3_losses(&td3, &batch, &noise).unwrap();
        let tag = format!("{}, {objective:?}", td3.backend.name());
        close(&format!("TD3 critic loss ({tag})"), closs, g_closs);
        close(&format!("TD3 actor loss ({tag})"), aloss, g_aloss);
        for (what, chain, graph) in [("critic", &cchain, &cgraph), ("actor", &achain, &agraph)] {
            let e = rel(chain, graph);
            eprintln!("TD3 {what} loss ({tag}): gradient rel. error {e:.2e}");
            assert!(e < TOL, "TD3 {what} loss ({tag}): {e:.2e}");
        }
    }
}

#[test]
fn td3_chain_rule_on_both_backends() {
    td3_check(|| Faer::<f64>::new(1), 21);
    td3_check(Candle::<f64>::cpu, 23);
    td3_check(|| Candle::<f64>::cpu().with_vjp(Vjp::Autograd), 25);
}

// ---------------------------------------------------------------------------
// RedQ: the min over a random pair of the target ensemble, every member
// regressing to it, and the actor on the mean of all members.

// Long because its critic and actor checks share one drawn subset and the state copied before.
fn redq_check<B: Backend<Scalar = f64>>(backend: B, seed: u64) {
    let config = RedqConfig {
        common: CommonConfig {
            num_critics: 6,
            ..small(false)
        },
        ..RedqConfig::default()
    }
    .check()
    .unwrap();
    let mut redq = Redq::new(backend, config, OBS, ACT, seed);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 100);
    {
        let c = &mut redq.core;
        let be = &c.backend;
        let t: Vec<f64> = c
            .critic
            .model
            .to_host(be)
            .iter()
            .zip(randn(&mut rng, c.critic.spec.num_params(), 0.05))
            .map(|(a, b)| a + b)
            .collect();
        c.critic.target = be.params_from_host(&c.critic.spec, &t);
        c.log_alpha.value = 0.3f64.ln();
    }
    redq.draw_subset();
    let subset = redq.subset().to_vec();
    let batch = random_batch(seed + 1);
    let c = &redq.core;
    let be = &c.backend;
    let mut target = vec![0.0; c.critic.spec.num_params()];
    be.params_to_host(&c.critic.target, &mut target);
    let (critic0, actor0) = (c.critic.model.to_host(be), c.actor.model.to_host(be));
    let (cspec, aspec) = (c.critic.spec.clone(), c.actor.spec.clone());
    let (alpha, gamma) = (c.log_alpha.value.exp(), c.config.discount);
    let tag = redq.core.backend.name();

    // Critic: y from the min over the subset's target members.
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    redq.core.noise.copy_from_slice(&noise);
    let (loss, _, _) = redq.critic_loss_grad(&batch);
    let chain = redq.core.critic.model.grads_to_host(&redq.core.backend);
    let graph = (|| -> Result<(f64, Vec<f64>)> {
        let critic = Net::new(&cspec, &critic0)?;
        let target = Net::new(&cspec, &target)?;
        let actor = Net::new(&aspec, &actor0)?;
        let noise = Tensor::from_slice(&noise, (BATCH, ACT), &Device::Cpu)?;
        let next_obs = host(&batch.next_obs, BATCH, OBS)?;
        let pi = policy(&actor.forward(&next_obs)?[0], &noise, 1.0)?;
        let q_next = target.forward(&Tensor::cat(&[&next_obs, &pi.action], 1)?)?;
        let pair: Vec<Tensor> = subset.iter().map(|&i| q_next[i].clone()).collect();
        let min = Tensor::cat(&pair, 1)?.min(1)?;
        let soft = (min - (pi.log_prob * alpha)?)?;
        let reward = host(&batch.reward, BATCH, 1)?.squeeze(1)?;
        let mask = host(&batch.mask, BATCH, 1)?.squeeze(1)?;
        let y = (reward + ((mask * soft)? * gamma)?)?.detach();
        let obs = host(&batch.obs, BATCH, OBS)?;
        let action = host(&batch.action, BATCH, ACT)?;
        let (q, _, _) = ensemble(&critic.forward(&Tensor::cat(&[&obs, &action], 1)?)?)?;
        let loss = (q.broadcast_sub(&y.unsqueeze(1)?)?.sqr()?.sum_all()? / BATCH as f64)?;
        let store = loss.backward()?;
        Ok((scalar(&loss)?, critic.grads(&store)?))
    })()
    .unwrap();
    close(&format!("RedQ critic loss ({tag})"), loss, graph.0);
    let e = rel(&chain, &graph.1);
    eprintln!("RedQ critic loss ({tag}, subset {subset:?}): gradient rel. error {e:.2e}");
    assert!(e < TOL, "RedQ critic loss ({tag}): {e:.2e}");

    // Actor: the mean of all members.
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    redq.core.noise.copy_from_slice(&noise);
    let (loss, _) = redq.actor_loss_grad(&batch);
    let chain = redq.core.actor.model.grads_to_host(&redq.core.backend);
    let graph = (|| -> Result<(f64, Vec<f64>)> {
        let critic = Net::new(&cspec, &critic0)?;
        let actor = Net::new(&aspec, &actor0)?;
        let noise = Tensor::from_slice(&noise, (BATCH, ACT), &Device::Cpu)?;
        let obs = host(&batch.obs, BATCH, OBS)?;
        let pi = policy(&actor.forward(&obs)?[0], &noise, 1.0)?;
        let q = Tensor::cat(&critic.forward(&Tensor::cat(&[&obs, &pi.action], 1)?)?, 1)?;
        let loss = ((pi.log_prob.mean_all()? * alpha)? - q.mean_all()?)?;
        let store = loss.backward()?;
        Ok((scalar(&loss)?, actor.grads(&store)?))
    })()
    .unwrap();
    close(&format!("RedQ actor loss ({tag})"), loss, graph.0);
    let e = rel(&chain, &graph.1);
    eprintln!("RedQ actor loss ({tag}): gradient rel. error {e:.2e}");
    assert!(e < TOL, "RedQ actor loss ({tag}): {e:.2e}");
}

#[test]
fn redq_chain_rule_on_both_backends() {
    redq_check(Faer::<f64>::new(1), 31);
    redq_check(Candle::<f64>::cpu(), 33);
    redq_check(Candle::<f64>::cpu().with_vjp(Vjp::Autograd), 35);
}

// ---------------------------------------------------------------------------
// OAC: the gradient of the upper bound Q_mu + beta_UB Q_sigma of the online
// critics at tanh(mu), with respect to the pre-tanh mean mu.

fn oac_check<B: Backend<Scalar = f64>>(backend: B, seed: u64) {
    let config = OacConfig {
        common: small(false),
        ..OacConfig::default()
    };
    let beta = config.optimism;
    let mut oac = Oac::new(backend, config.check().unwrap(), OBS, ACT, seed);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed + 100);
    let obs: Vec<f32> = randn(&mut rng, OBS, 1.0)
        .iter()
        .map(|&x| x as f32)
        .collect();
    let mu = randn(&mut rng, ACT, 0.7);
    let q_ub = oac.upper_bound_grad(&obs, &mu);
    let chain = oac.grad.clone();
    let c = &oac.sac.core;
    let critic = c.critic.model.to_host(&c.backend);
    let graph = (|| -> Result<(f64, Vec<f64>)> {
        let net = Net::new(&c.critic.spec, &critic)?;
        let m = Var::from_slice(&mu, (1, ACT), &Device::Cpu)?;
        let x = Tensor::cat(&[&host(&obs, 1, OBS)?, &m.as_tensor().tanh()?], 1)?;
        let (_, mean, std) = ensemble(&net.forward(&x)?)?;
        let bound = (mean + (std * beta)?)?.sum_all()?;
        let store = bound.backward()?;
        let g = store
            .get(&m)
            .expect("gradient")
            .flatten_all()?
            .to_vec1::<f64>()?;
        Ok((scalar(&bound)?, g))
    })()
    .unwrap();
    let tag = c.backend.name();
    close(&format!("OAC upper bound ({tag})"), q_ub, graph.0);
    let e = rel(&chain, &graph.1);
    eprintln!("OAC exploration gradient ({tag}): rel. error {e:.2e}");
    assert!(e < TOL, "OAC exploration gradient ({tag}): {e:.2e}");
}

#[test]
fn oac_exploration_gradient_on_both_backends() {
    oac_check(Faer::<f64>::new(1), 41);
    oac_check(Candle::<f64>::cpu(), 43);
    oac_check(Candle::<f64>::cpu().with_vjp(Vjp::Autograd), 45);
}
