//! CrossQ (Bhatt et al., ICLR 2024), as its released code runs it
//! (github.com/adityab/CrossQ, `sbx/sac/sac.py` with `train.py --algo
//! crossq`): SAC whose critics and actor are batch-renormalised MLPs
//! ([`BrnNet`]) and whose critic has no target network.
//!
//! One gradient step, in the code's order (`SAC._train`):
//! 1. `a' ~ pi(.|s')` with the actor's running statistics;
//! 2. the critics, in training mode, on one joint batch `[(s, a); (s', a')]`
//!    of `2B` rows, so both halves share the batch statistics;
//!    `y = r + gamma mask (min_i Q_i(s', a') - alpha log pi(a'|s'))` without
//!    gradient, loss `1/2 sum_i mean_j (y_j - Q_i(s_j, a_j))^2`; Adam;
//! 3. every `policy_delay`-th step: the actor, in training mode, samples
//!    `a ~ pi(.|s)`; loss `mean(alpha log pi(a|s) - min_i Q_i(s, a))` with the
//!    critics in evaluation mode (their running statistics); Adam; then the
//!    temperature `alpha (H - H*)` with the actor's pre-step entropy.

mod config;
mod optimistic;

pub use config::{CrossQConfig, OptimismConfig};
use optimistic::Optimistic;

use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    Agent, AlgoMetrics, DacMetrics, OptimisticStep, Temperature, UpdateMetrics, fill_noise,
    init_rng,
};
use crate::backend::{Backend, MlpSpec};
use crate::config::{Checked, ResetInit};
use crate::init::lecun_dense;
use crate::losses;
use crate::nets::rows::{add_action_columns, join_rows};
use crate::nets::{BrnNet, BrnPass, Stats, dense_specs, to_scalar};
use crate::optim::{AdamHyper, ScalarAdam};
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::state::{AgentState, StateError};
use crate::tanh_normal::{self, HeadGrads, TanhNormalBatch};

/// The noise-stream salt of CrossQ (its parameters come from the seed itself).
const NOISE_SALT: u64 = 0xC2055;

/// CrossQ's agent: critics, actor, temperature and their buffers.
pub struct CrossQ<B: Backend> {
    backend: B,
    config: CrossQConfig,
    obs_dim: usize,
    action_dim: usize,
    /// The critic ensemble, one net per member.
    pub critics: Vec<BrnNet<B>>,
    /// The Tanh-Normal actor: observation to (mean, raw log-std).
    pub actor: BrnNet<B>,
    /// log(alpha) with its Adam.
    pub log_alpha: ScalarAdam,
    /// DAC's optimistic actor, with optimism (`dac-crossq`).
    optimistic: Option<Optimistic<B>>,
    optimistic_step: OptimisticStep,
    target_entropy: f64,
    seed: u64,
    rng: Xoshiro256PlusPlus,
    updates: u64,
    critic_passes: Vec<BrnPass<B>>,
    actor_pass: BrnPass<B>,
    act_pass: BrnPass<B>,
    sample: TanhNormalBatch<B::Scalar>,
    act_sample: TanhNormalBatch<B::Scalar>,
    obs: Vec<B::Scalar>,
    joint: Vec<B::Scalar>,
    q: Vec<Vec<B::Scalar>>,
    y: Vec<B::Scalar>,
    grad_q: Vec<B::Scalar>,
    input_grad: Vec<B::Scalar>,
    action_grad: Vec<B::Scalar>,
    grad_log_prob: Vec<B::Scalar>,
    grad_head: Vec<B::Scalar>,
    noise: Vec<B::Scalar>,
    actor_noise: Vec<B::Scalar>,
    act_noise: Vec<B::Scalar>,
    actor_loss: f64,
    entropy: f64,
    metrics: UpdateMetrics,
}

/// The initial parameters of every dense layer of `specs`, in order.
fn init_values<T: Real>(specs: &[MlpSpec], rng: &mut Xoshiro256PlusPlus) -> Vec<Vec<T>> {
    specs.iter().map(|s| lecun_dense(s, rng)).collect()
}

