//! [`BrnNet`]: CrossQ's batch-renormalised MLP (github.com/adityab/CrossQ,
//! `sbx/sac/policies.py`, `Critic` and `Actor` with `use_batch_norm`):
//! `BRN(x)`, then per hidden layer `Dense -> ReLU -> BRN`, then the output
//! `Dense`. The dense layers run on the backend, one single-layer MLP each;
//! the renormalisation and ReLU between them run here on host rows (they
//! are element-wise), with the chain rule between the pieces.

use super::Model;
use super::batch_renorm::{BatchRenorm, RenormHyper, RenormTape, Stats};
use crate::backend::{Backend, MlpSpec};
use crate::optim::{AdamHyper, adam_update};
use crate::real::{Real, Zero};
use crate::state::{AgentMeta, StateError, Tensor, TensorData, TensorMap, get_f64};

/// A batch-renormalised MLP: `input -> hidden... -> output` widths, one
/// [`BatchRenorm`] before every dense layer.
pub struct BrnNet<B: Backend> {
    /// The dense layers, each a one-layer MLP with its Adam state.
    pub dense: Vec<Model<B>>,
    /// The renormalisation before each dense layer.
    pub norms: Vec<BatchRenorm<B::Scalar>>,
    adam: Vec<NormAdam<B::Scalar>>,
    adam_steps: u64,
    hyper: AdamHyper,
}

/// Gradients and Adam moments of one norm's scale and bias.
#[derive(Clone, Debug)]
struct NormAdam<T> {
    grad_scale: Vec<T>,
    grad_bias: Vec<T>,
    m_scale: Vec<T>,
    v_scale: Vec<T>,
    m_bias: Vec<T>,
    v_bias: Vec<T>,
}

impl<T: Real> NormAdam<T> {
    fn new(f: usize) -> Self {
        let z = vec![T::zero(); f];
        Self {
            grad_scale: z.clone(),
            grad_bias: z.clone(),
            m_scale: z.clone(),
            v_scale: z.clone(),
            m_bias: z.clone(),
            v_bias: z,
        }
    }
}

/// One forward pass's tapes and buffers through a [`BrnNet`] (a net keeps
/// one per use, e.g. the training batch and single-observation acting),
/// sized on first use.
pub struct BrnPass<B: Backend> {
    rows: usize,
    tapes: Vec<B::Tape>,
    norm_tapes: Vec<RenormTape<B::Scalar>>,
    /// The input of each dense layer (its norm's output).
    normed: Vec<Vec<B::Scalar>>,
    /// Each hidden layer's ReLU output (its norm's input).
    hidden: Vec<Vec<B::Scalar>>,
    /// The output `[rows, output]`.
    pub out: Vec<B::Scalar>,
    grad: Vec<B::Scalar>,
    grad_next: Vec<B::Scalar>,
}

/// The one-layer MLPs of widths `input, hidden..., output`.
pub fn dense_specs(input: usize, hidden: &[usize], output: usize) -> Vec<MlpSpec> {
    let mut widths = vec![input];
    widths.extend_from_slice(hidden);
    widths.push(output);
    widths
        .windows(2)
        .map(|w| MlpSpec {
            ensemble: 1,
            input: w[0],
            hidden: vec![],
            output: w[1],
            layer_norm: false,
            residual: false,
            output_bias: true,
        })
        .collect()
}

impl<B: Backend> BrnNet<B> {
    /// A net of these dense layers with initial `values` (one canonical
    /// vector per layer) and fresh norms.
    pub fn new(
        backend: &B,
        specs: &[MlpSpec],
        values: &[Vec<B::Scalar>],
        renorm: RenormHyper,
        hyper: AdamHyper,
    ) -> Self {
        let dense = specs
            .iter()
            .zip(values)
            .map(|(s, v)| Model::new(backend, s, v, hyper))
            .collect();
        let norms: Vec<_> = specs
            .iter()
            .map(|s| BatchRenorm::new(s.input, renorm))
            .collect();
        let adam = specs.iter().map(|s| NormAdam::new(s.input)).collect();
        Self {
            dense,
            norms,
            adam,
            adam_steps: 0,
            hyper,
        }
    }

