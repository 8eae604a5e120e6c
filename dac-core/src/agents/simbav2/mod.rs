//! SimbaV2 (Lee et al., *Hyperspherical Normalization for Scalable Deep
//! Reinforcement Learning*, 2025), as its released code runs it
//! (github.com/dojeon-ai/SimbaV2, `scale_rl/agents/simbaV2`): SAC with
//! hyperspherical actor and critics ([`HyperNet`]), a categorical critic
//! ([`crate::losses::categorical`]) and learning rates decaying linearly.
//!
//! One update, in `_update_simbav2_networks`' order:
//! 1. actor: `mean(alpha log pi(a|s) - Q(s, a))`, `a ~ pi(.|s)`, `Q` the
//!    critic's expected value (with clipped double Q the smaller of two);
//!    Adam; the actor's weights back onto the sphere;
//! 2. temperature: `alpha (H - H*)` with the actor's entropy estimate;
//! 3. critic, with the actor and temperature just updated: `a' ~ pi(.|s')`,
//!    the target critic's distribution at `(s', a')` (with clipped double Q,
//!    that of the target member with the smaller value) shifted to
//!    `r + gamma mask (v - alpha log pi(a'|s'))`, projected onto the bins,
//!    and the cross-entropy against the critic's (summed over the members);
//!    Adam; the weights back onto the sphere;
//! 4. target critic: Polyak with rate 0.005 on every parameter.

mod config;
mod optimistic;
mod steps;

pub use config::{HyperSize, SimbaV2Config};
use optimistic::Optimistic;

use rand_xoshiro::Xoshiro256PlusPlus;

use super::{
    Agent, AlgoMetrics, DacMetrics, OptimisticStep, Temperature, UpdateMetrics, fill_noise,
    init_rng, noise_rng,
};
use crate::backend::Backend;
use crate::config::{Checked, ResetInit};
use crate::init::orthogonal;
use crate::losses::{self, categorical};
use crate::nets::{HyperNet, HyperPass, HyperShape, to_scalar};
use crate::optim::{AdamHyper, ScalarAdam};
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::state::{AgentState, StateError};
use crate::tanh_normal::TanhNormalBatch;

/// The noise-stream salt of SimbaV2.
const NOISE_SALT: u64 = 0x5_1B42;

/// The initial dense weights of `shape`: each `[in, out]` kernel flax's
/// `orthogonal(column_axis=0)`, then every column onto the unit sphere, as
/// `_init_simbav2_networks` projects them; zero biases.
fn init_values<T: Real>(shape: &HyperShape, rng: &mut Xoshiro256PlusPlus) -> Vec<Vec<T>> {
    shape
        .dense_specs()
        .iter()
        .map(|s| {
            let (rows, cols) = (s.input, s.output);
            let q = orthogonal(cols, rows, rng);
            let mut v = vec![T::zero(); s.num_params()];
            for j in 0..cols {
                let norm = (0..rows)
                    .map(|i| q[j * rows + i] * q[j * rows + i])
                    .sum::<f64>()
                    .sqrt();
                for i in 0..rows {
                    v[i * cols + j] = T::of(q[j * rows + i] / norm.max(1e-8));
                }
            }
            v
        })
        .collect()
}

/// One critic with its target copy and their passes.
struct Member<B: Backend> {
    net: HyperNet<B>,
    target: HyperNet<B>,
    pass: HyperPass<B>,
    target_pass: HyperPass<B>,
    log_probs: Vec<B::Scalar>,
    probs: Vec<B::Scalar>,
    value: Vec<B::Scalar>,
    grad: Vec<B::Scalar>,
}

impl<B: Backend> Member<B> {
    /// The critic at `input` (`n` rows): its logits, then their softmax over
    /// `support` and the expected value into the member's buffers.
    fn evaluate(&mut self, b: &B, input: &[B::Scalar], n: usize, support: &[B::Scalar]) {
        self.net.forward(b, &mut self.pass, input, n);
        self.read_distribution(false, support);
    }

