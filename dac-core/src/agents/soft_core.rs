//! The soft actor-critic core: a critic ensemble, a conservative
//! Tanh-Normal actor and its temperature (paper eqs. 1-3). SAC is this core
//! alone; DAC's conservative side, RedQ, OAC and BRO build on it.
//!
//! One step of the core, in the reference code's order:
//! 1. critic: TD loss against `r + gamma mask (Q_lb,target(s', a') - alpha log pi(a'|s'))`;
//! 2. target critic: Polyak;
//! 3. actor: `alpha log pi(a|s) - Q_lb(s, a)` with the critic just updated;
//! 4. temperature: `alpha (H - H*)`.

use rand_xoshiro::Xoshiro256PlusPlus;

use super::fill_noise;
use crate::backend::Backend;
use crate::config::CommonConfig;
use crate::losses;
use crate::nets::{Actor, Critic};
use crate::optim::{AdamHyper, ScalarAdam};
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::state::{AgentState, StateError};
use crate::tanh_normal::HeadGrads;

/// A second actor's base Normal that pi_c's loss is pulled towards, with
/// the penalty's weight and scratch for its gradient `[batch, action_dim]`.
pub(crate) struct KlAnchor<'a, T> {
    /// The anchor's means.
    pub mean: &'a [T],
    /// The anchor's log-stds (unscaled).
    pub log_std: &'a [T],
    /// The penalty weight.
    pub weight: T,
    /// Scratch for `d penalty / d mean_c`.
    pub(crate) grad_mean: &'a mut [T],
    /// Scratch for `d penalty / d log std_c`.
    pub(crate) grad_log_std: &'a mut [T],
}

/// log(alpha_0) with a fresh Adam state.
fn initial_log_alpha(config: &CommonConfig) -> ScalarAdam {
    let hyper = AdamHyper {
        lr: config.temperature_learning_rate,
        beta1: config.temperature_beta1,
        ..AdamHyper::NETWORK
    };
    ScalarAdam::new(config.init_temperature.ln(), hyper)
}

/// Critic ensemble, conservative actor and temperature: everything SAC is,
/// and what DAC's conservative side is.
pub struct SoftCore<B: Backend> {
    /// The backend doing the arithmetic.
    pub backend: B,
    /// Shared hyperparameters.
    pub config: CommonConfig,
    /// The critic ensemble and its target.
    pub critic: Critic<B>,
    /// The conservative actor pi_c (SAC's only actor).
    pub actor: Actor<B>,
    /// log(alpha) with its Adam.
    pub log_alpha: ScalarAdam,
    /// Target entropy H*.
    pub target_entropy: f64,
    /// Noise for a batch `[batch, action_dim]`.
    pub noise: Vec<B::Scalar>,
    /// TD targets from pi_c's mean action `tanh(mu_c(s'))` with no entropy
    /// term (DAC's "+Det" ablation); false: `a' ~ pi_c`, the soft target.
    pub(crate) deterministic_target: bool,
    y: Vec<B::Scalar>,
    subset_q: Vec<B::Scalar>,
    act_noise: Vec<B::Scalar>,
    grad_log_prob: Vec<B::Scalar>,
}