impl<B: Backend> CrossQ<B> {
    /// CrossQ for the given sizes; `seed` fixes the initial parameters
    /// (flax's `lecun_normal` weights, zero biases, norms at scale 1,
    /// shift 0, running mean 0 and variance 1) and the noise stream.
    pub fn new(
        backend: B,
        config: Checked<CrossQConfig>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Self {
        let config = config.into_inner();
        let c = &config.common;
        let hyper = AdamHyper {
            lr: c.learning_rate,
            beta1: config.adam_beta1,
            ..AdamHyper::NETWORK
        };
        let mut rng = init_rng(seed, ResetInit::Initial, 0);
        let (critic_specs, actor_specs) = Self::specs(&config, obs_dim, action_dim);
        let critics: Vec<BrnNet<B>> = (0..c.num_critics)
            .map(|_| {
                let v = init_values(&critic_specs, &mut rng);
                BrnNet::new(&backend, &critic_specs, &v, config.batch_renorm, hyper)
            })
            .collect();
        let v = init_values(&actor_specs, &mut rng);
        let actor = BrnNet::new(&backend, &actor_specs, &v, config.batch_renorm, hyper);
        // pi_o starts as pi_c (the paper's phi_0 = eta_0).
        let optimistic = config.optimism.clone().map(|o| {
            let net = BrnNet::new(&backend, &actor_specs, &v, config.batch_renorm, hyper);
            Optimistic::new(&backend, net, o, action_dim)
        });
        let b = c.batch_size;
        Self {
            critic_passes: critics.iter().map(|n| n.new_pass(&backend)).collect(),
            actor_pass: actor.new_pass(&backend),
            act_pass: actor.new_pass(&backend),
            q: vec![Vec::new(); critics.len()],
            log_alpha: Self::initial_log_alpha(&config),
            optimistic,
            optimistic_step: OptimisticStep::default(),
            target_entropy: -c.target_entropy_per_dim * action_dim as f64,
            seed,
            rng: super::noise_rng(seed, NOISE_SALT),
            updates: 0,
            sample: TanhNormalBatch::default(),
            act_sample: TanhNormalBatch::default(),
            obs: Vec::new(),
            joint: Vec::new(),
            y: vec![B::Scalar::zero(); b],
            grad_q: vec![B::Scalar::zero(); 2 * b],
            input_grad: Vec::new(),
            action_grad: vec![B::Scalar::zero(); b * action_dim],
            grad_log_prob: vec![B::Scalar::zero(); b],
            grad_head: Vec::new(),
            noise: vec![B::Scalar::zero(); b * action_dim],
            actor_noise: vec![B::Scalar::zero(); b * action_dim],
            act_noise: vec![B::Scalar::zero(); action_dim],
            actor_loss: 0.0,
            entropy: 0.0,
            metrics: UpdateMetrics::default(),
            critics,
            actor,
            backend,
            config,
            obs_dim,
            action_dim,
        }
    }

    /// The dense layers of a critic member and of the actor.
    fn specs(
        config: &CrossQConfig,
        obs_dim: usize,
        action_dim: usize,
    ) -> (Vec<MlpSpec>, Vec<MlpSpec>) {
        let c = &config.common;
        (
            dense_specs(obs_dim + action_dim, &c.critic_hidden, 1),
            dense_specs(obs_dim, &c.actor_hidden, 2 * action_dim),
        )
    }

    fn initial_log_alpha(config: &CrossQConfig) -> ScalarAdam {
        let c = &config.common;
        let hyper = AdamHyper {
            lr: c.temperature_learning_rate,
            beta1: c.temperature_beta1,
            ..AdamHyper::NETWORK
        };
        ScalarAdam::new(c.init_temperature.ln(), hyper)
    }

    /// Gradient steps taken.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The temperature alpha.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.value.exp()
    }

    /// One gradient step with the given standard-normal draws: `critic_noise`
    /// for `a'` and, on an actor step, `actor_noise` for `a` (each
    /// `[batch, action_dim]`). [`Agent::update`] draws them from the agent's
    /// stream; this entry lets a test feed another implementation's draws.
    pub fn update_with_noise(
        &mut self,
        batch: &Batch,
        critic_noise: &[B::Scalar],
        actor_noise: &[B::Scalar],
    ) -> &UpdateMetrics {
        self.updates += 1;
        let (critic_loss, q_mean, q_spread) = self.critic_step(batch, critic_noise);
        if self.updates.is_multiple_of(self.config.policy_delay as u64) {
            (self.actor_loss, self.entropy) = self.actor_step(batch, actor_noise);
            let (_, grad) =
                losses::temperature_loss(self.log_alpha.value, self.entropy, self.target_entropy);
            self.log_alpha.step(grad);
            self.optimistic_update(batch);
        }
        let temperature = Temperature {
            entropy: self.entropy,
            alpha: self.alpha(),
        };
        let own = match &self.optimistic {
            None => AlgoMetrics::Soft(temperature),
            Some(o) => AlgoMetrics::Dac(DacMetrics {
                temperature,
                beta_ub: o.core.adjusters.beta(),
                optimistic: Some(
                    self.optimistic_step
                        .copied_into(self.metrics.take_kl_buffer()),
                ),
            }),
        };
        self.metrics = UpdateMetrics {
            critic_loss,
            actor_loss: self.actor_loss,
            q_mean,
            q_spread,
            own,
        };
        &self.metrics
    }

