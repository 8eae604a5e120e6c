//! The networks the agents are made of: a model with its Adam state, the
//! Tanh-Normal actor, and the critic ensemble with its target copy. Each owns
//! its tapes and host buffers, sized on first use, so an update allocates
//! nothing after warm-up. BRO's mean-shift actor is [`shift_actor`].

pub mod shift_actor;

pub use shift_actor::{BaseNormal, ShiftActor};

use crate::backend::{Backend, MlpSpec};
use crate::config::CommonConfig;
use crate::init::{OutputInit, RELU_GAIN, init_mlp};
use crate::losses;
use crate::optim::AdamHyper;
use crate::real::{Float, One, Real, Zero};
use crate::replay::Batch;
use crate::state::{AgentMeta, StateError, Tensor, TensorData, TensorMap, get_f64};
use crate::tanh_normal::{HeadGrads, TanhNormalBatch};

/// Parameters bundled with their gradient buffer and Adam state.
pub struct Model<B: Backend> {
    /// Current parameters.
    pub params: B::Params,
    /// Gradient written by the last VJP.
    pub grads: B::Params,
    m: B::Params,
    v: B::Params,
    steps: u64,
    hyper: AdamHyper,
}

impl<B: Backend> Model<B> {
    /// A model from canonical-layout values, with a fresh Adam state.
    pub fn new(backend: &B, spec: &MlpSpec, values: &[B::Scalar], hyper: AdamHyper) -> Self {
        let params = backend.params_from_host(spec, values);
        Self {
            grads: backend.zeros_like(&params),
            m: backend.zeros_like(&params),
            v: backend.zeros_like(&params),
            params,
            steps: 0,
            hyper,
        }
    }

    /// One Adam step along `self.grads`.
    pub fn step(&mut self, backend: &B) {
        self.steps += 1;
        backend.adam_step(
            &mut self.params,
            &self.grads,
            &mut self.m,
            &mut self.v,
            &self.hyper,
            self.steps,
        );
    }

    /// Forgets the Adam moments and step count.
    pub fn reset_optimizer(&mut self, backend: &B) {
        backend.fill_zero(&mut self.m);
        backend.fill_zero(&mut self.v);
        self.steps = 0;
    }

    /// Adam steps taken since the last reset.
    pub fn optimizer_steps(&self) -> u64 {
        self.steps
    }

    /// Re-initialisation: the parameters become `values` and the Adam state
    /// is fresh, as in [`Self::new`].
    pub fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
        self.load(backend, values);
        self.reset_optimizer(backend);
    }

    /// Replaces the parameters with canonical-layout `values`.
    pub fn load(&mut self, backend: &B, values: &[B::Scalar]) {
        let spec = backend.spec(&self.params).clone();
        self.params = backend.params_from_host(&spec, values);
    }

    /// The parameters in canonical layout.
    pub fn to_host(&self, backend: &B) -> Vec<B::Scalar> {
        let mut out = vec![B::Scalar::zero(); backend.spec(&self.params).num_params()];
        backend.params_to_host(&self.params, &mut out);
        out
    }

    /// Adds the parameters (`{name}.{tensor}`), Adam moments
    /// (`{name}.adam_m.{tensor}`, `{name}.adam_v.{tensor}`) and step count to
    /// a snapshot.
    pub fn export(&self, backend: &B, name: &str, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        export_params(backend, &self.params, name, tensors);
        export_params(backend, &self.m, &format!("{name}.adam_m"), tensors);
        export_params(backend, &self.v, &format!("{name}.adam_v"), tensors);
        meta.optimizer_steps.insert(name.to_string(), self.steps);
    }

    /// Restores what [`Self::export`] wrote, checking every name and shape.
    pub fn import(
        &mut self,
        backend: &B,
        name: &str,
        tensors: &TensorMap,
        meta: &AgentMeta,
    ) -> Result<(), StateError> {
        let spec = backend.spec(&self.params).clone();
        let params = import_params(backend, &spec, name, tensors)?;
        let m = import_params(backend, &spec, &format!("{name}.adam_m"), tensors)?;
        let v = import_params(backend, &spec, &format!("{name}.adam_v"), tensors)?;
        self.steps = meta.steps(name)?;
        (self.params, self.m, self.v) = (params, m, v);
        Ok(())
    }

    /// [`Self::export`] plus a target copy of the parameters as
    /// `{name}_target.{tensor}` (the critic's and TD3's actor's targets).
    pub fn export_with_target(
        &self,
        backend: &B,
        name: &str,
        target: &B::Params,
        tensors: &mut TensorMap,
        meta: &mut AgentMeta,
    ) {
        self.export(backend, name, tensors, meta);
        export_params(backend, target, &format!("{name}_target"), tensors);
    }

    /// Restores what [`Self::export_with_target`] wrote; returns the target.
    pub fn import_with_target(
        &mut self,
        backend: &B,
        name: &str,
        tensors: &TensorMap,
        meta: &AgentMeta,
    ) -> Result<B::Params, StateError> {
        self.import(backend, name, tensors, meta)?;
        let spec = backend.spec(&self.params).clone();
        import_params(backend, &spec, &format!("{name}_target"), tensors)
    }

    /// The gradient in canonical layout.
    pub fn grads_to_host(&self, backend: &B) -> Vec<B::Scalar> {
        let mut out = vec![B::Scalar::zero(); backend.spec(&self.grads).num_params()];
        backend.params_to_host(&self.grads, &mut out);
        out
    }
}

