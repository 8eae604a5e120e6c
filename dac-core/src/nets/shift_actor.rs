//! BRO's optimistic actor (`DualTanhPolicy` of the released code): not a
//! second policy but a network that shifts the conservative mean. It reads
//! `concat(s, mu_c(s))` and outputs `shift(s)` through a bias-free head
//! (orthogonal, gain 0.01, so the shift starts near 0); the policy is
//! `tanh(N(mu_c + shift, m * std_c))` with pi_c's std at temperature 1 and
//! `m = 0.75`. mu_c and std_c are constants here: no gradient reaches pi_c.
//! Source: BRO's `jaxrl/networks/policies.py:18-45` (docs/references.md,
//! BRO §1).

use super::Model;
use crate::backend::{Backend, MlpSpec};
use crate::init::{OutputInit, init_mlp};
use crate::optim::AdamHyper;
use crate::real::{Float, One, Real, Zero};

/// A base Normal for one observation, `[action_dim]` each: the mean and
/// the (unscaled) standard deviation.
#[derive(Clone, Copy, Debug)]
pub struct BaseNormal<'a, T> {
    /// mu.
    pub mean: &'a [T],
    /// sigma.
    pub std: &'a [T],
}

/// The mean-shift network with its optimiser and buffers.
pub struct ShiftActor<B: Backend> {
    /// Parameters and optimiser.
    pub model: Model<B>,
    /// Shape (input obs + |A|, output |A|, head bias held at zero).
    pub spec: MlpSpec,
    /// Last training shift `[batch, dim]`.
    pub shift: Vec<B::Scalar>,
    /// Last training action `tanh(u)` `[batch, dim]`.
    pub action: Vec<B::Scalar>,
    tape: B::Tape,
    act_tape: B::Tape,
    input: Vec<B::Scalar>,
    act_input: Vec<B::Scalar>,
    grad_out: Vec<B::Scalar>,
    obs_dim: usize,
}

impl<B: Backend> ShiftActor<B> {
    /// A BroNet of `width` and `blocks` from `concat(obs, mu_c)` to the shift.
    pub fn spec(obs_dim: usize, action_dim: usize, width: usize, blocks: usize) -> MlpSpec {
        MlpSpec {
            output_bias: false,
            ..MlpSpec::bronet(1, obs_dim + action_dim, width, blocks, action_dim)
        }
    }

    /// Initial parameters: orthogonal gain sqrt(2) in the trunk, `head_gain`
    /// (BRO: 0.01) on the head; biases zero.
    pub(crate) fn init_values<R: rand::Rng + ?Sized>(
        spec: &MlpSpec,
        head_gain: f64,
        rng: &mut R,
    ) -> Vec<B::Scalar> {
        init_mlp(spec, OutputInit::Gain(head_gain), rng)
    }

    /// A shift actor with the given initial parameters.
    pub fn new(backend: &B, spec: MlpSpec, values: &[B::Scalar], hyper: AdamHyper) -> Self {
        let obs_dim = spec.input - spec.output;
        Self {
            model: Model::new(backend, &spec, values, hyper),
            tape: backend.new_tape(&spec),
            act_tape: backend.new_tape(&spec),
            spec,
            shift: Vec::new(),
            action: Vec::new(),
            input: Vec::new(),
            act_input: Vec::new(),
            grad_out: Vec::new(),
            obs_dim,
        }
    }

    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.spec.output
    }

    /// Writes `concat(obs_j, mean_j)` rows into `input`.
    fn fill_input(
        obs_dim: usize,
        dim: usize,
        obs: &[f32],
        mean: &[B::Scalar],
        input: &mut Vec<B::Scalar>,
    ) {
        let w = obs_dim + dim;
        let batch = obs.len() / obs_dim;
        input.resize(batch * w, B::Scalar::zero());
        for (j, row) in input.chunks_exact_mut(w).enumerate() {
            for (d, &s) in row[..obs_dim]
                .iter_mut()
                .zip(&obs[j * obs_dim..(j + 1) * obs_dim])
            {
                *d = B::Scalar::of_f32(s);
            }
            row[obs_dim..].copy_from_slice(&mean[j * dim..(j + 1) * dim]);
        }
    }

    /// `a = tanh(mu_c + shift + multiplier * std_c * noise)` for a batch,
    /// into `self.action` (and the shift into `self.shift`), recording the
    /// tape for [`Self::backward`].
    pub fn forward(
        &mut self,
        backend: &B,
        obs: &[f32],
        mean_c: &[B::Scalar],
        std_c: &[B::Scalar],
        noise: &[B::Scalar],
        multiplier: B::Scalar,
    ) {
        let dim = self.action_dim();
        Self::fill_input(self.obs_dim, dim, obs, mean_c, &mut self.input);
        let batch = obs.len() / self.obs_dim;
        let out = backend.mlp_forward(&self.model.params, &self.input, batch, &mut self.tape);
        self.shift.clear();
        self.shift.extend_from_slice(out);
        self.action.resize(out.len(), B::Scalar::zero());
        for i in 0..out.len() {
            let u = mean_c[i] + out[i] + multiplier * std_c[i] * noise[i];
            self.action[i] = u.tanh();
        }
    }

    /// VJP of the last [`Self::forward`] into `self.model.grads`, from the
    /// loss's gradient with respect to the action (through the tanh) and a
    /// direct gradient with respect to the shift (the KL term).
    pub fn backward(&mut self, backend: &B, grad_action: &[B::Scalar], grad_shift: &[B::Scalar]) {
        self.grad_out.clear();
        self.grad_out.extend(
            grad_action
                .iter()
                .zip(&self.action)
                .zip(grad_shift)
                .map(|((&g, &a), &d)| g * (B::Scalar::one() - a * a) + d),
        );
        backend.mlp_backward(
            &self.model.params,
            &mut self.tape,
            &self.grad_out,
            Some(&mut self.model.grads),
            None,
        );
    }

    /// Acts on one observation (its own tape): `tanh(mu_c + shift +
    /// multiplier * std_c * noise)`, clipped to [-1, 1], around pi_c's base
    /// Normal `conservative` at that observation.
    pub fn act(
        &mut self,
        backend: &B,
        obs: &[f32],
        conservative: BaseNormal<'_, B::Scalar>,
        noise: &[B::Scalar],
        multiplier: B::Scalar,
        action: &mut [f32],
    ) {
        let BaseNormal {
            mean: mean_c,
            std: std_c,
        } = conservative;
        let dim = self.action_dim();
        Self::fill_input(self.obs_dim, dim, obs, mean_c, &mut self.act_input);
        let out = backend.mlp_forward(&self.model.params, &self.act_input, 1, &mut self.act_tape);
        for (i, a) in action.iter_mut().enumerate() {
            let u = mean_c[i] + out[i] + multiplier * std_c[i] * noise[i];
            *a = u.tanh().f32().clamp(-1.0, 1.0);
        }
    }
}