    /// [`Self::evaluate`] through the target copy (the TD target's).
    fn evaluate_target(&mut self, b: &B, input: &[B::Scalar], n: usize, support: &[B::Scalar]) {
        self.target.forward(b, &mut self.target_pass, input, n);
        self.read_distribution(true, support);
    }

    /// Log-probabilities, probabilities and expected value of the online
    /// (or with `target` the target) pass's logits.
    fn read_distribution(&mut self, target: bool, support: &[B::Scalar]) {
        let logits = if target {
            &self.target_pass.out
        } else {
            &self.pass.out
        };
        categorical::softmax_value(
            logits,
            support,
            &mut self.log_probs,
            &mut self.probs,
            &mut self.value,
        );
    }
}

/// SimbaV2's agent.
pub struct SimbaV2<B: Backend> {
    backend: B,
    config: SimbaV2Config,
    obs_dim: usize,
    action_dim: usize,
    /// The Tanh-Normal actor: observation to (mean, raw log-std).
    pub actor: HyperNet<B>,
    members: Vec<Member<B>>,
    /// log(alpha) with its Adam.
    pub log_alpha: ScalarAdam,
    /// DAC's optimistic actor, with optimism (`dac-simbav2`).
    optimistic: Option<Optimistic<B>>,
    optimistic_step: OptimisticStep,
    target_entropy: f64,
    support: Vec<B::Scalar>,
    seed: u64,
    rng: Xoshiro256PlusPlus,
    updates: u64,
    actor_pass: HyperPass<B>,
    act_pass: HyperPass<B>,
    sample: TanhNormalBatch<B::Scalar>,
    act_sample: TanhNormalBatch<B::Scalar>,
    input: Vec<B::Scalar>,
    obs: Vec<B::Scalar>,
    input_grad: Vec<B::Scalar>,
    action_grad: Vec<B::Scalar>,
    grad_log_prob: Vec<B::Scalar>,
    grad_head: Vec<B::Scalar>,
    scale: Vec<B::Scalar>,
    entropy_term: Vec<B::Scalar>,
    next_probs: Vec<B::Scalar>,
    projected: Vec<B::Scalar>,
    actor_noise: Vec<B::Scalar>,
    critic_noise: Vec<B::Scalar>,
    act_noise: Vec<B::Scalar>,
    metrics: UpdateMetrics,
}

impl<B: Backend> SimbaV2<B> {
    /// SimbaV2 for the given sizes; `seed` fixes the initial parameters
    /// (actor, then each critic, its target a copy) and the noise stream.
    pub fn new(
        backend: B,
        config: Checked<SimbaV2Config>,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Self {
        let config = config.into_inner();
        let hyper = AdamHyper {
            lr: config.learning_rate(0),
            ..AdamHyper::NETWORK
        };
        let mut rng = init_rng(seed, ResetInit::Initial, 0);
        let ashape = config.actor_shape(obs_dim, action_dim);
        let v = init_values(&ashape, &mut rng);
        let actor = HyperNet::new(&backend, ashape.clone(), &v, hyper);
        // pi_o starts as pi_c (the paper's phi_0 = eta_0).
        let optimistic = config.optimism.clone().map(|o| {
            let net = HyperNet::new(&backend, ashape, &v, hyper);
            Optimistic::new(&backend, net, o, action_dim)
        });
        let cshape = config.critic_shape(obs_dim, action_dim);
        let count = if config.clipped_double_q { 2 } else { 1 };
        let members = (0..count)
            .map(|_| {
                let v = init_values(&cshape, &mut rng);
                let net = HyperNet::new(&backend, cshape.clone(), &v, hyper);
                let target = HyperNet::new(&backend, cshape.clone(), &v, hyper);
                Member {
                    pass: net.new_pass(&backend),
                    target_pass: target.new_pass(&backend),
                    net,
                    target,
                    log_probs: Vec::new(),
                    probs: Vec::new(),
                    value: Vec::new(),
                    grad: Vec::new(),
                }
            })
            .collect();
        let mut support = Vec::new();
        categorical::bin_values(-config.g_max, config.g_max, config.bins, &mut support);
        Self {
            actor_pass: actor.new_pass(&backend),
            act_pass: actor.new_pass(&backend),
            log_alpha: Self::initial_log_alpha(&config),
            optimistic,
            optimistic_step: OptimisticStep::default(),
            target_entropy: -config.common.target_entropy_per_dim * action_dim as f64,
            support,
            seed,
            rng: noise_rng(seed, NOISE_SALT),
            updates: 0,
            sample: TanhNormalBatch::default(),
            act_sample: TanhNormalBatch::default(),
            input: Vec::new(),
            obs: Vec::new(),
            input_grad: Vec::new(),
            action_grad: Vec::new(),
            grad_log_prob: Vec::new(),
            grad_head: Vec::new(),
            scale: Vec::new(),
            entropy_term: Vec::new(),
            next_probs: Vec::new(),
            projected: Vec::new(),
            actor_noise: Vec::new(),
            critic_noise: Vec::new(),
            act_noise: vec![B::Scalar::zero(); action_dim],
            metrics: UpdateMetrics::default(),
            actor,
            members,
            backend,
            config,
            obs_dim,
            action_dim,
        }
    }

    fn initial_log_alpha(config: &SimbaV2Config) -> ScalarAdam {
        let hyper = AdamHyper {
            lr: config.learning_rate(0),
            ..AdamHyper::NETWORK
        };
        ScalarAdam::new(config.common.init_temperature.ln(), hyper)
    }

    /// The temperature alpha.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.value.exp()
    }