impl<B: Backend> SoftCore<B> {
    /// Builds the networks from `rng` (critic first, then actor).
    pub fn new(
        backend: B,
        config: CommonConfig,
        obs_dim: usize,
        action_dim: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Self {
        Self::with_critic_outputs(backend, config, obs_dim, action_dim, 1, rng)
    }

    /// [`Self::new`] with `outputs` critic outputs per member (BRO's
    /// quantiles; 1 for a scalar Q).
    pub(crate) fn with_critic_outputs(
        backend: B,
        config: CommonConfig,
        obs_dim: usize,
        action_dim: usize,
        outputs: usize,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Self {
        let hyper = config.network_adam();
        let cspec = Critic::<B>::spec_for(&config, obs_dim, action_dim, outputs);
        let cvals = Critic::<B>::init_values(&cspec, rng);
        let critic = Critic::new(&backend, cspec, obs_dim, &cvals, hyper);
        let aspec = Actor::<B>::spec_for(&config, obs_dim, action_dim);
        let avals = Actor::<B>::init_values(&aspec, rng);
        let actor = Actor::new(&backend, aspec, &avals, hyper);
        let b = config.batch_size;
        Self {
            log_alpha: initial_log_alpha(&config),
            target_entropy: -config.target_entropy_per_dim * action_dim as f64,
            noise: vec![B::Scalar::zero(); b * action_dim],
            deterministic_target: false,
            y: vec![B::Scalar::zero(); b],
            subset_q: Vec::new(),
            act_noise: vec![B::Scalar::zero(); action_dim],
            grad_log_prob: vec![B::Scalar::zero(); b],
            backend,
            config,
            critic,
            actor,
        }
    }

    /// Full-parameter reset: critic, target critic, actor and log(alpha)
    /// re-drawn from `rng` exactly as [`Self::new`] draws them (critic
    /// first, then actor), with fresh Adam states.
    pub fn reinitialise(&mut self, rng: &mut Xoshiro256PlusPlus) {
        let b = &self.backend;
        let cvals = Critic::<B>::init_values(&self.critic.spec, rng);
        self.critic.reinit(b, &cvals);
        let avals = Actor::<B>::init_values(&self.actor.spec, rng);
        self.actor.model.reinit(b, &avals);
        self.log_alpha = initial_log_alpha(&self.config);
    }

    /// Exploration with pi_c's own sample at temperature 1 (SAC, RedQ),
    /// the noise drawn from `rng`.
    pub fn explore(&mut self, rng: &mut Xoshiro256PlusPlus, obs: &[f32], action: &mut [f32]) {
        fill_noise(rng, &mut self.act_noise);
        self.actor.act(
            &self.backend,
            obs,
            &self.act_noise,
            B::Scalar::one(),
            action,
        );
    }

    /// Evaluation: pi_c's deterministic `tanh(mean)`.
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.actor.act(
            &self.backend,
            obs,
            &self.act_noise,
            B::Scalar::zero(),
            action,
        );
    }

    /// The temperature alpha.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.value.exp()
    }

    /// Eq. 1: the critic's TD loss on `batch`, with `a' ~ pi_c(.|s')` drawn
    /// from `self.noise`; writes the gradient into the critic model and
    /// returns `(loss, mean Q_mu, mean Q_sigma)` on the replayed (s, a).
    pub fn critic_loss_grad(&mut self, batch: &Batch) -> (f64, f64, f64) {
        self.critic_loss_grad_over(batch, None)
    }

    /// [`Self::critic_loss_grad`] with the target's bound taken over the
    /// target members `subset` only (RedQ's random pair), or over all.
    pub(crate) fn critic_loss_grad_over(
        &mut self,
        batch: &Batch,
        subset: Option<&[usize]>,
    ) -> (f64, f64, f64) {
        let (b, c) = (&self.backend, &self.config);
        // a' ~ pi_c(.|s'), y = r + gamma mask (Q_lb,t(s', a') - alpha log pi_c(a'|s'));
        // deterministic: a' = tanh(mu_c(s')), y = r + gamma mask Q_lb,t(s', a').
        let (scale, alpha) = if self.deterministic_target {
            (B::Scalar::zero(), B::Scalar::zero())
        } else {
            (B::Scalar::one(), B::Scalar::of(self.log_alpha.value.exp()))
        };
        self.actor.forward(b, &batch.next_obs, &self.noise, scale);
        self.critic
            .forward_target(b, &batch.next_obs, &self.actor.sample.action);
        let (q_next, k) = match subset {
            None => (&self.critic.q_target, self.critic.members()),
            Some(members) => {
                // Rows of the chosen members, `[|subset|, batch]`.
                self.subset_q.clear();
                for &i in members {
                    let row = &self.critic.q_target[i * batch.size..(i + 1) * batch.size];
                    self.subset_q.extend_from_slice(row);
                }
                (&self.subset_q, members.len())
            }
        };
        losses::td_target(
            &batch.reward,
            &batch.mask,
            q_next,
            k,
            &self.actor.sample.log_prob,
            losses::Bootstrap {
                alpha,
                discount: B::Scalar::of(c.discount),
                pessimism: B::Scalar::of(c.pessimism),
            },
            &mut self.y,
        );
        // sum_i mean_j (Q_i(s, a) - y)^2, the gradient through Q only.
        self.critic.regress(b, batch, &self.y)
    }