    /// Whether the next [`Agent::update`] steps the actor.
    fn actor_steps_next(&self) -> bool {
        (self.updates + 1).is_multiple_of(self.config.policy_delay as u64)
    }

    /// Steps 1-2: the joint critic pass, its loss and one Adam step. Returns
    /// `(loss, mean Q, mean |Q_1 - Q_2| / 2)` over the replayed (s, a).
    fn critic_step(&mut self, batch: &Batch, noise: &[B::Scalar]) -> (f64, f64, f64) {
        let (b, n) = (&self.backend, batch.size);
        let (od, ad) = (self.obs_dim, self.action_dim);
        let alpha = B::Scalar::of(self.alpha());
        // a' ~ pi(.|s'), the actor's running statistics.
        to_scalar(&batch.next_obs, &mut self.obs);
        self.actor
            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Running);
        tanh_normal::forward_clipped(
            &self.actor_pass.out,
            noise,
            ad,
            B::Scalar::one(),
            self.config.log_std_range,
            &mut self.sample,
        );
        // [(s, a); (s', a')], 2n rows of obs_dim + action_dim.
        let w = od + ad;
        self.joint.resize(2 * n * w, B::Scalar::zero());
        for j in 0..n {
            let (cur, next) = (j * w, (n + j) * w);
            for k in 0..od {
                self.joint[cur + k] = B::Scalar::of_f32(batch.obs[j * od + k]);
                self.joint[next + k] = B::Scalar::of_f32(batch.next_obs[j * od + k]);
            }
            for k in 0..ad {
                self.joint[cur + od + k] = B::Scalar::of_f32(batch.action[j * ad + k]);
                self.joint[next + od + k] = self.sample.action[j * ad + k];
            }
        }
        for ((net, pass), q) in self
            .critics
            .iter_mut()
            .zip(&mut self.critic_passes)
            .zip(&mut self.q)
        {
            net.forward(b, pass, &self.joint, 2 * n, Stats::Train);
            q.clear();
            q.extend_from_slice(&pass.out);
        }
        let gamma = B::Scalar::of(self.config.common.discount);
        let half = B::Scalar::of(0.5);
        let inv_n = B::Scalar::one() / B::Scalar::of(n as f64);
        let mut loss = B::Scalar::zero();
        let (mut q_sum, mut spread_sum) = (0.0, 0.0);
        self.y.resize(n, B::Scalar::zero());
        for j in 0..n {
            let (q_next, _) = min_max(self.q.iter().map(|q| q[n + j]));
            let v = q_next - alpha * self.sample.log_prob[j];
            self.y[j] =
                B::Scalar::of_f32(batch.reward[j]) + (B::Scalar::of_f32(batch.mask[j]) * gamma) * v;
            let (lo, hi) = min_max(self.q.iter().map(|q| q[j]));
            q_sum += self.q.iter().map(|q| q[j].f64()).sum::<f64>() / self.q.len() as f64;
            spread_sum += 0.5 * (hi - lo).f64();
        }
        // The loss's gradient: (Q - y) / n on the current rows, 0 on the next.
        self.grad_q.resize(2 * n, B::Scalar::zero());
        for i in 0..self.critics.len() {
            let mut member = B::Scalar::zero();
            for j in 0..n {
                let e = self.y[j] - self.q[i][j];
                member += e * e;
                self.grad_q[j] = (self.q[i][j] - self.y[j]) * inv_n;
                self.grad_q[n + j] = B::Scalar::zero();
            }
            loss += half * member * inv_n;
            self.critics[i].backward(b, &mut self.critic_passes[i], &self.grad_q, true, None);
            self.critics[i].step(b);
        }
        (loss.f64(), q_sum / n as f64, spread_sum / n as f64)
    }
}

