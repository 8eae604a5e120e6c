//! What DAC's optimistic actor pi_o needs beside its own network, written
//! once for the critics it is put on (CrossQ's and SimbaV2's, whose pi_o
//! are a batch-renormalised and a hyperspherical net): its samples and the
//! anchor, beta_ub's and tau's adjusters, the bound's and the KL's buffers,
//! and the end of its step (eqs. 7-10): the KL penalty and the gradient
//! into its Tanh-Normal head, then the adjusters' steps.

use super::OptimismConfig;
use super::adjusters::Adjusters;
use super::metrics::OptimisticStep;
use crate::backend::Backend;
use crate::losses;
use crate::real::Real;
use crate::tanh_normal::{HeadGrads, TanhNormalBatch};

/// pi_o's state and buffers apart from its network and passes.
pub(crate) struct OptimisticCore<T> {
    /// The training pass's sample `tanh(mu_o + f_sigma std_o eps)`.
    pub(crate) sample: TanhNormalBatch<T>,
    /// The exploring step's sample.
    pub(crate) act_sample: TanhNormalBatch<T>,
    /// pi_c's base Normal on the same batch: the KL's anchor.
    pub(crate) anchor: TanhNormalBatch<T>,
    /// beta_ub and tau with their Adam states.
    pub(crate) adjusters: Adjusters,
    pub(crate) config: OptimismConfig,
    /// The critics' values at pi_o's actions `[members, batch]` and the
    /// bound's gradient along them.
    pub(crate) q: Vec<T>,
    pub(crate) grad_q: Vec<T>,
    kl_grad_mean: Vec<T>,
    kl_grad_log_std: Vec<T>,
    pub(crate) kl_per_dim: Vec<T>,
    /// The step's normal draws.
    pub(crate) noise: Vec<T>,
}

impl<T: Real> OptimisticCore<T> {
    /// Fresh adjusters and empty buffers for `action_dim` actions.
    pub(crate) fn new(config: OptimismConfig, action_dim: usize) -> Self {
        Self {
            sample: TanhNormalBatch::default(),
            act_sample: TanhNormalBatch::default(),
            anchor: TanhNormalBatch::default(),
            adjusters: config.adjusters(),
            config,
            q: Vec::new(),
            grad_q: Vec::new(),
            kl_grad_mean: Vec::new(),
            kl_grad_log_std: Vec::new(),
            kl_per_dim: vec![T::zero(); action_dim],
            noise: Vec::new(),
        }
    }

    /// pi_o's bound loss `-mean Q_ub`, `Q_ub = Q_mu + beta_ub Q_sigma` over
    /// the `k` critics' values in `q` at `n` actions (eq. 7), with beta_ub
    /// from the adjusters; its gradient along `q` into `grad_q`.
    pub(crate) fn upper_bound(&mut self, k: usize, n: usize) -> T {
        let beta_ub = T::of(self.adjusters.beta());
        losses::bound_mean(&self.q, k, n, beta_ub, -T::one(), &mut self.grad_q)
    }

    /// `f_sigma`, the factor on pi_o's std.
    pub(crate) fn f_sigma(&self) -> T {
        T::of(self.config.std_multiplier)
    }

    /// eq. 7's KL term and pi_o's head gradient: the KL of pi_o's sample to
    /// the anchor, weighted `min(tau, cap)`, and `action_grad` (dL/da of the
    /// bound term, `[batch, action]`) through the Tanh-Normal, into
    /// `grad_head`. Returns `(weight, KL)`.
    pub(crate) fn head_grad<B: Backend<Scalar = T>>(
        &mut self,
        backend: &B,
        action_grad: &[T],
        grad_head: &mut Vec<T>,
    ) -> (T, T) {
        let ad = self.kl_per_dim.len();
        let n = action_grad.len() / ad.max(1);
        let weight = T::of(self.adjusters.tau().min(self.config.kl_weight_cap));
        self.kl_grad_mean.resize(n * ad, T::zero());
        self.kl_grad_log_std.resize(n * ad, T::zero());
        let kl = losses::kl_penalty(
            losses::NormalPair {
                mean_o: &self.sample.mean,
                log_std_o: &self.sample.log_std,
                mean_c: &self.anchor.mean,
                log_std_c: &self.anchor.log_std,
                dim: ad,
            },
            weight,
            &mut self.kl_grad_mean,
            &mut self.kl_grad_log_std,
            &mut self.kl_per_dim,
        );
        grad_head.resize(n * 2 * ad, T::zero());
        backend.tanh_normal_backward(
            &self.sample,
            HeadGrads {
                action: Some(action_grad),
                log_prob: None,
                mean: Some(&self.kl_grad_mean),
                log_std: Some(&self.kl_grad_log_std),
            },
            grad_head,
        );
        (weight, kl)
    }

    /// After pi_o's step: beta_ub's and tau's steps towards the target KL
    /// (eqs. 9-10) on the KL per action dimension, and the step's record
    /// (`upper` the bound's mean, so the loss is `weight KL - upper`).
    pub(crate) fn finish(&mut self, (weight, kl): (T, T), upper: T, step: &mut OptimisticStep) {
        let kl_per_dim = kl.f64() / self.kl_per_dim.len() as f64;
        self.adjusters.step(kl_per_dim);
        let per_dim = self.kl_per_dim.iter().map(|x| x.f64());
        let loss = (weight * kl - upper).f64();
        step.record(loss, self.adjusters.tau(), kl_per_dim, per_dim);
    }
}
