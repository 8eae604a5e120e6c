//! dac-core's chain rule for BRO against candle's autograd, as
//! tests/candle_autograd.rs checks DAC's: BRO's three losses (the quantile
//! Huber loss against the members' per-quantile mean, pi_c on the quantile
//! mean, pi_o's `-Q_ub + tau KL` through the mean-shift network), written
//! in candle ops over BroNets (tests/common/candle_graph.rs), checked on
//! faer, candle's manual VJP and candle autograd.

mod common;

use common::candle_graph::*;
use dac_core::config::{BroNetShape, CommonConfig};
use dac_core::replay::Batch;
use dac_core::{Agent, Backend, Bro, BroConfig};
use dac_nn::candle::candle_core::{Device, Result, Tensor};
use dac_nn::{Candle, Faer, Vjp};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

const N: usize = 5;

fn config() -> BroConfig {
    let d = BroConfig::default();
    BroConfig {
        common: CommonConfig {
            critic_bronet: Some(BroNetShape {
                width: 8,
                blocks: 2,
            }),
            actor_bronet: Some(BroNetShape {
                width: 7,
                blocks: 1,
            }),
            batch_size: BATCH,
            ..d.common
        },
        quantiles: N,
        optimistic_bronet: BroNetShape {
            width: 6,
            blocks: 1,
        },
        shift_gain: 1.0,
        ..d
    }
}

fn col(v: &[f32]) -> Result<Tensor> {
    Tensor::from_vec(
        v.iter().map(|&x| x as f64).collect::<Vec<_>>(),
        (BATCH, 1),
        &Device::Cpu,
    )
}

/// The quantile Huber loss of member outputs `q` `[B, N]` against `y`.
fn huber(q: &Tensor, y: &Tensor) -> Result<Tensor> {
    let taus: Vec<f64> = (0..N)
        .map(|i| (2 * i + 1) as f64 / (2 * N) as f64)
        .collect();
    let taus = Tensor::from_vec(taus, (1, N, 1), &Device::Cpu)?;
    let d = y.unsqueeze(1)?.broadcast_sub(&q.unsqueeze(2)?)?; // [B, i, j]
    let a = d.abs()?;
    let small = a
        .le(1.0)?
        .to_dtype(dac_nn::candle::candle_core::DType::F64)?;
    let h = ((&small * (d.sqr()? * 0.5)?)? + ((1.0 - &small)? * (a - 0.5)?)?)?;
    let ind = d
        .lt(0.0)?
        .to_dtype(dac_nn::candle::candle_core::DType::F64)?;
    let w = taus.broadcast_sub(&ind)?.abs()?;
    (w * h)?.sum_all()? / (BATCH * N) as f64
}

struct Run {
    critic: (f64, Vec<f64>),
    actor: (f64, Vec<f64>),
    optimistic: (f64, f64, Vec<f64>),
}

/// The chain rule's losses and gradients, each from the same state.
fn chain<B: Backend<Scalar = f64>>(
    a: &mut Bro<B>,
    batch: &Batch,
    noise: &[f64],
    noise_o: &[f64],
) -> Run {
    a.core.noise.copy_from_slice(noise);
    let critic = a.critic_loss_grad(batch).0;
    let gc = a.core.critic.model.grads_to_host(&a.core.backend);
    a.core.noise.copy_from_slice(noise);
    let actor = a.actor_loss_grad(batch).0;
    let ga = a.core.actor.model.grads_to_host(&a.core.backend);
    a.core.noise.copy_from_slice(noise);
    a.optimistic_noise.copy_from_slice(noise_o);
    let (lo, kl) = a.optimistic_loss_grad(batch);
    let go = a.optimistic.model.grads_to_host(&a.core.backend);
    Run {
        critic: (critic, gc),
        actor: (actor, ga),
        optimistic: (lo, kl, go),
    }
}