    /// An empty pass for this net.
    pub fn new_pass(&self, backend: &B) -> BrnPass<B> {
        let n = self.dense.len();
        BrnPass {
            rows: 0,
            tapes: self
                .dense
                .iter()
                .map(|m| backend.new_tape(backend.spec(&m.params)))
                .collect(),
            norm_tapes: (0..n).map(|_| RenormTape::default()).collect(),
            normed: vec![Vec::new(); n],
            hidden: vec![Vec::new(); n - 1],
            out: Vec::new(),
            grad: Vec::new(),
            grad_next: Vec::new(),
        }
    }

    fn width(&self, backend: &B, layer: usize) -> usize {
        backend.spec(&self.dense[layer].params).output
    }

    /// Forward pass of `rows` rows of `input` into `pass.out`; with the
    /// statistics `stats` names.
    pub fn forward(
        &mut self,
        backend: &B,
        pass: &mut BrnPass<B>,
        input: &[B::Scalar],
        rows: usize,
        stats: Stats,
    ) {
        let n = self.dense.len();
        pass.rows = rows;
        pass.normed[0].resize(input.len(), B::Scalar::zero());
        self.norms[0].forward(
            input,
            rows,
            stats,
            &mut pass.norm_tapes[0],
            &mut pass.normed[0],
        );
        for l in 0..n {
            let z = backend.mlp_forward(
                &self.dense[l].params,
                &pass.normed[l],
                rows,
                &mut pass.tapes[l],
            );
            if l + 1 == n {
                pass.out.clear();
                pass.out.extend_from_slice(z);
                break;
            }
            let h = &mut pass.hidden[l];
            h.resize(z.len(), B::Scalar::zero());
            for (h, &z) in h.iter_mut().zip(z) {
                *h = if z > B::Scalar::zero() {
                    z
                } else {
                    B::Scalar::zero()
                };
            }
            pass.normed[l + 1].resize(z.len(), B::Scalar::zero());
            self.norms[l + 1].forward(
                &pass.hidden[l],
                rows,
                stats,
                &mut pass.norm_tapes[l + 1],
                &mut pass.normed[l + 1],
            );
        }
    }

    /// VJP of `pass`'s forward for `grad_out` `[rows, output]`. With
    /// `param_grads` it writes every layer's gradient (the dense layers'
    /// into their models, the norms' beside them) for [`Self::step`];
    /// `input_grad` `[rows, input]`, when given, receives the input gradient.
    pub fn backward(
        &mut self,
        backend: &B,
        pass: &mut BrnPass<B>,
        grad_out: &[B::Scalar],
        param_grads: bool,
        input_grad: Option<&mut [B::Scalar]>,
    ) {
        let n = self.dense.len();
        pass.grad.clear();
        pass.grad.extend_from_slice(grad_out);
        for l in (0..n).rev() {
            let inputs = backend.spec(&self.dense[l].params).input;
            pass.grad_next.resize(pass.rows * inputs, B::Scalar::zero());
            let model = &mut self.dense[l];
            let grads = if param_grads {
                Some(&mut model.grads)
            } else {
                None
            };
            backend.mlp_backward(
                &model.params,
                &mut pass.tapes[l],
                &pass.grad,
                grads,
                Some(&mut pass.grad_next),
            );
            // Through the norm: into pass.grad, the norm's input gradient.
            pass.grad.resize(pass.rows * inputs, B::Scalar::zero());
            let a = &mut self.adam[l];
            self.norms[l].backward(
                &mut pass.norm_tapes[l],
                &pass.grad_next,
                &mut pass.grad,
                &mut a.grad_scale,
                &mut a.grad_bias,
            );
            if l > 0 {
                // Through the ReLU of the hidden layer before.
                for (g, &h) in pass.grad.iter_mut().zip(&pass.hidden[l - 1]) {
                    if h <= B::Scalar::zero() {
                        *g = B::Scalar::zero();
                    }
                }
            }
        }
        if let Some(out) = input_grad {
            out.copy_from_slice(&pass.grad);
        }
    }

    /// One Adam step of every layer along the last [`Self::backward`]'s
    /// gradients.
    pub fn step(&mut self, backend: &B) {
        for m in &mut self.dense {
            m.step(backend);
        }
        self.adam_steps += 1;
        let t = self.adam_steps;
        for (norm, a) in self.norms.iter_mut().zip(&mut self.adam) {
            adam_update(
                &mut norm.scale,
                &a.grad_scale,
                &mut a.m_scale,
                &mut a.v_scale,
                &self.hyper,
                t,
            );
            adam_update(
                &mut norm.bias,
                &a.grad_bias,
                &mut a.m_bias,
                &mut a.v_bias,
                &self.hyper,
                t,
            );
        }
    }

