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
//! TD3's critic regression (target-policy smoothing, the bound of the
//! target critics) and its actor loss (both objectives, through the tanh of
//! the deterministic actor) are checked the same way, and so are RedQ's
//! (the min over a random pair of target members, the actor on the mean of
//! all members), and OAC's exploration gradient in the pre-tanh mean.
//!
//! BRO's three losses (the quantile Huber loss against the members'
//! per-quantile mean, pi_c on the quantile mean, pi_o's `-Q_ub + tau KL`
//! through the mean-shift network) are written the same way over BroNets
//! (module `bro`), checked on faer, candle's manual VJP and candle autograd.

use dac_core::config::CommonConfig;
use dac_core::losses::{OPTIMISM_FLOOR, kl_weight_loss, optimism_loss, temperature_loss};
use dac_core::replay::Batch;
use dac_core::{Backend, Dac, MlpSpec, Oac, OacConfig, Redq, RedqConfig, Td3};
use dac_core::{CopySchedule, DacConfig, Td3Config, Td3Objective};
use dac_nn::candle::candle_core::{Device, Result, Tensor, Var};
use dac_nn::{Candle, Faer, Vjp};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

const OBS: usize = 4;
const ACT: usize = 2;
const BATCH: usize = 6;
const TOL: f64 = 1e-8;

fn small(layer_norm: bool) -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![8, 7],
        critic_hidden: vec![9, 8],
        critic_layer_norm: layer_norm,
        num_critics: 3,
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

mod common;

fn random_batch(seed: u64) -> Batch {
    common::random_batch(seed, BATCH, OBS, ACT)
}

fn randn(rng: &mut Xoshiro256PlusPlus, n: usize, scale: f64) -> Vec<f64> {
    (0..n)
        .map(|_| scale * rng.sample::<f64, _>(StandardNormal))
        .collect()
}

// ---------------------------------------------------------------------------
// The losses in candle ops.

/// An MLP's canonical tensors as candle variables.
struct Net {
    spec: MlpSpec,
    vars: Vec<Var>,
}

impl Net {
    fn new(spec: &MlpSpec, values: &[f64]) -> Result<Self> {
        let vars = spec
            .tensors()
            .iter()
            .map(|t| {
                Var::from_slice(
                    &values[t.offset..t.offset + t.len()],
                    t.shape.as_slice(),
                    &Device::Cpu,
                )
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            spec: spec.clone(),
            vars,
        })
    }

    fn var(&self, name: &str) -> &Var {
        let i = self
            .spec
            .tensors()
            .iter()
            .position(|t| t.name == name)
            .expect("tensor");
        &self.vars[i]
    }

    /// Member outputs `[batch, output]`, one member at a time. A BroNet's
    /// block end adds the residual stream (hidden layer `l - 2`) instead of
    /// a ReLU.
    fn forward(&self, x: &Tensor) -> Result<Vec<Tensor>> {
        let layers = self.spec.layers();
        (0..self.spec.ensemble)
            .map(|e| {
                let mut h = x.clone();
                let mut outs: Vec<Tensor> = Vec::new();
                for l in 0..layers {
                    let w = self.var(&format!("layer{l}.weight")).get(e)?;
                    let b = self.var(&format!("layer{l}.bias")).get(e)?;
                    let z = h.matmul(&w)?.broadcast_add(&b)?;
                    if l + 1 == layers {
                        return Ok(z);
                    }
                    let z = if self.spec.layer_norm {
                        let g = self.var(&format!("layer{l}.ln_scale")).get(e)?;
                        let s = self.var(&format!("layer{l}.ln_shift")).get(e)?;
                        let mean = z.mean_keepdim(1)?;
                        let c = z.broadcast_sub(&mean)?;
                        let var = c.sqr()?.mean_keepdim(1)?;
                        let norm = c.broadcast_div(&(var + 1e-6)?.sqrt()?)?;
                        norm.broadcast_mul(&g)?.broadcast_add(&s)?
                    } else {
                        z
                    };
                    h = if self.spec.is_block_end(l) {
                        (z + &outs[l - 2])?
                    } else {
                        z.relu()?
                    };
                    outs.push(h.clone());
                }
                unreachable!()
            })
            .collect()
    }

