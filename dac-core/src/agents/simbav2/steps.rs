//! Steps 1 and 3 of the update (the module's list): the actor's and the
//! critic's losses, gradients and optimiser steps.

use super::SimbaV2;
use crate::backend::Backend;
use crate::losses::categorical;
use crate::nets::rows::{add_action_columns, join_rows};
use crate::nets::to_scalar;
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::tanh_normal::HeadGrads;

impl<B: Backend> SimbaV2<B> {
    /// Step 1. Returns `(loss, entropy estimate)`.
    pub(super) fn actor_step(&mut self, batch: &Batch, noise: &[B::Scalar], lr: f64) -> (f64, f64) {
        let (b, n, ad) = (&self.backend, batch.size, self.action_dim);
        let w = self.obs_dim + ad;
        let alpha = B::Scalar::of(self.alpha());
        let inv_n = B::Scalar::one() / B::Scalar::of(n as f64);
        to_scalar(&batch.obs, &mut self.obs);
        self.actor.forward(b, &mut self.actor_pass, &self.obs, n);
        b.tanh_normal_forward(
            &self.actor_pass.out,
            noise,
            ad,
            B::Scalar::one(),
            &mut self.sample,
        );
        join_rows(
            &batch.obs,
            &self.sample.action,
            (self.obs_dim, ad),
            n,
            &mut self.input,
        );
        for m in &mut self.members {
            m.evaluate(b, &self.input, n, &self.support);
        }
        // Q = the value, or jnp.minimum(q1, q2): the gradient to the smaller
        // (to the first on a tie, as jnp.minimum's).
        let mut loss = B::Scalar::zero();
        let mut log_prob_sum = B::Scalar::zero();
        self.action_grad.clear();
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        let k = self.members.len();
        for i in 0..k {
            self.scale.resize(n, B::Scalar::zero());
            for j in 0..n {
                let chosen = self.smaller(j);
                if i == 0 {
                    loss += alpha * self.sample.log_prob[j] - self.members[chosen].value[j];
                    log_prob_sum += self.sample.log_prob[j];
                }
                self.scale[j] = if chosen == i {
                    -inv_n
                } else {
                    B::Scalar::zero()
                };
            }
            let m = &mut self.members[i];
            m.grad.resize(m.probs.len(), B::Scalar::zero());
            categorical::value_grad(&m.probs, &self.support, &m.value, &self.scale, &mut m.grad);
            m.net
                .backward(b, &mut m.pass, &m.grad, false, Some(&mut self.input_grad));
            add_action_columns(
                &self.input_grad,
                (self.obs_dim, ad),
                n,
                &mut self.action_grad,
            );
        }
        self.grad_log_prob.clear();
        self.grad_log_prob.resize(n, alpha * inv_n);
        self.grad_head.resize(n * 2 * ad, B::Scalar::zero());
        b.tanh_normal_backward(
            &self.sample,
            HeadGrads {
                action: Some(&self.action_grad),
                log_prob: Some(&self.grad_log_prob),
                mean: None,
                log_std: None,
            },
            &mut self.grad_head,
        );
        self.actor
            .backward(b, &mut self.actor_pass, &self.grad_head, true, None);
        self.actor.step(b, lr);
        ((loss * inv_n).f64(), -(log_prob_sum * inv_n).f64())
    }

    /// Step 3. Returns `(loss, mean Q, mean |Q_1 - Q_2| / 2)`.
    pub(super) fn critic_step(
        &mut self,
        batch: &Batch,
        noise: &[B::Scalar],
        lr: f64,
    ) -> (f64, f64, f64) {
        let (b, n, ad) = (&self.backend, batch.size, self.action_dim);
        let bins = self.config.bins;
        let alpha = B::Scalar::of(self.alpha());
        // a' ~ pi(.|s') from the actor just updated.
        to_scalar(&batch.next_obs, &mut self.obs);
        self.actor.forward(b, &mut self.actor_pass, &self.obs, n);
        b.tanh_normal_forward(
            &self.actor_pass.out,
            noise,
            ad,
            B::Scalar::one(),
            &mut self.sample,
        );
        self.entropy_term.clear();
        self.entropy_term
            .extend(self.sample.log_prob.iter().map(|&lp| alpha * lp));
        join_rows(
            &batch.next_obs,
            &self.sample.action,
            (self.obs_dim, ad),
            n,
            &mut self.input,
        );
        for m in &mut self.members {
            m.evaluate_target(b, &self.input, n, &self.support);
        }
        // The next distribution: the target member with the smaller value
        // (argmin: the first on a tie).
        self.next_probs.clear();
        for j in 0..n {
            let chosen = self.smaller(j);
            self.next_probs
                .extend_from_slice(&self.members[chosen].probs[j * bins..(j + 1) * bins]);
        }
        categorical::project_target(
            &self.next_probs,
            &self.support,
            &batch.reward,
            &batch.mask,
            &self.entropy_term,
            self.config.common.discount,
            &mut self.projected,
        );
        // The critic on (s, a), each member against the same target.
        self.action_grad.clear();
        self.action_grad
            .extend(batch.action.iter().map(|&a| B::Scalar::of_f32(a)));
        join_rows(
            &batch.obs,
            &self.action_grad,
            (self.obs_dim, ad),
            n,
            &mut self.input,
        );
        let mut loss = B::Scalar::zero();
        for m in &mut self.members {
            m.evaluate(b, &self.input, n, &self.support);
            m.grad.resize(m.probs.len(), B::Scalar::zero());
            loss += categorical::cross_entropy(
                &self.projected,
                &m.log_probs,
                &m.probs,
                bins,
                &mut m.grad,
            );
            m.net.backward(b, &mut m.pass, &m.grad, true, None);
            m.net.step(b, lr);
        }
        let (mut q_sum, mut spread) = (0.0, 0.0);
        let k = self.members.len() as f64;
        for j in 0..n {
            q_sum += self.members.iter().map(|m| m.value[j].f64()).sum::<f64>() / k;
            if let [a, b] = &self.members[..] {
                spread += 0.5 * (a.value[j] - b.value[j]).f64().abs();
            }
        }
        (loss.f64(), q_sum / n as f64, spread / n as f64)
    }
}