/// Writes `params` as `{prefix}.{tensor}` entries in canonical layout (f64).
pub fn export_params<B: Backend>(
    backend: &B,
    params: &B::Params,
    prefix: &str,
    tensors: &mut TensorMap,
) {
    let spec = backend.spec(params);
    let mut flat = vec![B::Scalar::zero(); spec.num_params()];
    backend.params_to_host(params, &mut flat);
    for t in spec.tensors() {
        let data = flat[t.offset..t.offset + t.len()]
            .iter()
            .map(|x| x.f64())
            .collect();
        tensors.insert(
            format!("{prefix}.{}", t.name),
            Tensor {
                shape: t.shape.clone(),
                data: TensorData::F64(data),
            },
        );
    }
}

/// Reads `{prefix}.{tensor}` entries for `spec`, checking names and shapes.
pub fn import_params<B: Backend>(
    backend: &B,
    spec: &MlpSpec,
    prefix: &str,
    tensors: &TensorMap,
) -> Result<B::Params, StateError> {
    let mut flat = vec![B::Scalar::zero(); spec.num_params()];
    for t in spec.tensors() {
        let src = get_f64(tensors, &format!("{prefix}.{}", t.name), &t.shape)?;
        for (d, &x) in flat[t.offset..t.offset + t.len()].iter_mut().zip(src) {
            *d = B::Scalar::of(x);
        }
    }
    Ok(backend.params_from_host(spec, &flat))
}

fn to_scalar<T: Real>(src: &[f32], dst: &mut Vec<T>) {
    dst.resize(src.len(), T::zero());
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = T::of_f32(s);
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

    /// The actor's shape under `config`: the MLP of `actor_hidden`, or a
    /// BroNet of `actor_bronet`.
    pub fn spec_for(config: &CommonConfig, obs_dim: usize, action_dim: usize) -> MlpSpec {
        match config.actor_bronet {
            Some(b) => MlpSpec::bronet(1, obs_dim, b.width, b.blocks, 2 * action_dim),
            None => Self::spec(obs_dim, action_dim, &config.actor_hidden),
        }
    }

    /// Initial parameters: orthogonal, gain sqrt(2) for hidden layers and
    /// the mean head, 1.0 for the log-std head.
    pub fn init_values<R: rand::Rng + ?Sized>(spec: &MlpSpec, rng: &mut R) -> Vec<B::Scalar> {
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
    pub action_grad: Vec<B::Scalar>,
    tape: B::Tape,
    target_tape: B::Tape,
    input: Vec<B::Scalar>,
    input_grad: Vec<B::Scalar>,
    batch_action: Vec<B::Scalar>,
    probe: Probe<B>,
    obs_dim: usize,
}

/// What [`Critic::probe_action_grad`] needs, apart from the training tape.
struct Probe<B: Backend> {
    tape: B::Tape,
    input: Vec<B::Scalar>,
    input_grad: Vec<B::Scalar>,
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

    /// The ensemble's shape under `config` with `outputs` outputs per
    /// member (1, or BRO's quantiles): the MLP of `critic_hidden`, or a
    /// BroNet of `critic_bronet`.
    pub fn spec_for(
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
                ..Self::spec(
                    obs_dim,
                    action_dim,
                    &config.critic_hidden,
                    k,
                    config.critic_layer_norm,
                )
            },
        }
    }

    /// Initial parameters: orthogonal with gain sqrt(2) everywhere, members
    /// drawn independently.
    pub fn init_values<R: rand::Rng + ?Sized>(spec: &MlpSpec, rng: &mut R) -> Vec<B::Scalar> {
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
            input_grad: Vec::new(),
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
            input_grad: Vec::new(),
            batch_action: Vec::new(),
            probe,
            obs_dim,
        }
    }

    /// At one state-action pair, on a tape of its own (acting leaves the
    /// training state alone): the bound `Q_mu + beta Q_sigma` of the online
    /// members and its gradient with respect to the action, written into
    /// `action_grad` `[action_dim]` (OAC's exploration).
    pub fn probe_action_grad(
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
        p.input_grad.resize(p.input.len(), B::Scalar::zero());
        backend.mlp_backward(
            &self.model.params,
            &mut p.tape,
            &p.grad_q,
            None,
            Some(&mut p.input_grad),
        );
        action_grad.copy_from_slice(&p.input_grad[o..]);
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
    pub fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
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
        self.input.resize(batch * w, B::Scalar::zero());
        for (j, row) in self.input.chunks_exact_mut(w).enumerate() {
            for (d, &s) in row[..o].iter_mut().zip(&obs[j * o..(j + 1) * o]) {
                *d = B::Scalar::of_f32(s);
            }
            row[o..].copy_from_slice(&action[j * a..(j + 1) * a]);
        }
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
    pub fn backward_to_action(&mut self, backend: &B) {
        let (o, w) = (self.obs_dim, self.spec.input);
        let batch = self.input.len() / w;
        self.input_grad.resize(batch * w, B::Scalar::zero());
        backend.mlp_backward(
            &self.model.params,
            &mut self.tape,
            &self.grad_q,
            None,
            Some(&mut self.input_grad),
        );
        self.action_grad.resize(batch * (w - o), B::Scalar::zero());
        for (dst, row) in self
            .action_grad
            .chunks_exact_mut(w - o)
            .zip(self.input_grad.chunks_exact(w))
        {
            dst.copy_from_slice(&row[o..]);
        }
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
    pub fn init_values<R: rand::Rng + ?Sized>(spec: &MlpSpec, rng: &mut R) -> Vec<B::Scalar> {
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
    pub fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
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
