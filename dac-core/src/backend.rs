//! The tensor-backend interface: MLPs (optionally LayerNorm'd), ensembles of
//! them computed as one batched call, and the Tanh-Normal policy head, each
//! with a forward pass and a vector-Jacobian product (VJP).
//!
//! dac-core owns the losses and the chain rule between these modules; a
//! backend owns the heavy arithmetic. Activations cross module boundaries as
//! host row-major slices: they are small (batch x a few dozen columns), while
//! parameters, activations inside an MLP and optimiser moments stay in the
//! backend's own representation.
//!
//! # Parameter layout
//! Every backend converts to and from one canonical flat layout (see
//! [`MlpSpec::tensors`]) so that checkpoints, initialisation and cross-backend
//! tests do not depend on a backend's internal layout.

use std::ops::Range;

use crate::optim::AdamHyper;
use crate::real::Real;
use crate::tanh_normal::{self, TanhNormalBatch};

/// Shape of one MLP, or of an ensemble of `ensemble` MLPs of the same shape
/// with independent parameters that read the same input.
///
/// Each hidden layer is `Dense -> [LayerNorm] -> ReLU`; the output layer is a
/// plain `Dense`.
///
/// With `residual` the hidden layers form a BroNet (Nauman et al., 2024):
/// `h = ReLU(LN(Dense(x)))`, then per block `h <- h + LN(Dense(ReLU(LN(Dense(h)))))`,
/// then the output `Dense(h)`. Build one with [`MlpSpec::bronet`]: its
/// hidden list is `1 + 2 * blocks` equal widths with LayerNorm, hidden layer
/// `2b + 1` is block `b`'s first Dense and `2b + 2` its second (no ReLU,
/// followed by the identity skip). The canonical layout is the LN-MLP's, so
/// checkpoints, initialisation and the optimisers need nothing new.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MlpSpec {
    /// Number of members (1 for an actor, k for the critic ensemble).
    pub ensemble: usize,
    /// Input width.
    pub input: usize,
    /// Hidden widths, one per hidden layer.
    pub hidden: Vec<usize>,
    /// Output width.
    pub output: usize,
    /// LayerNorm (learnable scale and shift, epsilon [`LAYER_NORM_EPS`])
    /// before each hidden activation.
    pub layer_norm: bool,
    /// BroNet's residual blocks over the hidden layers (see above).
    #[serde(default)]
    pub residual: bool,
    /// Whether the output layer has a trainable bias. Without, the bias
    /// tensor stays in the layout but is held at zero: its gradient is
    /// always written as zero (BRO's shift head, `use_bias=False`).
    #[serde(default = "yes")]
    pub output_bias: bool,
}

fn yes() -> bool {
    true
}

/// LayerNorm's epsilon, as in the reference code (flax default 1e-6).
pub const LAYER_NORM_EPS: f64 = 1e-6;

/// One named tensor of the canonical parameter layout.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorInfo {
    /// Name, e.g. `layer0.weight`.
    pub name: String,
    /// Shape, leading dimension the ensemble member.
    pub shape: Vec<usize>,
    /// Offset in the flat parameter vector.
    pub offset: usize,
}

impl TensorInfo {
    /// Number of scalars.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// Whether the tensor is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl MlpSpec {
    /// A BroNet of `blocks` residual blocks of width `width` between a
    /// `width`-wide input layer and a `output`-wide head.
    pub fn bronet(
        ensemble: usize,
        input: usize,
        width: usize,
        blocks: usize,
        output: usize,
    ) -> Self {
        Self {
            ensemble,
            input,
            hidden: vec![width; 1 + 2 * blocks],
            output,
            layer_norm: true,
            residual: true,
            output_bias: true,
        }
    }

    /// Whether hidden layer `l` ends a residual block: no ReLU, and the
    /// residual stream (hidden layer `l - 2`'s output) is added to it.
    #[inline]
    pub fn is_block_end(&self, l: usize) -> bool {
        self.residual && l >= 2 && l.is_multiple_of(2)
    }