fn graph<B: Backend<Scalar = f64>>(
    a: &Bro<B>,
    batch: &Batch,
    noise: &[f64],
    noise_o: &[f64],
) -> Result<Run> {
    let be = &a.core.backend;
    let c = a.config().clone();
    let (cs, as_, os) = (&a.core.critic.spec, &a.core.actor.spec, &a.optimistic.spec);
    let mut tv = vec![0.0; cs.num_params()];
    be.params_to_host(&a.core.critic.target, &mut tv);
    let alpha = a.core.alpha();
    let dev = &Device::Cpu;
    let noise = Tensor::from_slice(noise, (BATCH, ACT), dev)?;
    let obs = host(&batch.obs, BATCH, OBS)?;
    let next_obs = host(&batch.next_obs, BATCH, OBS)?;
    // Critic.
    let critic = Net::new(cs, &a.core.critic.model.to_host(be))?;
    let target = Net::new(cs, &tv)?;
    let actor = Net::new(as_, &a.core.actor.model.to_host(be))?;
    let pi = policy(&actor.forward(&next_obs)?[0], &noise, 1.0)?;
    let z = target.forward(&Tensor::cat(&[&next_obs, &pi.action], 1)?)?;
    let zbar = ((&z[0] + &z[1])? * 0.5)?;
    let soft = zbar.broadcast_sub(&(pi.log_prob.unsqueeze(1)? * alpha)?)?;
    let y = col(&batch.reward)?
        .broadcast_add(&(col(&batch.mask)?.broadcast_mul(&soft)? * c.common.discount)?)?
        .detach();
    let action = host(&batch.action, BATCH, ACT)?;
    let q = critic.forward(&Tensor::cat(&[&obs, &action], 1)?)?;
    let loss = (huber(&q[0], &y)? + huber(&q[1], &y)?)?;
    let crit = (scalar(&loss)?, critic.grads(&loss.backward()?)?);
    // pi_c: alpha mean(lp) - mean over members, quantiles and rows.
    let critic = Net::new(cs, &a.core.critic.model.to_host(be))?;
    let actor = Net::new(as_, &a.core.actor.model.to_host(be))?;
    let pi = policy(&actor.forward(&obs)?[0], &noise, 1.0)?;
    let q = critic.forward(&Tensor::cat(&[&obs, &pi.action], 1)?)?;
    let qm = ((&q[0] + &q[1])? * 0.5)?.mean_all()?;
    let loss = ((pi.log_prob.mean_all()? * alpha)? - qm)?;
    let act = (scalar(&loss)?, actor.grads(&loss.backward()?)?);
    // pi_o: -Q_ub + tau KL, the shift on concat(s, mu_c), std 0.75 std_c.
    let critic = Net::new(cs, &a.core.critic.model.to_host(be))?;
    let actor = Net::new(as_, &a.core.actor.model.to_host(be))?;
    let shift_net = Net::new(os, &a.optimistic.model.to_host(be))?;
    let pc = policy(&actor.forward(&obs)?[0], &noise, 1.0)?;
    let (mu, sd) = (pc.mean.detach(), pc.log_std.exp()?.detach());
    let shift = shift_net.forward(&Tensor::cat(&[&obs, &mu], 1)?)?.remove(0);
    let eps = Tensor::from_slice(noise_o, (BATCH, ACT), dev)?;
    let u = ((&mu + &shift)? + ((&sd * &eps)? * c.std_multiplier)?)?;
    let q = critic.forward(&Tensor::cat(&[&obs, &u.tanh()?], 1)?)?;
    let mean = ((&q[0] + &q[1])? * 0.5)?;
    let spread = ((&q[0] - &q[1])?.abs()? * 0.5)?;
    let q_ub = (mean + (spread * a.beta_o())?)?.mean_all()?;
    let kl = (shift.sqr()? / (sd.sqr()? * 2.0)?)?.sum(1)?.mean_all()?;
    let loss = ((&kl * a.tau())? - q_ub)?;
    let opt = (
        scalar(&loss)?,
        scalar(&kl)? / ACT as f64,
        shift_net.grads(&loss.backward()?)?,
    );
    Ok(Run {
        critic: crit,
        actor: act,
        optimistic: opt,
    })
}

fn check_on<B: Backend<Scalar = f64>>(backend: B) {
    let mut a = Bro::new(backend, config().check().unwrap(), OBS, ACT, 21);
    // Train a few steps so the adjusters, alpha and the target move off
    // their initial values, then compare one state.
    for i in 0..3 {
        a.update(&random_batch(40 + i));
    }
    let batch = random_batch(50);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(51);
    let noise = randn(&mut rng, BATCH * ACT, 1.0);
    let noise_o = randn(&mut rng, BATCH * ACT, 1.0);
    let g = graph(&a, &batch, &noise, &noise_o).unwrap();
    let c = chain(&mut a, &batch, &noise, &noise_o);
    close("BRO critic loss", c.critic.0, g.critic.0);
    assert!(
        rel(&c.critic.1, &g.critic.1) < TOL,
        "BRO critic grad {:e}",
        rel(&c.critic.1, &g.critic.1)
    );
    close("BRO pi_c loss", c.actor.0, g.actor.0);
    assert!(
        rel(&c.actor.1, &g.actor.1) < TOL,
        "BRO pi_c grad {:e}",
        rel(&c.actor.1, &g.actor.1)
    );
    close("BRO pi_o loss", c.optimistic.0, g.optimistic.0);
    close("BRO KL / |A|", c.optimistic.1, g.optimistic.1);
    // The graph has the head bias as a variable: its gradient is the
    // one entry the held-at-zero bias does not take.
    let spec = &a.optimistic.spec;
    let bias = spec
        .tensors()
        .into_iter()
        .find(|t| t.name == format!("layer{}.bias", spec.layers() - 1))
        .unwrap();
    let mut graph_grad = g.optimistic.2.clone();
    graph_grad[bias.offset..bias.offset + bias.len()].fill(0.0);
    let r = rel(&c.optimistic.2, &graph_grad);
    assert!(r < TOL, "BRO pi_o grad {r:e}");
}

#[test]
fn bro_chain_rule_on_both_backends() {
    check_on(Faer::<f64>::new(1));
    check_on(Candle::<f64>::cpu());
    check_on(Candle::<f64>::cpu().with_vjp(Vjp::Autograd));
}
