//! [`DetActor`]: TD3's deterministic tanh actor with its target copy.

use super::Model;
use super::params::to_scalar;
use crate::backend::{Backend, MlpSpec};
use crate::init::{OutputInit, RELU_GAIN, init_mlp};
use crate::optim::AdamHyper;
use crate::real::{Float, One, Real};
use crate::state::{AgentMeta, StateError, TensorMap};

/// A deterministic tanh actor `a = tanh(mu(s))` (TD3, ND-TOP) with its
/// Polyak-averaged target copy.
pub struct DetActor<B: Backend> {
    /// Parameters and optimiser.
    pub model: Model<B>,
    /// The target actor's parameters.
    pub target: B::Params,
    /// Shape of the MLP (output = action_dim).
    pub spec: MlpSpec,
    /// Last online action `[batch, action_dim]`, in (-1, 1).
    pub action: Vec<B::Scalar>,
    /// Last target action `[batch, action_dim]`.
    pub target_action: Vec<B::Scalar>,
    tape: B::Tape,
    target_tape: B::Tape,
    act_tape: B::Tape,
    obs: Vec<B::Scalar>,
    grad_out: Vec<B::Scalar>,
}

impl<B: Backend> DetActor<B> {
    /// The actor's MLP shape.
    pub fn spec(obs_dim: usize, action_dim: usize, hidden: &[usize]) -> MlpSpec {
        MlpSpec {
            ensemble: 1,
            input: obs_dim,
            hidden: hidden.to_vec(),
            output: action_dim,
            layer_norm: false,
            residual: false,
            output_bias: true,
        }
    }

    /// Initial parameters: orthogonal with gain sqrt(2) everywhere, the
    /// output layer included (the JaxRL scheme of every baseline).
    pub(crate) fn init_values<R: rand::Rng + ?Sized>(
        spec: &MlpSpec,
        rng: &mut R,
    ) -> Vec<B::Scalar> {
        init_mlp(spec, OutputInit::Gain(RELU_GAIN), rng)
    }

    /// An actor whose target starts equal to it.
    pub fn new(backend: &B, spec: MlpSpec, values: &[B::Scalar], hyper: AdamHyper) -> Self {
        Self {
            model: Model::new(backend, &spec, values, hyper),
            target: backend.params_from_host(&spec, values),
            tape: backend.new_tape(&spec),
            target_tape: backend.new_tape(&spec),
            act_tape: backend.new_tape(&spec),
            spec,
            action: Vec::new(),
            target_action: Vec::new(),
            obs: Vec::new(),
            grad_out: Vec::new(),
        }
    }

    /// Re-initialisation as in [`Self::new`].
    pub(crate) fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
        self.model.reinit(backend, values);
        self.target = backend.params_from_host(&self.spec, values);
    }

    /// Online `tanh(mu(s))` for a batch into `self.action`, recording the tape.
    pub fn forward(&mut self, backend: &B, obs: &[f32]) {
        to_scalar(obs, &mut self.obs);
        let batch = obs.len() / self.spec.input;
        let out = backend.mlp_forward(&self.model.params, &self.obs, batch, &mut self.tape);
        self.action.clear();
        self.action.extend(out.iter().map(|x| x.tanh()));
    }

    /// Target `tanh(mu_t(s))` into `self.target_action`.
    pub fn forward_target(&mut self, backend: &B, obs: &[f32]) {
        to_scalar(obs, &mut self.obs);
        let batch = obs.len() / self.spec.input;
        let out = backend.mlp_forward(&self.target, &self.obs, batch, &mut self.target_tape);
        self.target_action.clear();
        self.target_action.extend(out.iter().map(|x| x.tanh()));
    }

    /// VJP of the last [`Self::forward`] along `grad_action` (through the
    /// tanh, `d tanh(x) = 1 - tanh(x)^2`) into `self.model.grads`.
    pub fn backward(&mut self, backend: &B, grad_action: &[B::Scalar]) {
        self.grad_out.clear();
        self.grad_out.extend(
            grad_action
                .iter()
                .zip(&self.action)
                .map(|(&g, &a)| g * (B::Scalar::one() - a * a)),
        );
        backend.mlp_backward(
            &self.model.params,
            &mut self.tape,
            &self.grad_out,
            Some(&mut self.model.grads),
            None,
        );
    }

    /// `tanh(mu(s))` for one observation (its own tape).
    pub fn act(&mut self, backend: &B, obs: &[f32], action: &mut [f32]) {
        let mut buf = std::mem::take(&mut self.obs);
        to_scalar(obs, &mut buf);
        let out = backend.mlp_forward(&self.model.params, &buf, 1, &mut self.act_tape);
        for (a, &x) in action.iter_mut().zip(out) {
            *a = x.tanh().f32();
        }
        self.obs = buf;
    }

    /// Polyak step of the target towards the online actor.
    pub fn update_target(&mut self, backend: &B, rate: f64) {
        backend.polyak(&self.model.params, &mut self.target, B::Scalar::of(rate));
    }

    /// Adds the actor (`actor.*`) and its target (`actor_target.*`) to a snapshot.
    pub fn export(&self, backend: &B, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        self.model
            .export_with_target(backend, "actor", &self.target, tensors, meta);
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
            .import_with_target(backend, "actor", tensors, meta)?;
        Ok(())
    }
}