impl<B: Backend> CrossQ<B> {
    /// Step 3: the actor's loss through the critics' running statistics,
    /// one Adam step; returns `(loss, entropy estimate -mean log pi)`.
    fn actor_step(&mut self, batch: &Batch, noise: &[B::Scalar]) -> (f64, f64) {
        let (b, n) = (&self.backend, batch.size);
        let (od, ad) = (self.obs_dim, self.action_dim);
        let alpha = B::Scalar::of(self.alpha());
        let inv_n = B::Scalar::one() / B::Scalar::of(n as f64);
        to_scalar(&batch.obs, &mut self.obs);
        self.actor
            .forward(b, &mut self.actor_pass, &self.obs, n, Stats::Train);
        tanh_normal::forward_clipped(
            &self.actor_pass.out,
            noise,
            ad,
            B::Scalar::one(),
            self.config.log_std_range,
            &mut self.sample,
        );
        let w = od + ad;
        join_rows(
            &batch.obs,
            &self.sample.action,
            (od, ad),
            n,
            &mut self.joint,
        );
        for ((net, pass), q) in self
            .critics
            .iter_mut()
            .zip(&mut self.critic_passes)
            .zip(&mut self.q)
        {
            net.forward(b, pass, &self.joint, n, Stats::Running);
            q.clear();
            q.extend_from_slice(&pass.out);
        }
        // min_i Q_i per row; its gradient -1/n split among tied minima, as
        // JAX's min reduction.
        let mut loss = B::Scalar::zero();
        let mut log_prob_sum = B::Scalar::zero();
        for j in 0..n {
            let (lo, _) = min_max(self.q.iter().map(|q| q[j]));
            let lp = self.sample.log_prob[j];
            loss += alpha * lp - lo;
            log_prob_sum += lp;
        }
        self.action_grad.resize(n * ad, B::Scalar::zero());
        self.action_grad.fill(B::Scalar::zero());
        self.grad_q.resize(n, B::Scalar::zero());
        self.input_grad.resize(n * w, B::Scalar::zero());
        for i in 0..self.critics.len() {
            let mut any = false;
            for j in 0..n {
                let (lo, _) = min_max(self.q.iter().map(|q| q[j]));
                let ties = self.q.iter().filter(|q| q[j] == lo).count();
                self.grad_q[j] = if self.q[i][j] == lo {
                    any = true;
                    -inv_n / B::Scalar::of(ties as f64)
                } else {
                    B::Scalar::zero()
                };
            }
            if any {
                self.critics[i].backward(
                    b,
                    &mut self.critic_passes[i],
                    &self.grad_q,
                    false,
                    Some(&mut self.input_grad),
                );
                add_action_columns(&self.input_grad, (od, ad), n, &mut self.action_grad);
            }
        }
        self.grad_log_prob.resize(n, B::Scalar::zero());
        self.grad_log_prob.fill(alpha * inv_n);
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
        self.actor.step(b);
        ((loss * inv_n).f64(), -(log_prob_sum * inv_n).f64())
    }

    /// Acts on one observation with the actor's running statistics.
    fn act_with(&mut self, obs: &[f32], temperature: B::Scalar, action: &mut [f32]) {
        to_scalar(obs, &mut self.obs);
        self.actor.forward(
            &self.backend,
            &mut self.act_pass,
            &self.obs,
            1,
            Stats::Running,
        );
        tanh_normal::forward_clipped(
            &self.act_pass.out,
            &self.act_noise,
            self.action_dim,
            temperature,
            self.config.log_std_range,
            &mut self.act_sample,
        );
        for (a, &s) in action.iter_mut().zip(&self.act_sample.action) {
            *a = s.f32().clamp(-1.0, 1.0);
        }
    }

    /// Critics, actor, temperature and the step counter as at construction,
    /// drawn from `rng`.
    fn reinitialise(&mut self, rng: &mut Xoshiro256PlusPlus) {
        let (critic_specs, actor_specs) = Self::specs(&self.config, self.obs_dim, self.action_dim);
        for net in &mut self.critics {
            let v = init_values(&critic_specs, rng);
            net.reinit(&self.backend, &v);
        }
        let v = init_values(&actor_specs, rng);
        self.actor.reinit(&self.backend, &v);
        if let Some(o) = &mut self.optimistic {
            o.net.reinit(&self.backend, &v);
            o.core.adjusters.reset();
        }
        self.log_alpha = Self::initial_log_alpha(&self.config);
        self.updates = 0;
    }
}