    /// Checks what the backends assume of a shape, naming what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.ensemble == 0 {
            return Err("MlpSpec: ensemble must be >= 1".into());
        }
        if self.residual {
            let h = &self.hidden;
            let ok = self.layer_norm && h.len() % 2 == 1 && h.iter().all(|&w| w == h[0] && w > 0);
            if !ok {
                return Err(format!(
                    "MlpSpec: a residual (BroNet) spec needs layer_norm and 1 + 2 * blocks \
                     equal hidden widths, got hidden = {h:?}, layer_norm = {}",
                    self.layer_norm
                ));
            }
        }
        Ok(())
    }

    /// Widths of every layer boundary: input, hidden..., output.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = Vec::with_capacity(self.hidden.len() + 2);
        w.push(self.input);
        w.extend_from_slice(&self.hidden);
        w.push(self.output);
        w
    }

    /// Number of dense layers (hidden layers plus the output layer).
    pub fn layers(&self) -> usize {
        self.hidden.len() + 1
    }

    /// The canonical flat layout. For each layer `l` in order:
    /// `layer{l}.weight` `[ensemble, in, out]` (row-major, so `y = x W + b`),
    /// `layer{l}.bias` `[ensemble, out]`, and for hidden layers with
    /// LayerNorm `layer{l}.ln_scale`, `layer{l}.ln_shift` `[ensemble, out]`.
    pub fn tensors(&self) -> Vec<TensorInfo> {
        let w = self.widths();
        let e = self.ensemble;
        let mut out = Vec::new();
        let mut offset = 0;
        let mut push = |name: String, shape: Vec<usize>| {
            let info = TensorInfo {
                name,
                shape,
                offset,
            };
            offset += info.len();
            out.push(info);
        };
        for l in 0..self.layers() {
            push(format!("layer{l}.weight"), vec![e, w[l], w[l + 1]]);
            push(format!("layer{l}.bias"), vec![e, w[l + 1]]);
            if self.layer_norm && l + 1 < self.layers() {
                push(format!("layer{l}.ln_scale"), vec![e, w[l + 1]]);
                push(format!("layer{l}.ln_shift"), vec![e, w[l + 1]]);
            }
        }
        out
    }

    /// Total number of scalars in the canonical layout (the sum of
    /// [`Self::tensors`]' lengths), counted without allocating: SimbaV2
    /// sizes its projection's scratch by it after every step.
    pub fn num_params(&self) -> usize {
        let mut fan_in = self.input;
        let mut per_member = 0;
        let outputs = self.hidden.iter().chain(std::iter::once(&self.output));
        for (l, &fan_out) in outputs.enumerate() {
            per_member += fan_in * fan_out + fan_out;
            if self.layer_norm && l < self.hidden.len() {
                per_member += 2 * fan_out;
            }
            fan_in = fan_out;
        }
        self.ensemble * per_member
    }

    /// [`Self::num_params`] counted in `u128` from the widths alone, so that
    /// the memory check can size a shape too large to allocate.
    pub(crate) fn parameter_count(&self) -> u128 {
        let w: Vec<u128> = self.widths().iter().map(|&x| x as u128).collect();
        let dense: u128 = w.windows(2).map(|p| p[0] * p[1] + p[1]).sum();
        let norm: u128 = if self.layer_norm {
            self.hidden.iter().map(|&h| 2 * h as u128).sum()
        } else {
            0
        };
        self.ensemble as u128 * (dense + norm)
    }

    /// Hidden units of all members: the activations one batch row keeps
    /// per pass.
    pub fn hidden_units(&self) -> u128 {
        self.ensemble as u128 * self.hidden.iter().map(|&h| h as u128).sum::<u128>()
    }

    /// Multiply-adds of one forward pass over `batch` rows (all members).
    pub fn forward_macs(&self, batch: usize) -> usize {
        let w = self.widths();
        self.ensemble * batch * w.windows(2).map(|p| p[0] * p[1]).sum::<usize>()
    }
}

