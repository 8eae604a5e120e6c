//! [`Critic`]: the critic ensemble with its Polyak-averaged target copy.

use super::Model;
use super::params::to_scalar;
use super::rows::join_rows;
use crate::backend::{Backend, MlpSpec};
use crate::config::CommonConfig;
use crate::init::{OutputInit, RELU_GAIN, init_mlp};
use crate::losses;
use crate::optim::AdamHyper;
use crate::real::{One, Real, Zero};
use crate::replay::Batch;
use crate::state::{AgentMeta, StateError, TensorMap};

/// [`Critic::spec_for`], without a backend (the memory footprint's).
pub(crate) fn critic_spec(
    config: &CommonConfig,
    obs_dim: usize,
    action_dim: usize,
    outputs: usize,
) -> MlpSpec {
    let (k, input) = (config.num_critics, obs_dim + action_dim);
    match config.critic_bronet {
        Some(b) => MlpSpec::bronet(k, input, b.width, b.blocks, outputs),
        None => MlpSpec {
            output: outputs,
            ..critic_mlp(
                obs_dim,
                action_dim,
                &config.critic_hidden,
                k,
                config.critic_layer_norm,
            )
        },
    }
}

/// [`Critic::spec`], without a backend.
fn critic_mlp(
    obs_dim: usize,
    action_dim: usize,
    hidden: &[usize],
    k: usize,
    layer_norm: bool,
) -> MlpSpec {
    MlpSpec {
        ensemble: k,
        input: obs_dim + action_dim,
        hidden: hidden.to_vec(),
        output: 1,
        layer_norm,
        residual: false,
        output_bias: true,
    }
}

/// The critic ensemble Q(s, a) of k members, computed as one batched call,
/// with its Polyak-averaged target copy.
pub struct Critic<B: Backend> {
    /// Parameters and optimiser.
    pub model: Model<B>,
    /// The target critic's parameters.
    pub target: B::Params,
    /// Shape (input = obs_dim + action_dim, output 1).
    pub spec: MlpSpec,
    /// Last online output `[k, batch]`.
    pub q: Vec<B::Scalar>,
    /// Last target output `[k, batch]`.
    pub q_target: Vec<B::Scalar>,
    /// Incoming gradient for the next VJP `[k, batch]`.
    pub grad_q: Vec<B::Scalar>,
    /// Gradient with respect to the action, `[batch, action_dim]`.
    pub(crate) action_grad: Vec<B::Scalar>,
    tape: B::Tape,
    target_tape: B::Tape,
    input: Vec<B::Scalar>,
    batch_action: Vec<B::Scalar>,
    probe: Probe<B>,
    obs_dim: usize,
}

/// What [`Critic::probe_action_grad`] needs, apart from the training tape.
struct Probe<B: Backend> {
    tape: B::Tape,
    input: Vec<B::Scalar>,
    grad_q: Vec<B::Scalar>,
}

impl<B: Backend> Critic<B> {
    /// The ensemble's MLP shape.
    pub fn spec(
        obs_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        k: usize,
        layer_norm: bool,
    ) -> MlpSpec {
        critic_mlp(obs_dim, action_dim, hidden, k, layer_norm)
    }

    /// The ensemble's shape under `config` with `outputs` outputs per
    /// member (1, or BRO's quantiles): the MLP of `critic_hidden`, or a
    /// BroNet of `critic_bronet`.
    pub(crate) fn spec_for(
        config: &CommonConfig,
        obs_dim: usize,
        action_dim: usize,
        outputs: usize,
    ) -> MlpSpec {
        critic_spec(config, obs_dim, action_dim, outputs)
    }

    /// Initial parameters: orthogonal with gain sqrt(2) everywhere, members
    /// drawn independently.
    pub(crate) fn init_values<R: rand::Rng + ?Sized>(
        spec: &MlpSpec,
        rng: &mut R,
    ) -> Vec<B::Scalar> {
        init_mlp(spec, OutputInit::Gain(RELU_GAIN), rng)
    }

    /// A critic whose target starts equal to it.
    pub fn new(
        backend: &B,
        spec: MlpSpec,
        obs_dim: usize,
        values: &[B::Scalar],
        hyper: AdamHyper,
    ) -> Self {
        let probe = Probe {
            tape: backend.new_tape(&spec),
            input: Vec::new(),
            grad_q: Vec::new(),
        };
        Self {
            model: Model::new(backend, &spec, values, hyper),
            target: backend.params_from_host(&spec, values),
            tape: backend.new_tape(&spec),
            target_tape: backend.new_tape(&spec),
            spec,
            q: Vec::new(),
            q_target: Vec::new(),
            grad_q: Vec::new(),
            action_grad: Vec::new(),
            input: Vec::new(),
            batch_action: Vec::new(),
            probe,
            obs_dim,
        }
    }