    /// The scale and bias gradients of norm `layer` from the last
    /// [`Self::backward`] with parameter gradients.
    pub fn norm_grads(&self, layer: usize) -> (&[B::Scalar], &[B::Scalar]) {
        let a = &self.adam[layer];
        (&a.grad_scale, &a.grad_bias)
    }

    /// Output width.
    pub fn output(&self, backend: &B) -> usize {
        self.width(backend, self.dense.len() - 1)
    }

    /// New parameters `values` (one per dense layer), fresh norms and Adam.
    pub fn reinit(&mut self, backend: &B, values: &[Vec<B::Scalar>]) {
        for (m, v) in self.dense.iter_mut().zip(values) {
            m.reinit(backend, v);
        }
        for (norm, a) in self.norms.iter_mut().zip(&mut self.adam) {
            *norm = BatchRenorm::new(norm.features(), norm.hyper);
            *a = NormAdam::new(norm.features());
        }
        self.adam_steps = 0;
    }

    /// Adds every layer (`{name}.dense{l}.*`, `{name}.norm{l}.*`: scale,
    /// bias, running statistics, Adam moments) and the counters to a snapshot.
    pub fn export(&self, backend: &B, name: &str, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        for (l, m) in self.dense.iter().enumerate() {
            m.export(backend, &format!("{name}.dense{l}"), tensors, meta);
        }
        for (l, (norm, a)) in self.norms.iter().zip(&self.adam).enumerate() {
            let p = format!("{name}.norm{l}");
            for (key, v) in norm_vectors(norm, a) {
                let data = v.iter().map(|x| x.f64()).collect();
                tensors.insert(
                    format!("{p}.{key}"),
                    Tensor {
                        shape: vec![v.len()],
                        data: TensorData::F64(data),
                    },
                );
            }
            meta.optimizer_steps
                .insert(format!("{p}.passes"), norm.steps);
        }
        meta.optimizer_steps
            .insert(format!("{name}.norms"), self.adam_steps);
    }

    /// Restores what [`Self::export`] wrote, checking names and shapes.
    pub fn import(
        &mut self,
        backend: &B,
        name: &str,
        tensors: &TensorMap,
        meta: &AgentMeta,
    ) -> Result<(), StateError> {
        for (l, m) in self.dense.iter_mut().enumerate() {
            m.import(backend, &format!("{name}.dense{l}"), tensors, meta)?;
        }
        for (l, (norm, a)) in self.norms.iter_mut().zip(&mut self.adam).enumerate() {
            let p = format!("{name}.norm{l}");
            let f = norm.features();
            for (key, v) in norm_vectors_mut(norm, a) {
                let src = get_f64(tensors, &format!("{p}.{key}"), &[f])?;
                for (d, &s) in v.iter_mut().zip(src) {
                    *d = B::Scalar::of(s);
                }
            }
            norm.steps = meta.steps(&format!("{p}.passes"))?;
        }
        self.adam_steps = meta.steps(&format!("{name}.norms"))?;
        Ok(())
    }
}

/// A norm's checkpointed vectors, by name.
fn norm_vectors<'a, T>(
    n: &'a BatchRenorm<T>,
    a: &'a NormAdam<T>,
) -> [(&'static str, &'a Vec<T>); 8] {
    [
        ("scale", &n.scale),
        ("bias", &n.bias),
        ("running_mean", &n.running_mean),
        ("running_var", &n.running_var),
        ("adam_m.scale", &a.m_scale),
        ("adam_v.scale", &a.v_scale),
        ("adam_m.bias", &a.m_bias),
        ("adam_v.bias", &a.v_bias),
    ]
}

/// [`norm_vectors`], writable.
fn norm_vectors_mut<'a, T>(
    n: &'a mut BatchRenorm<T>,
    a: &'a mut NormAdam<T>,
) -> [(&'static str, &'a mut Vec<T>); 8] {
    [
        ("scale", &mut n.scale),
        ("bias", &mut n.bias),
        ("running_mean", &mut n.running_mean),
        ("running_var", &mut n.running_var),
        ("adam_m.scale", &mut a.m_scale),
        ("adam_v.scale", &mut a.v_scale),
        ("adam_m.bias", &mut a.m_bias),
        ("adam_v.bias", &mut a.v_bias),
    ]
}
