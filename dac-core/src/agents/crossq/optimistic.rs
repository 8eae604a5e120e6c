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
use crate::agents::optimistic_core::OptimisticCore;
use crate::backend::Backend;

use crate::nets::rows::{add_action_columns, join_rows};
use crate::nets::{BrnNet, BrnPass, Stats, to_scalar};
use crate::real::{One, Zero};
use crate::replay::Batch;
use crate::tanh_normal;

/// pi_o: its network and passes, and what every pi_o shares.
pub(super) struct Optimistic<B: Backend> {
    /// The optimistic actor.
    pub(super) net: BrnNet<B>,
    pub(super) pass: BrnPass<B>,
    pub(super) act_pass: BrnPass<B>,
    /// Samples, adjusters and buffers.
    pub(super) core: OptimisticCore<B::Scalar>,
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
            core: OptimisticCore::new(config, action_dim),
        }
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
            &o.core.noise,
            ad,
            B::Scalar::one(),
            range,
            &mut o.core.anchor,
        );
        // a ~ f_sigma(pi_o(.|s)), pi_o's batch statistics.
        o.net.forward(b, &mut o.pass, &self.obs, n, Stats::Train);
        let f_sigma = o.core.f_sigma();
        tanh_normal::forward_clipped(
            &o.pass.out,
            &o.core.noise,
            ad,
            f_sigma,
            range,
            &mut o.core.sample,
        );
        join_rows(
            &batch.obs,
            &o.core.sample.action,
            (od, ad),
            n,
            &mut self.joint,
        );
        // Q_ub = Q_mu + beta_ub Q_sigma through the critics' running statistics.
        let k = self.critics.len();
        o.core.q.resize(k * n, B::Scalar::zero());
        o.core.grad_q.resize(k * n, B::Scalar::zero());
        for (i, (net, pass)) in self
            .critics
            .iter_mut()
            .zip(&mut self.critic_passes)
            .enumerate()
        {
            net.forward(b, pass, &self.joint, n, Stats::Running);
            o.core.q[i * n..(i + 1) * n].copy_from_slice(&pass.out);
        }
        let upper = o.core.upper_bound(k, n);
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.action_grad.fill(B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        for i in 0..k {
            let grad = &o.core.grad_q[i * n..(i + 1) * n];
            self.critics[i].backward(
                b,
                &mut self.critic_passes[i],
                grad,
                false,
                Some(&mut self.input_grad),
            );
            add_action_columns(&self.input_grad, (od, ad), n, &mut self.action_grad);
        }
        let penalty = o.core.head_grad(b, &self.action_grad, &mut self.grad_head);
        o.net.backward(b, &mut o.pass, &self.grad_head, true, None);
        o.net.step(b);
        o.core.finish(penalty, upper, &mut self.optimistic_step);
    }
}