    /// At one state-action pair, on a tape of its own (acting leaves the
    /// training state alone): the bound `Q_mu + beta Q_sigma` of the online
    /// members and its gradient with respect to the action, written into
    /// `action_grad` `[action_dim]` (OAC's exploration).
    pub(crate) fn probe_action_grad(
        &mut self,
        backend: &B,
        obs: &[f32],
        action: &[B::Scalar],
        beta: B::Scalar,
        action_grad: &mut [B::Scalar],
    ) -> B::Scalar {
        let (o, k) = (self.obs_dim, self.members());
        let p = &mut self.probe;
        to_scalar(obs, &mut p.input);
        p.input.extend_from_slice(action);
        let q = backend.mlp_forward(&self.model.params, &p.input, 1, &mut p.tape);
        p.grad_q.resize(k, B::Scalar::zero());
        let bound = losses::bound_mean(q, k, 1, beta, B::Scalar::one(), &mut p.grad_q);
        let w = p.input.len();
        backend.mlp_backward_input_cols(
            &self.model.params,
            &mut p.tape,
            &p.grad_q,
            o..w,
            action_grad,
        );
        bound
    }

    /// Eq. 1's regression: `sum_i mean_j (Q_i(s_j, a_j) - y_j)^2` on the
    /// replayed (s, a), the gradient through Q only written into the
    /// model's gradient. Returns `(loss, mean Q_mu, mean Q_sigma)`.
    pub fn regress(&mut self, backend: &B, batch: &Batch, y: &[B::Scalar]) -> (f64, f64, f64) {
        let k = self.members();
        let mut action = std::mem::take(&mut self.batch_action);
        to_scalar(&batch.action, &mut action);
        self.forward(backend, &batch.obs, &action);
        self.batch_action = action;
        let loss = losses::critic_loss(&self.q, y, k, &mut self.grad_q);
        self.backward_to_params(backend);
        let (mut q_mean, mut q_spread) = (0.0, 0.0);
        for j in 0..batch.size {
            let (m, s) = losses::ensemble_stats(&self.q, k, batch.size, j);
            q_mean += m.f64();
            q_spread += s.f64();
        }
        let n = batch.size as f64;
        (loss.f64(), q_mean / n, q_spread / n)
    }

    /// Re-initialisation as in [`Self::new`]: online and target parameters
    /// become `values`, the Adam state is fresh.
    pub(crate) fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
        self.model.reinit(backend, values);
        self.target = backend.params_from_host(&self.spec, values);
    }

    /// Number of members k.
    pub fn members(&self) -> usize {
        self.spec.ensemble
    }

    fn fill_input(&mut self, obs: &[f32], action: &[B::Scalar]) -> usize {
        let (o, w) = (self.obs_dim, self.spec.input);
        let a = w - o;
        let batch = obs.len() / o;
        join_rows(obs, action, (o, a), batch, &mut self.input);
        batch
    }

    /// Online Q(s, a) into `self.q`, recording the tape.
    pub fn forward(&mut self, backend: &B, obs: &[f32], action: &[B::Scalar]) {
        let batch = self.fill_input(obs, action);
        let out = backend.mlp_forward(&self.model.params, &self.input, batch, &mut self.tape);
        self.q.clear();
        self.q.extend_from_slice(out);
        self.grad_q.resize(out.len(), B::Scalar::zero());
    }

    /// Target Q_t(s, a) into `self.q_target`.
    pub fn forward_target(&mut self, backend: &B, obs: &[f32], action: &[B::Scalar]) {
        let batch = self.fill_input(obs, action);
        let out = backend.mlp_forward(&self.target, &self.input, batch, &mut self.target_tape);
        self.q_target.clear();
        self.q_target.extend_from_slice(out);
    }

    /// VJP of the last [`Self::forward`] along `self.grad_q` into the
    /// parameter gradient.
    pub fn backward_to_params(&mut self, backend: &B) {
        backend.mlp_backward(
            &self.model.params,
            &mut self.tape,
            &self.grad_q,
            Some(&mut self.model.grads),
            None,
        );
    }

    /// VJP of the last [`Self::forward`] along `self.grad_q` into
    /// `self.action_grad` only (the critic is fixed inside actor losses).
    pub(crate) fn backward_to_action(&mut self, backend: &B) {
        let (o, w) = (self.obs_dim, self.spec.input);
        let batch = self.input.len() / w;
        self.action_grad.resize(batch * (w - o), B::Scalar::zero());
        backend.mlp_backward_input_cols(
            &self.model.params,
            &mut self.tape,
            &self.grad_q,
            o..w,
            &mut self.action_grad,
        );
    }

    /// Adds the critic (`critic.*`) and its target (`critic_target.*`) to a snapshot.
    pub fn export(&self, backend: &B, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        self.model
            .export_with_target(backend, "critic", &self.target, tensors, meta);
    }

    /// Restores what [`Self::export`] wrote.
    pub fn import(
        &mut self,
        backend: &B,
        tensors: &TensorMap,
        meta: &AgentMeta,
    ) -> Result<(), StateError> {
        self.target = self
            .model
            .import_with_target(backend, "critic", tensors, meta)?;
        Ok(())
    }

    /// Polyak step of the target towards the online critic.
    pub fn update_target(&mut self, backend: &B, rate: f64) {
        backend.polyak(&self.model.params, &mut self.target, B::Scalar::of(rate));
    }
}
