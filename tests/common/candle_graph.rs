//! What every candle_autograd test writes its losses with (the root
//! crate's tests/candle_autograd*.rs): the small sizes, the seeded batch and
//! noise, the MLPs and the Tanh-Normal head in candle ops, the ensemble's
//! mean and population std, and the comparison of two gradients.
// Each test file uses a part of these.
#![allow(dead_code)]

use dac_core::MlpSpec;
use dac_core::config::CommonConfig;
use dac_core::replay::Batch;
use dac_nn::candle::candle_core::{Device, Result, Tensor, Var};
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

pub const OBS: usize = 4;
pub const ACT: usize = 2;
pub const BATCH: usize = 6;
pub const TOL: f64 = 1e-8;

pub fn small(layer_norm: bool) -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![8, 7],
        critic_hidden: vec![9, 8],
        critic_layer_norm: layer_norm,
        num_critics: 3,
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

pub fn random_batch(seed: u64) -> Batch {
    super::random_batch(seed, BATCH, OBS, ACT)
}

pub fn randn(rng: &mut Xoshiro256PlusPlus, n: usize, scale: f64) -> Vec<f64> {
    (0..n)
        .map(|_| scale * rng.sample::<f64, _>(StandardNormal))
        .collect()
}

// The losses' pieces in candle ops.

/// An MLP's canonical tensors as candle variables.
pub struct Net {
    spec: MlpSpec,
    vars: Vec<Var>,
}

impl Net {
    pub fn new(spec: &MlpSpec, values: &[f64]) -> Result<Self> {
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

    pub fn var(&self, name: &str) -> &Var {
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
    pub fn forward(&self, x: &Tensor) -> Result<Vec<Tensor>> {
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
    pub fn grads(
        &self,
        store: &dac_nn::candle::candle_core::backprop::GradStore,
    ) -> Result<Vec<f64>> {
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
pub struct Policy {
    pub mean: Tensor,
    pub log_std: Tensor,
    pub action: Tensor,
    pub log_prob: Tensor,
}

pub fn softplus(x: &Tensor) -> Result<Tensor> {
    // max(x, 0) + log(1 + exp(-|x|))
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

pub fn policy(head: &Tensor, noise: &Tensor, temperature: f64) -> Result<Policy> {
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
pub fn ensemble(q: &[Tensor]) -> Result<(Tensor, Tensor, Tensor)> {
    let q = Tensor::cat(q, 1)?; // [batch, k]
    let mean = q.mean_keepdim(1)?;
    let std = q.broadcast_sub(&mean)?.sqr()?.mean_keepdim(1)?.sqrt()?;
    Ok((q, mean.squeeze(1)?, std.squeeze(1)?))
}

pub fn host(v: &[f32], rows: usize, cols: usize) -> Result<Tensor> {
    let v: Vec<f64> = v.iter().map(|&x| x as f64).collect();
    Tensor::from_vec(v, (rows, cols), &Device::Cpu)
}

pub fn scalar(t: &Tensor) -> Result<f64> {
    t.to_scalar::<f64>()
}

// The comparison.

pub fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(scale > 1e-8, "gradient is identically zero");
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

pub fn close(what: &str, chain: f64, graph: f64) {
    let e = (chain - graph).abs() / chain.abs().max(1e-12);
    assert!(e < TOL, "{what}: {chain} vs {graph} ({e:.2e})");
}