/// The smallest and largest of a non-empty sequence.
fn min_max<T: Real>(mut xs: impl Iterator<Item = T>) -> (T, T) {
    let first = xs.next().expect("at least one critic");
    xs.fold((first, first), |(lo, hi), x| {
        (if x < lo { x } else { lo }, if x > hi { x } else { hi })
    })
}

impl<B: Backend> Agent for CrossQ<B> {
    fn name(&self) -> &'static str {
        "crossq"
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn batch_size(&self) -> usize {
        self.config.common.batch_size
    }

    /// pi's sample, or with optimism pi_o's at `f_sigma` times its std
    /// (DAC's Algorithm 1, line 3).
    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        fill_noise(&mut self.rng, &mut self.act_noise);
        let Some(o) = &mut self.optimistic else {
            return self.act_with(obs, B::Scalar::one(), action);
        };
        to_scalar(obs, &mut self.obs);
        o.net
            .forward(&self.backend, &mut o.act_pass, &self.obs, 1, Stats::Running);
        let f_sigma = o.core.f_sigma();
        tanh_normal::forward_clipped(
            &o.act_pass.out,
            &self.act_noise,
            self.action_dim,
            f_sigma,
            self.config.log_std_range,
            &mut o.core.act_sample,
        );
        for (a, &s) in action.iter_mut().zip(&o.core.act_sample.action) {
            *a = s.f32().clamp(-1.0, 1.0);
        }
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.act_with(obs, B::Scalar::zero(), action);
    }

    fn update(&mut self, batch: &Batch) -> &UpdateMetrics {
        let mut critic_noise = std::mem::take(&mut self.noise);
        fill_noise(&mut self.rng, &mut critic_noise);
        let mut actor_noise = std::mem::take(&mut self.actor_noise);
        if self.actor_steps_next() {
            actor_noise.resize(critic_noise.len(), B::Scalar::zero());
            fill_noise(&mut self.rng, &mut actor_noise);
            if let Some(o) = &mut self.optimistic {
                o.core.noise.resize(critic_noise.len(), B::Scalar::zero());
                fill_noise(&mut self.rng, &mut o.core.noise);
            }
        }
        self.update_with_noise(batch, &critic_noise, &actor_noise);
        self.noise = critic_noise;
        self.actor_noise = actor_noise;
        &self.metrics
    }

    /// Everything as at construction (CrossQ's recipe has no resets; this
    /// serves a config that asks for them). [`ResetInit::Rerun`] also
    /// rewinds the noise stream.
    fn reset(&mut self, init: ResetInit, step: u64) {
        let mut rng = init_rng(self.seed, init, step);
        self.reinitialise(&mut rng);
        if init.rewinds_noise() {
            self.rng = super::noise_rng(self.seed, NOISE_SALT);
        }
    }

    fn export_state(&self) -> AgentState {
        let mut state = AgentState::default();
        state.meta.algo = self.name().to_string();
        let b = &self.backend;
        for (i, net) in self.critics.iter().enumerate() {
            net.export(
                b,
                &format!("critic{i}"),
                &mut state.tensors,
                &mut state.meta,
            );
        }
        self.actor
            .export(b, "actor", &mut state.tensors, &mut state.meta);
        if let Some(o) = &self.optimistic {
            o.net
                .export(b, "optimistic", &mut state.tensors, &mut state.meta);
            o.core.adjusters.export(&mut state.meta);
        }
        state
            .meta
            .scalars
            .insert("log_alpha".into(), self.log_alpha);
        state
            .meta
            .optimizer_steps
            .insert("updates".into(), self.updates);
        state.meta.rngs.insert("noise".into(), self.rng.clone());
        state
    }

    fn import_state(&mut self, state: &AgentState) -> Result<(), StateError> {
        state.meta.expect_algo(self.name())?;
        let b = &self.backend;
        for (i, net) in self.critics.iter_mut().enumerate() {
            net.import(b, &format!("critic{i}"), &state.tensors, &state.meta)?;
        }
        self.actor.import(b, "actor", &state.tensors, &state.meta)?;
        if let Some(o) = &mut self.optimistic {
            o.net.import(b, "optimistic", &state.tensors, &state.meta)?;
            o.core.adjusters.import(&state.meta)?;
        }
        self.log_alpha = state.meta.scalar("log_alpha")?;
        self.updates = state.meta.steps("updates")?;
        self.rng = state.meta.rng("noise")?;
        Ok(())
    }
}