    /// Critic `i` and its target (0, or 0 and 1 with clipped double Q).
    pub fn critic(&self, i: usize) -> (&HyperNet<B>, &HyperNet<B>) {
        (&self.members[i].net, &self.members[i].target)
    }

    /// Per row, the member whose value is smaller (the first on a tie, as
    /// `argmin` and `jnp.minimum`'s selection).
    fn smaller(&self, row: usize) -> usize {
        match &self.members[..] {
            [a, b] if b.value[row] < a.value[row] => 1,
            _ => 0,
        }
    }

    /// One update with the given standard-normal draws `[batch, action_dim]`
    /// for the actor's `a` and the critic's `a'`. [`Agent::update`] draws
    /// them from the agent's stream; this entry lets a test feed another
    /// implementation's draws.
    pub fn update_with_noise(
        &mut self,
        batch: &Batch,
        actor_noise: &[B::Scalar],
        critic_noise: &[B::Scalar],
    ) -> &UpdateMetrics {
        let lr = self.config.learning_rate(self.updates);
        let (actor_loss, entropy) = self.actor_step(batch, actor_noise, lr);
        // The temperature, with the schedule's rate.
        self.log_alpha.hyper.lr = lr;
        let (_, grad) =
            losses::temperature_loss(self.log_alpha.value, entropy, self.target_entropy);
        self.log_alpha.step(grad);
        self.optimistic_update(batch, lr);
        let (critic_loss, q_mean, q_spread) = self.critic_step(batch, critic_noise, lr);
        let tau = self.config.common.polyak;
        for m in &mut self.members {
            m.target.polyak_from(&self.backend, &m.net, tau);
        }
        self.updates += 1;
        self.metrics = UpdateMetrics {
            critic_loss,
            actor_loss,
            q_mean,
            q_spread,
            own: self.own_metrics(entropy),
        };
        &self.metrics
    }

    /// SAC's temperature, and with optimism DAC's quantities.
    fn own_metrics(&mut self, entropy: f64) -> AlgoMetrics {
        let temperature = Temperature {
            entropy,
            alpha: self.alpha(),
        };
        match &self.optimistic {
            None => AlgoMetrics::Soft(temperature),
            Some(o) => AlgoMetrics::Dac(DacMetrics {
                temperature,
                beta_ub: o.core.adjusters.beta(),
                optimistic: Some(
                    self.optimistic_step
                        .copied_into(self.metrics.take_kl_buffer()),
                ),
            }),
        }
    }

    fn act_with(&mut self, obs: &[f32], temperature: B::Scalar, action: &mut [f32]) {
        to_scalar(obs, &mut self.obs);
        self.actor
            .forward(&self.backend, &mut self.act_pass, &self.obs, 1);
        self.backend.tanh_normal_forward(
            &self.act_pass.out,
            &self.act_noise,
            self.action_dim,
            temperature,
            &mut self.act_sample,
        );
        for (a, &s) in action.iter_mut().zip(&self.act_sample.action) {
            *a = s.f32().clamp(-1.0, 1.0);
        }
    }
}

