//! [`Actor`]: the Tanh-Normal actor of the soft agents.

use super::Model;
use super::params::to_scalar;
use crate::backend::{Backend, MlpSpec};
use crate::config::CommonConfig;
use crate::init::{OutputInit, RELU_GAIN, init_mlp};
use crate::optim::AdamHyper;
use crate::real::{Real, Zero};
use crate::tanh_normal::{HeadGrads, TanhNormalBatch};

/// [`Actor::spec_for`], without a backend (the memory footprint's).
pub(crate) fn actor_spec(config: &CommonConfig, obs_dim: usize, action_dim: usize) -> MlpSpec {
    match config.actor_bronet {
        Some(b) => MlpSpec::bronet(1, obs_dim, b.width, b.blocks, 2 * action_dim),
        None => actor_mlp(obs_dim, action_dim, &config.actor_hidden),
    }
}

/// [`Actor::spec`], without a backend.
fn actor_mlp(obs_dim: usize, action_dim: usize, hidden: &[usize]) -> MlpSpec {
    MlpSpec {
        ensemble: 1,
        input: obs_dim,
        hidden: hidden.to_vec(),
        output: 2 * action_dim,
        layer_norm: false,
        residual: false,
        output_bias: true,
    }
}

/// A Tanh-Normal actor: MLP from observation to (mean, raw log-std).
pub struct Actor<B: Backend> {
    /// Parameters and optimiser.
    pub model: Model<B>,
    /// Shape of the MLP (output = 2 * action_dim).
    pub spec: MlpSpec,
    /// The last training-batch sample and what its VJP needs.
    pub sample: TanhNormalBatch<B::Scalar>,
    tape: B::Tape,
    act_tape: B::Tape,
    act_sample: TanhNormalBatch<B::Scalar>,
    obs: Vec<B::Scalar>,
    act_obs: Vec<B::Scalar>,
    grad_head: Vec<B::Scalar>,
}

impl<B: Backend> Actor<B> {
    /// The actor's MLP shape.
    pub fn spec(obs_dim: usize, action_dim: usize, hidden: &[usize]) -> MlpSpec {
        actor_mlp(obs_dim, action_dim, hidden)
    }

    /// The actor's shape under `config`: the MLP of `actor_hidden`, or a
    /// BroNet of `actor_bronet`.
    pub(crate) fn spec_for(config: &CommonConfig, obs_dim: usize, action_dim: usize) -> MlpSpec {
        actor_spec(config, obs_dim, action_dim)
    }

    /// Initial parameters: orthogonal, gain sqrt(2) for hidden layers and
    /// the mean head, 1.0 for the log-std head.
    pub(crate) fn init_values<R: rand::Rng + ?Sized>(
        spec: &MlpSpec,
        rng: &mut R,
    ) -> Vec<B::Scalar> {
        init_mlp(
            spec,
            OutputInit::TwoHeads {
                mean_gain: RELU_GAIN,
                log_std_gain: 1.0,
            },
            rng,
        )
    }

    /// An actor with the given initial parameters.
    pub fn new(backend: &B, spec: MlpSpec, values: &[B::Scalar], hyper: AdamHyper) -> Self {
        Self {
            model: Model::new(backend, &spec, values, hyper),
            tape: backend.new_tape(&spec),
            act_tape: backend.new_tape(&spec),
            spec,
            sample: TanhNormalBatch::default(),
            act_sample: TanhNormalBatch::default(),
            obs: Vec::new(),
            act_obs: Vec::new(),
            grad_head: Vec::new(),
        }
    }

    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.spec.output / 2
    }

    /// Samples `a = tanh(mean + temperature * std * noise)` for a batch of
    /// observations into `self.sample`, recording the tape for [`Self::backward`].
    pub fn forward(
        &mut self,
        backend: &B,
        obs: &[f32],
        noise: &[B::Scalar],
        temperature: B::Scalar,
    ) {
        to_scalar(obs, &mut self.obs);
        let batch = obs.len() / self.spec.input;
        let head = backend.mlp_forward(&self.model.params, &self.obs, batch, &mut self.tape);
        backend.tanh_normal_forward(
            head,
            noise,
            self.spec.output / 2,
            temperature,
            &mut self.sample,
        );
    }

    /// VJP of the last [`Self::forward`] into `self.model.grads`.
    pub fn backward(&mut self, backend: &B, grads: HeadGrads<'_, B::Scalar>) {
        self.grad_head
            .resize(self.sample.batch * self.spec.output, B::Scalar::zero());
        backend.tanh_normal_backward(&self.sample, grads, &mut self.grad_head);
        backend.mlp_backward(
            &self.model.params,
            &mut self.tape,
            &self.grad_head,
            Some(&mut self.model.grads),
            None,
        );
    }

    /// The sample of the last [`Self::act`] (mean, std, action, ...).
    pub fn last_act(&self) -> &TanhNormalBatch<B::Scalar> {
        &self.act_sample
    }

    /// Acts on one observation (its own tape, so training state is untouched).
    /// `temperature = 0` gives the deterministic `tanh(mean)`.
    pub fn act(
        &mut self,
        backend: &B,
        obs: &[f32],
        noise: &[B::Scalar],
        temperature: B::Scalar,
        action: &mut [f32],
    ) {
        to_scalar(obs, &mut self.act_obs);
        let head = backend.mlp_forward(&self.model.params, &self.act_obs, 1, &mut self.act_tape);
        backend.tanh_normal_forward(
            head,
            noise,
            self.spec.output / 2,
            temperature,
            &mut self.act_sample,
        );
        for (a, &s) in action.iter_mut().zip(&self.act_sample.action) {
            *a = s.f32().clamp(-1.0, 1.0);
        }
    }
}
