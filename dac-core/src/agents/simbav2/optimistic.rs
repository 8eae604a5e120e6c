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

use super::SimbaV2;
use crate::agents::OptimismConfig;
use crate::agents::optimistic_core::OptimisticCore;
use crate::backend::Backend;
use crate::losses::categorical;
use crate::nets::rows::{add_action_columns, join_rows};
use crate::nets::{HyperNet, HyperPass, to_scalar};
use crate::real::{One, Zero};
use crate::replay::Batch;

/// pi_o: its network and passes, and what every pi_o shares.
pub(super) struct Optimistic<B: Backend> {
    /// The optimistic actor.
    pub(super) net: HyperNet<B>,
    pass: HyperPass<B>,
    pub(super) act_pass: HyperPass<B>,
    /// Samples, adjusters and buffers.
    pub(super) core: OptimisticCore<B::Scalar>,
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
            core: OptimisticCore::new(config, action_dim),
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
            &o.core.noise,
            ad,
            B::Scalar::one(),
            &mut o.core.anchor,
        );
        let f_sigma = o.core.f_sigma();
        o.net.forward(b, &mut o.pass, &self.obs, n);
        b.tanh_normal_forward(&o.pass.out, &o.core.noise, ad, f_sigma, &mut o.core.sample);
        join_rows(
            &batch.obs,
            &o.core.sample.action,
            (self.obs_dim, ad),
            n,
            &mut self.input,
        );
        let k = self.members.len();
        o.core.q.resize(k * n, B::Scalar::zero());
        o.core.grad_q.resize(k * n, B::Scalar::zero());
        for (i, m) in self.members.iter_mut().enumerate() {
            m.evaluate(b, &self.input, n, &self.support);
            o.core.q[i * n..(i + 1) * n].copy_from_slice(&m.value);
        }
        let upper = o.core.upper_bound(k, n);
        self.action_grad.clear();
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        for (i, m) in self.members.iter_mut().enumerate() {
            m.grad.resize(m.probs.len(), B::Scalar::zero());
            categorical::value_grad(
                &m.probs,
                &self.support,
                &m.value,
                &o.core.grad_q[i * n..(i + 1) * n],
                &mut m.grad,
            );
            m.net
                .backward(b, &mut m.pass, &m.grad, false, Some(&mut self.input_grad));
            add_action_columns(
                &self.input_grad,
                (self.obs_dim, ad),
                n,
                &mut self.action_grad,
            );
        }
        let penalty = o.core.head_grad(b, &self.action_grad, &mut self.grad_head);
        o.net.backward(b, &mut o.pass, &self.grad_head, true, None);
        o.net.step(b, lr);
        o.core.finish(penalty, upper, &mut self.optimistic_step);
    }
}