    /// Eq. 2: the conservative actor's loss `mean(alpha log pi_c(a|s)) -
    /// mean(Q_lb(s, a))`, `a ~ pi_c(.|s)` from `self.noise`, through the
    /// current critic; writes the actor's gradient and returns
    /// `(loss, entropy estimate -mean(log pi_c))`.
    pub fn actor_loss_grad(&mut self, batch: &Batch) -> (f64, f64) {
        self.actor_loss_grad_with(batch, self.config.pessimism)
    }

    /// [`Self::actor_loss_grad`] with the bound `Q_mu + beta Q_sigma` of
    /// the given `beta` (RedQ: 0, the mean of all members).
    pub(crate) fn actor_loss_grad_with(&mut self, batch: &Batch, beta: f64) -> (f64, f64) {
        self.actor_loss_grad_anchored(batch, beta, None)
    }

    /// [`Self::actor_loss_grad_with`] plus, with an anchor, the penalty
    /// `weight KL(N_anchor || N_c)` on pi_c's base Normal (DAC's "+KL"
    /// ablation, the anchor being pi_o). The returned loss includes it.
    pub(crate) fn actor_loss_grad_anchored(
        &mut self,
        batch: &Batch,
        beta: f64,
        anchor: Option<KlAnchor<'_, B::Scalar>>,
    ) -> (f64, f64) {
        let b = &self.backend;
        let k = self.critic.members();
        let alpha = B::Scalar::of(self.log_alpha.value.exp());
        self.actor
            .forward(b, &batch.obs, &self.noise, B::Scalar::one());
        self.critic
            .forward(b, &batch.obs, &self.actor.sample.action);
        let bound = losses::bound_mean(
            &self.critic.q,
            k,
            batch.size,
            B::Scalar::of(beta),
            -B::Scalar::one(),
            &mut self.critic.grad_q,
        );
        self.critic.backward_to_action(b);
        let n = B::Scalar::of(batch.size as f64);
        let mean_log_prob = self
            .actor
            .sample
            .log_prob
            .iter()
            .copied()
            .sum::<B::Scalar>()
            / n;
        self.grad_log_prob.fill(alpha / n);
        let mut penalty = B::Scalar::zero();
        let (mut grad_mean, mut grad_log_std) = (None, None);
        if let Some(a) = anchor {
            let s = &self.actor.sample;
            let dim = self.actor.action_dim();
            let kl = losses::kl_penalty_conservative(
                losses::NormalPair {
                    mean_o: a.mean,
                    log_std_o: a.log_std,
                    mean_c: &s.mean,
                    log_std_c: &s.log_std,
                    dim,
                },
                a.weight,
                a.grad_mean,
                a.grad_log_std,
            );
            penalty = a.weight * kl;
            (grad_mean, grad_log_std) = (Some(&*a.grad_mean), Some(&*a.grad_log_std));
        }
        self.actor.backward(
            b,
            HeadGrads {
                action: Some(&self.critic.action_grad),
                log_prob: Some(&self.grad_log_prob),
                mean: grad_mean,
                log_std: grad_log_std,
            },
        );
        (
            (alpha * mean_log_prob - bound + penalty).f64(),
            -mean_log_prob.f64(),
        )
    }

    /// Adds the critic, the conservative actor (`actor.*`) and log(alpha)
    /// to a snapshot.
    pub fn export(&self, state: &mut AgentState) {
        let b = &self.backend;
        self.critic.export(b, &mut state.tensors, &mut state.meta);
        self.actor
            .model
            .export(b, "actor", &mut state.tensors, &mut state.meta);
        state
            .meta
            .scalars
            .insert("log_alpha".into(), self.log_alpha);
    }

    /// Restores what [`Self::export`] wrote.
    pub fn import(&mut self, state: &AgentState) -> Result<(), StateError> {
        let b = &self.backend;
        self.critic.import(b, &state.tensors, &state.meta)?;
        self.actor
            .model
            .import(b, "actor", &state.tensors, &state.meta)?;
        self.log_alpha = state.meta.scalar("log_alpha")?;
        Ok(())
    }

    /// Eq. 3: one Adam step on log(alpha) given the entropy estimate.
    pub fn temperature_step(&mut self, entropy: f64) {
        let (_, grad) =
            losses::temperature_loss(self.log_alpha.value, entropy, self.target_entropy);
        self.log_alpha.step(grad);
    }
}
