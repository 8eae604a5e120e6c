//! DAC's decoupled optimistic actor (paper eqs. 7-10) on CrossQ's critics:
//! `dac-crossq`. pi_o is a batch-renormalised actor of pi_c's shape,
//! initialised identical to it (the paper's `phi_0 = eta_0`). Every actor
//! step, after pi_c's:
//! - pi_o samples `a = tanh(mu_o + f_sigma std_o eps)` with its batch
//!   statistics (moving its running ones, as pi_c's step does);
//! - its loss `-mean(Q_mu + beta_ub Q_sigma) + min(tau, cap) mean KL(N_o || N_c)`
//!   runs through the critics' running statistics (as pi_c's loss), the KL
//!   against pi_c's base Normal on the same batch's statistics, as pi_c's
//!   own training pass sees it (no gradient into pi_c, its running
//!   statistics left as they are), so that pi_o = pi_c means KL = 0;
//! - beta_ub and tau step towards the target KL (eqs. 9-10).
//!
//! pi_o explores at `f_sigma` times its std; evaluation stays pi_c's.

use super::{CrossQ, OptimismConfig};
use crate::agents::adjusters::Adjusters;
use crate::backend::Backend;
use crate::losses;
use crate::nets::{BrnNet, BrnPass, Stats, to_scalar};
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::tanh_normal::{self, HeadGrads, TanhNormalBatch};

/// pi_o with its passes, adjusters and buffers.
pub(super) struct Optimistic<B: Backend> {
    /// The optimistic actor.
    pub(super) net: BrnNet<B>,
    pub(super) pass: BrnPass<B>,
    pub(super) act_pass: BrnPass<B>,
    pub(super) sample: TanhNormalBatch<B::Scalar>,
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
    /// pi_o as a copy of `net` (its parameters and norms), with fresh
    /// adjusters.
    pub(super) fn new(
        backend: &B,
        net: BrnNet<B>,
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

    /// `min(tau, cap)`, pi_o's KL weight.
    fn kl_weight(&self) -> B::Scalar {
        B::Scalar::of(self.adjusters.tau().min(self.config.kl_weight_cap))
    }
}

impl<B: Backend> CrossQ<B> {
    /// pi_o's step (eq. 7) with the draws in its `noise`, then beta_ub's and
    /// tau's (eqs. 9-10), recorded in `self.optimistic_step`; nothing
    /// without optimism.
    pub(super) fn optimistic_update(&mut self, batch: &Batch) {
        let Some(o) = self.optimistic.as_mut() else {
            return;
        };
        let (b, n) = (&self.backend, batch.size);
        let (od, ad, w) = (
            self.obs_dim,
            self.action_dim,
            self.obs_dim + self.action_dim,
        );
        let range = self.config.log_std_range;
        to_scalar(&batch.obs, &mut self.obs);
        // pi_c's base Normal on this batch's statistics, as in its own
        // step, its running ones left alone: the KL's anchor.
        self.actor
            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Batch);
        tanh_normal::forward_clipped(
            &self.actor_pass.out,
            &o.noise,
            ad,
            B::Scalar::one(),
            range,
            &mut o.anchor,
        );
        // a ~ f_sigma(pi_o(.|s)), pi_o's batch statistics.
        o.net.forward(b, &mut o.pass, &self.obs, n, Stats::Train);
        let f_sigma = B::Scalar::of(o.config.std_multiplier);
        tanh_normal::forward_clipped(&o.pass.out, &o.noise, ad, f_sigma, range, &mut o.sample);
        self.joint.resize(n * w, B::Scalar::zero());
        for j in 0..n {
            self.joint[j * w..j * w + od].copy_from_slice(&self.obs[j * od..(j + 1) * od]);
            self.joint[j * w + od..(j + 1) * w]
                .copy_from_slice(&o.sample.action[j * ad..(j + 1) * ad]);
        }
        // Q_ub = Q_mu + beta_ub Q_sigma through the critics' running statistics.
        let k = self.critics.len();
        o.q.resize(k * n, B::Scalar::zero());
        o.grad_q.resize(k * n, B::Scalar::zero());
        for (i, (net, pass)) in self
            .critics
            .iter_mut()
            .zip(&mut self.critic_passes)
            .enumerate()
        {
            net.forward(b, pass, &self.joint, n, Stats::Running);
            o.q[i * n..(i + 1) * n].copy_from_slice(&pass.out);
        }
        let beta_ub = B::Scalar::of(o.adjusters.beta());
        let upper = losses::bound_mean(&o.q, k, n, beta_ub, -B::Scalar::one(), &mut o.grad_q);
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.action_grad.fill(B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        for i in 0..k {
            let grad = &o.grad_q[i * n..(i + 1) * n];
            self.critics[i].backward(
                b,
                &mut self.critic_passes[i],
                grad,
                false,
                Some(&mut self.input_grad),
            );
            for j in 0..n {
                for a in 0..ad {
                    self.action_grad[j * ad + a] += self.input_grad[j * w + od + a];
                }
            }
        }
        let weight = o.kl_weight();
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
        o.net.step(b);
        let kl_per_dim = kl.f64() / ad as f64;
        o.adjusters.step(kl_per_dim);
        let per_dim = o.kl_per_dim.iter().map(|x| x.f64());
        let loss = (weight * kl - upper).f64();
        self.optimistic_step
            .record(loss, o.adjusters.tau(), kl_per_dim, per_dim);
    }
}