    /// The gradient in canonical layout (zeros where it does not reach).
    fn grads(&self, store: &dac_nn::candle::candle_core::backprop::GradStore) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.spec.num_params());
        for v in &self.vars {
            match store.get(v) {
                Some(g) => out.extend(g.flatten_all()?.to_vec1::<f64>()?),
                None => out.extend(std::iter::repeat_n(0.0, v.elem_count())),
            }
        }
        Ok(out)
    }
}

/// A Tanh-Normal sample and its log-density.
struct Policy {
    mean: Tensor,
    log_std: Tensor,
    action: Tensor,
    log_prob: Tensor,
}

fn softplus(x: &Tensor) -> Result<Tensor> {
    // max(x, 0) + log(1 + exp(-|x|))
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

fn policy(head: &Tensor, noise: &Tensor, temperature: f64) -> Result<Policy> {
    let mean = head.narrow(1, 0, ACT)?;
    let raw = head.narrow(1, ACT, ACT)?;
    let log_std = ((raw.tanh()? + 1.0)? * 6.0)?.affine(1.0, -10.0)?;
    let std = log_std.exp()?;
    let u = (&mean + ((&std * noise)? * temperature)?)?;
    let action = u.tanh()?;
    // log N(u; mean, t std) with z = (u - mean) / (t std).
    let z = (&u - &mean)?.div(&(&std * temperature)?)?;
    let log_normal = ((z.sqr()? * -0.5)? - &log_std)?.affine(
        1.0,
        -temperature.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln(),
    )?;
    let log_det =
        ((&u + softplus(&(&u * -2.0)?)?)? * -2.0)?.affine(1.0, 2.0 * std::f64::consts::LN_2)?;
    let log_prob = (log_normal - log_det)?.sum(1)?;
    Ok(Policy {
        mean,
        log_std,
        action,
        log_prob,
    })
}

/// Per row: ensemble mean and population std of member outputs `[batch, 1]`.
fn ensemble(q: &[Tensor]) -> Result<(Tensor, Tensor, Tensor)> {
    let q = Tensor::cat(q, 1)?; // [batch, k]
    let mean = q.mean_keepdim(1)?;
    let std = q.broadcast_sub(&mean)?.sqr()?.mean_keepdim(1)?.sqrt()?;
    Ok((q, mean.squeeze(1)?, std.squeeze(1)?))
}

fn host(v: &[f32], rows: usize, cols: usize) -> Result<Tensor> {
    let v: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    Tensor::from_vec(v, (rows, cols), &Device::Cpu)
}

fn scalar(t: &Tensor) -> Result<f64> {
    t.to_scalar::<f64>()
}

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

fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(scale > 1e-8, "gradient is identically zero");
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn close(what: &str, chain: f64, graph: f64) {
    let e = (chain - graph).abs() / chain.abs().max(1e-12);
    assert!(e < TOL, "{what}: {chain} vs {graph} ({e:.2e})");
}

/// Builds DAC on `backend`, moves pi_o off pi_c and the target off the
/// critic, sets the noise, and checks every loss and gradient.
fn check<B: Backend<Scalar = f64>>(backend: B, layer_norm: bool, seed: u64) {
    let name = backend.name();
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

// ---------------------------------------------------------------------------
// BRO: the quantile critic's loss, pi_c's and pi_o's losses in candle ops
// (docs/references.md, BRO §2), through BroNets written above, against
// `Bro::{critic,actor,optimistic}_loss_grad` on both backends.

mod bro {
    use super::*;
    use dac_core::BroConfig;
    use dac_core::config::BroNetShape;
    use dac_core::{Agent, Bro};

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
}
