//! DAC's decoupled optimistic actor (paper eqs. 7-10) on SimbaV2's
//! categorical critics: `dac-simbav2`. pi_o is a hyperspherical actor of
//! pi_c's shape, initialised identical to it. It needs the two critics of
//! clipped double Q, whose spread is the bound's `Q_sigma`. Each update,
//! after pi_c's step and the temperature's, before the critics':
//! - pi_o samples `a = tanh(mu_o + f_sigma std_o eps)`;
//! - its loss `-mean(Q_mu + beta_ub Q_sigma) + min(tau, cap) mean KL(N_o || N_c)`
//!   runs through the critics' expected values (`Q_mu` their mean,
//!   `Q_sigma = |Q_1 - Q_2| / 2`) and pi_c's base Normal just updated (no
//!   gradient into pi_c); Adam on the schedule, then the projection;
//! - beta_ub and tau step towards the target KL (eqs. 9-10).
//!
//! pi_o explores at `f_sigma` times its std; evaluation stays pi_c's.

use super::{SimbaV2, join};
use crate::agents::OptimismConfig;
use crate::agents::adjusters::Adjusters;
use crate::backend::Backend;
use crate::losses::{self, categorical};
use crate::nets::{HyperNet, HyperPass, to_scalar};
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::tanh_normal::{HeadGrads, TanhNormalBatch};

/// pi_o with its passes, adjusters and buffers.
pub(super) struct Optimistic<B: Backend> {
    /// The optimistic actor.
    pub(super) net: HyperNet<B>,
    pass: HyperPass<B>,
    pub(super) act_pass: HyperPass<B>,
    sample: TanhNormalBatch<B::Scalar>,
    pub(super) act_sample: TanhNormalBatch<B::Scalar>,
    anchor: TanhNormalBatch<B::Scalar>,
    /// beta_ub and tau with their Adam states.
    pub(super) adjusters: Adjusters,
    pub(super) config: OptimismConfig,
    q: Vec<B::Scalar>,
    grad_q: Vec<B::Scalar>,
    kl_grad_mean: Vec<B::Scalar>,
    kl_grad_log_std: Vec<B::Scalar>,
    pub(super) kl_per_dim: Vec<B::Scalar>,
    pub(super) noise: Vec<B::Scalar>,
}

impl<B: Backend> Optimistic<B> {
    /// pi_o as `net` (a copy of pi_c), with fresh adjusters.
    pub(super) fn new(
        backend: &B,
        net: HyperNet<B>,
        config: OptimismConfig,
        action_dim: usize,
    ) -> Self {
        Self {
            pass: net.new_pass(backend),
            act_pass: net.new_pass(backend),
            net,
            sample: TanhNormalBatch::default(),
            act_sample: TanhNormalBatch::default(),
            anchor: TanhNormalBatch::default(),
            adjusters: config.adjusters(),
            config,
            q: Vec::new(),
            grad_q: Vec::new(),
            kl_grad_mean: Vec::new(),
            kl_grad_log_std: Vec::new(),
            kl_per_dim: vec![B::Scalar::zero(); action_dim],
            noise: Vec::new(),
        }
    }
}

impl<B: Backend> SimbaV2<B> {
    /// pi_o's step with the draws in its `noise`, then beta_ub's and tau's,
    /// recorded in `self.optimistic_step`; nothing without optimism.
    pub(super) fn optimistic_update(&mut self, batch: &Batch, lr: f64) {
        let Some(o) = self.optimistic.as_mut() else {
            return;
        };
        let (b, n, ad) = (&self.backend, batch.size, self.action_dim);
        let w = self.obs_dim + ad;
        to_scalar(&batch.obs, &mut self.obs);
        // pi_c's base Normal, just updated: the anchor.
        self.actor.forward(b, &mut self.actor_pass, &self.obs, n);
        b.tanh_normal_forward(
            &self.actor_pass.out,
            &o.noise,
            ad,
            B::Scalar::one(),
            &mut o.anchor,
        );
        let f_sigma = B::Scalar::of(o.config.std_multiplier);
        o.net.forward(b, &mut o.pass, &self.obs, n);
        b.tanh_normal_forward(&o.pass.out, &o.noise, ad, f_sigma, &mut o.sample);
        join(
            &batch.obs,
            &o.sample.action,
            (self.obs_dim, ad),
            n,
            &mut self.input,
        );
        let k = self.members.len();
        o.q.resize(k * n, B::Scalar::zero());
        o.grad_q.resize(k * n, B::Scalar::zero());
        for (i, m) in self.members.iter_mut().enumerate() {
            m.net.forward(b, &mut m.pass, &self.input, n);
            categorical::softmax_value(
                &m.pass.out,
                &self.support,
                &mut m.log_probs,
                &mut m.probs,
                &mut m.value,
            );
            o.q[i * n..(i + 1) * n].copy_from_slice(&m.value);
        }
        let beta_ub = B::Scalar::of(o.adjusters.beta());
        let upper = losses::bound_mean(&o.q, k, n, beta_ub, -B::Scalar::one(), &mut o.grad_q);
        self.action_grad.clear();
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        for (i, m) in self.members.iter_mut().enumerate() {
            m.grad.resize(m.probs.len(), B::Scalar::zero());
            categorical::value_grad(
                &m.probs,
                &self.support,
                &m.value,
                &o.grad_q[i * n..(i + 1) * n],
                &mut m.grad,
            );
            m.net
                .backward(b, &mut m.pass, &m.grad, false, Some(&mut self.input_grad));
            for j in 0..n {
                for a in 0..ad {
                    self.action_grad[j * ad + a] += self.input_grad[j * w + self.obs_dim + a];
                }
            }
        }
        let weight = B::Scalar::of(o.adjusters.tau().min(o.config.kl_weight_cap));
        o.kl_grad_mean.resize(n * ad, B::Scalar::zero());
        o.kl_grad_log_std.resize(n * ad, B::Scalar::zero());
        let kl = losses::kl_penalty(
            losses::NormalPair {
                mean_o: &o.sample.mean,
                log_std_o: &o.sample.log_std,
                mean_c: &o.anchor.mean,
                log_std_c: &o.anchor.log_std,
                dim: ad,
            },
            weight,
            &mut o.kl_grad_mean,
            &mut o.kl_grad_log_std,
            &mut o.kl_per_dim,
        );
        self.grad_head.resize(n * 2 * ad, B::Scalar::zero());
        b.tanh_normal_backward(
            &o.sample,
            HeadGrads {
                action: Some(&self.action_grad),
                log_prob: None,
                mean: Some(&o.kl_grad_mean),
                log_std: Some(&o.kl_grad_log_std),
            },
            &mut self.grad_head,
        );
        o.net.backward(b, &mut o.pass, &self.grad_head, true, None);
        o.net.step(b, lr);
        let kl_per_dim = kl.f64() / ad as f64;
        o.adjusters.step(kl_per_dim);
        let per_dim = o.kl_per_dim.iter().map(|x| x.f64());
        let loss = (weight * kl - upper).f64();
        self.optimistic_step
            .record(loss, o.adjusters.tau(), kl_per_dim, per_dim);
    }
}