/// A tensor backend: forward passes and VJPs of the modules DAC is built of,
/// plus the element-wise parameter updates (Adam, Polyak, copy).
///
/// Shapes are row-major. An MLP reads `input` `[batch, spec.input]`, shared
/// by every member, and writes `[ensemble, batch, spec.output]`.
pub trait Backend: Send + Sync + 'static {
    /// Scalar type of all computation.
    type Scalar: Real;
    /// Parameters of one [`MlpSpec`] (also used for gradients and Adam moments).
    type Params: Send;
    /// Activations saved by one forward pass for its VJP, plus scratch; sized
    /// on first use for a batch size and reused afterwards without allocating.
    type Tape: Send;

    /// Short name, e.g. `faer`.
    fn name(&self) -> &'static str;

    /// Parameters from the canonical flat layout ([`MlpSpec::tensors`]).
    fn params_from_host(&self, spec: &MlpSpec, values: &[Self::Scalar]) -> Self::Params;
    /// Writes parameters in the canonical flat layout into `out`
    /// (`out.len() == spec.num_params()`).
    fn params_to_host(&self, params: &Self::Params, out: &mut [Self::Scalar]);
    /// Overwrites `params` with canonical-layout `values` of the same
    /// shape. The default builds new parameters; a backend that can writes
    /// in place, so that a per-step rewrite (SimbaV2's weight projection)
    /// allocates nothing.
    fn params_load_host(&self, params: &mut Self::Params, values: &[Self::Scalar]) {
        let spec = self.spec(params).clone();
        *params = self.params_from_host(&spec, values);
    }
    /// The shape these parameters were made for.
    fn spec<'a>(&self, params: &'a Self::Params) -> &'a MlpSpec;
    /// Zero-valued parameters of the same shape (gradient or moment buffers).
    fn zeros_like(&self, params: &Self::Params) -> Self::Params;

    /// An empty tape for `spec`.
    fn new_tape(&self, spec: &MlpSpec) -> Self::Tape;

    /// Forward pass; records what the VJP needs in `tape` and returns the
    /// output `[ensemble, batch, output]` (owned by the tape).
    fn mlp_forward<'t>(
        &self,
        params: &Self::Params,
        input: &[Self::Scalar],
        batch: usize,
        tape: &'t mut Self::Tape,
    ) -> &'t [Self::Scalar];

    /// The output of the last forward pass recorded in `tape`, as
    /// [`Self::mlp_forward`] returned it: for a caller that reads it again
    /// later (a layer-by-layer net's backward) without keeping a copy.
    fn tape_output<'t>(&self, tape: &'t Self::Tape) -> &'t [Self::Scalar];

    /// VJP of the last forward pass recorded in `tape`, with incoming gradient
    /// `grad_output` `[ensemble, batch, output]`. Writes (overwrites) the
    /// parameter gradient into `param_grads` and the input gradient, summed
    /// over members, into `input_grad` `[batch, input]`; either may be skipped.
    fn mlp_backward(
        &self,
        params: &Self::Params,
        tape: &mut Self::Tape,
        grad_output: &[Self::Scalar],
        param_grads: Option<&mut Self::Params>,
        input_grad: Option<&mut [Self::Scalar]>,
    );

    /// VJP of the last forward pass recorded in `tape` to the input alone,
    /// and only to its columns `cols`: writes the members' summed gradient
    /// with respect to `input[:, cols]` into `input_grad`
    /// `[batch, cols.len()]`. An actor's loss needs the critic's gradient
    /// with respect to the action, the last columns of the critic's input,
    /// and nothing else, so a backend may skip the other columns' products.
    /// The default runs [`Self::mlp_backward`] into a full input gradient
    /// (allocating it) and copies the columns out.
    fn mlp_backward_input_cols(
        &self,
        params: &Self::Params,
        tape: &mut Self::Tape,
        grad_output: &[Self::Scalar],
        cols: Range<usize>,
        input_grad: &mut [Self::Scalar],
    ) {
        let spec = self.spec(params);
        let (width, per_row) = (spec.input, (spec.ensemble * spec.output).max(1));
        let batch = grad_output.len() / per_row;
        assert!(
            cols.end <= width,
            "mlp_backward_input_cols: cols past the input"
        );
        assert_eq!(
            input_grad.len(),
            batch * cols.len(),
            "mlp_backward_input_cols: input_grad length"
        );
        if cols.is_empty() {
            return;
        }
        let mut full = vec![<Self::Scalar as crate::real::Zero>::zero(); batch * width];
        self.mlp_backward(params, tape, grad_output, None, Some(&mut full));
        for (dst, row) in input_grad
            .chunks_exact_mut(cols.len())
            .zip(full.chunks_exact(width))
        {
            dst.copy_from_slice(&row[cols.clone()]);
        }
    }

    /// One Adam step (bias-corrected, step count `t >= 1`) on every scalar.
    fn adam_step(
        &self,
        params: &mut Self::Params,
        grads: &Self::Params,
        m: &mut Self::Params,
        v: &mut Self::Params,
        hyper: &AdamHyper,
        t: u64,
    );

    /// `target <- rate * source + (1 - rate) * target`; `rate = 1` is a hard copy.
    fn polyak(&self, source: &Self::Params, target: &mut Self::Params, rate: Self::Scalar);

    /// Sets every scalar to zero (resets Adam moments).
    fn fill_zero(&self, params: &mut Self::Params);

    /// Tanh-Normal head: reads the actor output `head` `[batch, 2 * dim]`
    /// (mean, then raw log-std) and standard-normal `noise` `[batch, dim]`,
    /// `dim` the action dimension,
    /// writes the reparameterised sample at std multiplier `temperature`
    /// into `out`. A backend may override this with a fused kernel.
    fn tanh_normal_forward(
        &self,
        head: &[Self::Scalar],
        noise: &[Self::Scalar],
        dim: usize,
        temperature: Self::Scalar,
        out: &mut TanhNormalBatch<Self::Scalar>,
    ) {
        tanh_normal::forward(head, noise, dim, temperature, out);
    }

    /// VJP of the Tanh-Normal head: gradients with respect to the action,
    /// log-prob, mean and log-std (each optional-by-zero) into `grad_head`
    /// `[batch, 2 * dim]`.
    fn tanh_normal_backward(
        &self,
        sample: &TanhNormalBatch<Self::Scalar>,
        grads: tanh_normal::HeadGrads<'_, Self::Scalar>,
        grad_head: &mut [Self::Scalar],
    ) {
        tanh_normal::backward(sample, grads, grad_head);
    }
}

#[cfg(test)]
mod tests {
    use super::{MlpSpec, TensorInfo};

    /// The allocation-free count is the tensors' total, with and without
    /// LayerNorm, hidden layers and members.
    #[test]
    fn num_params_is_the_sum_of_the_tensors() {
        let mut specs = vec![
            MlpSpec::bronet(2, 7, 16, 1, 4),
            MlpSpec::bronet(1, 5, 8, 2, 3),
        ];
        for (ensemble, hidden, layer_norm) in [
            (1, vec![], false),
            (2, vec![5], true),
            (3, vec![4, 6], false),
            (10, vec![256, 256], true),
        ] {
            let mut s = MlpSpec::bronet(1, 3, 4, 1, 2);
            (s.ensemble, s.input, s.hidden, s.output) = (ensemble, 9, hidden, 2);
            (s.layer_norm, s.residual) = (layer_norm, false);
            specs.push(s);
        }
        for s in specs {
            let total: usize = s.tensors().iter().map(TensorInfo::len).sum();
            assert_eq!(s.num_params(), total, "{s:?}");
        }
    }
}