impl<B: Backend> Agent for SimbaV2<B> {
    fn name(&self) -> &'static str {
        "simbav2"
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

    /// pi's sample, or with optimism pi_o's at `f_sigma` times its std.
    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        fill_noise(&mut self.rng, &mut self.act_noise);
        let Some(o) = &mut self.optimistic else {
            return self.act_with(obs, B::Scalar::one(), action);
        };
        to_scalar(obs, &mut self.obs);
        o.net.forward(&self.backend, &mut o.act_pass, &self.obs, 1);
        let f_sigma = o.core.f_sigma();
        self.backend.tanh_normal_forward(
            &o.act_pass.out,
            &self.act_noise,
            self.action_dim,
            f_sigma,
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
        let n = batch.size * self.action_dim;
        let (mut a, mut c) = (
            std::mem::take(&mut self.actor_noise),
            std::mem::take(&mut self.critic_noise),
        );
        a.resize(n, B::Scalar::zero());
        c.resize(n, B::Scalar::zero());
        fill_noise(&mut self.rng, &mut a);
        fill_noise(&mut self.rng, &mut c);
        if let Some(o) = &mut self.optimistic {
            o.core.noise.resize(n, B::Scalar::zero());
            fill_noise(&mut self.rng, &mut o.core.noise);
        }
        self.update_with_noise(batch, &a, &c);
        (self.actor_noise, self.critic_noise) = (a, c);
        &self.metrics
    }

    /// Everything as at construction, the schedule's count included.
    /// [`ResetInit::Rerun`] also rewinds the noise stream.
    fn reset(&mut self, init: ResetInit, step: u64) {
        let mut rng = init_rng(self.seed, init, step);
        let v = init_values(&self.actor.shape, &mut rng);
        self.actor.reinit(&self.backend, &v);
        if let Some(o) = &mut self.optimistic {
            o.net.reinit(&self.backend, &v);
            o.core.adjusters = o.core.config.adjusters();
        }
        for m in &mut self.members {
            let v = init_values(&m.net.shape, &mut rng);
            m.net.reinit(&self.backend, &v);
            m.target.reinit(&self.backend, &v);
        }
        self.log_alpha = Self::initial_log_alpha(&self.config);
        self.updates = 0;
        if init.rewinds_noise() {
            self.rng = noise_rng(self.seed, NOISE_SALT);
        }
    }

    fn export_state(&self) -> AgentState {
        let mut state = AgentState::default();
        state.meta.algo = self.name().to_string();
        let b = &self.backend;
        self.actor
            .export(b, "actor", &mut state.tensors, &mut state.meta);
        if let Some(o) = &self.optimistic {
            o.net
                .export(b, "optimistic", &mut state.tensors, &mut state.meta);
            o.core.adjusters.export(&mut state.meta);
        }
        for (i, m) in self.members.iter().enumerate() {
            m.net.export(
                b,
                &format!("critic{i}"),
                &mut state.tensors,
                &mut state.meta,
            );
            m.target.export(
                b,
                &format!("critic{i}_target"),
                &mut state.tensors,
                &mut state.meta,
            );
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
        self.actor.import(b, "actor", &state.tensors, &state.meta)?;
        if let Some(o) = &mut self.optimistic {
            o.net.import(b, "optimistic", &state.tensors, &state.meta)?;
            o.core.adjusters.import(&state.meta)?;
        }
        for (i, m) in self.members.iter_mut().enumerate() {
            m.net
                .import(b, &format!("critic{i}"), &state.tensors, &state.meta)?;
            m.target
                .import(b, &format!("critic{i}_target"), &state.tensors, &state.meta)?;
        }
        self.log_alpha = state.meta.scalar("log_alpha")?;
        self.updates = state.meta.steps("updates")?;
        self.rng = state.meta.rng("noise")?;
        Ok(())
    }
}
