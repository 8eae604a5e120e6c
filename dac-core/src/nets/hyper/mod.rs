//! [`HyperNet`]: SimbaV2's hyperspherical network (Lee et al., 2025;
//! github.com/dojeon-ai/SimbaV2, `scale_rl/agents/simbaV2/simbaV2_layer.py`),
//! every piece as the released layers compute it:
//!
//! - embedder: `x <- l2n([x, c_shift])`, `y = l2n(scaler(x W))`;
//! - each LERP block: `m = l2n(W2 (relu(scaler(y W1)) + 1e-8))`,
//!   `y <- l2n(y + alpha (m - y))`, `W1` four times wider than `y`;
//! - each head branch: `scaler(y W1) W2 + b` (the value head's logits; the
//!   actor's mean and raw log-std, one branch each);
//!
//! with `l2n(v) = v / max(||v||, 1e-8)` per row, `scaler(v) = s (init /
//! scale) v` per feature (`s` learnable, initially `scale`), and no bias in
//! any dense layer but the branches' last. After every optimiser step each
//! dense weight column is projected back to the unit sphere
//! ([`Model::normalize_weight_columns`]). The dense layers run on the
//! backend as one-layer MLPs; the rest runs here on host rows.

use super::Model;
use crate::backend::{Backend, MlpSpec};
use crate::optim::{AdamHyper, adam_update, polyak_update};
use crate::real::{Real, Zero};
use crate::state::{AgentMeta, StateError, Tensor, TensorData, TensorMap, get_f64};

mod sphere;

pub use sphere::Scaler;
use sphere::{l2n, l2n_backward};

/// What the blocks add after their ReLU so that no row is zero.
const RELU_EPS: f64 = 1e-8;
/// The blocks' expansion of the hidden width.
const EXPANSION: usize = 4;

/// A hyperspherical network's shape and constants.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HyperShape {
    /// Input width (before the `c_shift` column).
    pub input: usize,
    /// Hidden width.
    pub hidden: usize,
    /// LERP blocks.
    pub blocks: usize,
    /// The constant appended to the input (3).
    pub c_shift: f64,
    /// The scalers' effective initial value (`sqrt(2 / hidden)`).
    pub scaler_init: f64,
    /// The scalers' parameterisation scale (`sqrt(2 / hidden)`).
    pub scaler_scale: f64,
    /// The interpolation's initial value (`1 / (blocks + 1)`).
    pub alpha_init: f64,
    /// Its parameterisation scale (`1 / sqrt(hidden)`).
    pub alpha_scale: f64,
    /// Each head branch's output width.
    pub heads: Vec<usize>,
}

impl HyperShape {
    /// The one-layer dense specs in order: embedder, per block `W1`, `W2`,
    /// per head branch `W1`, `W2` (only the branches' last with a bias).
    pub fn dense_specs(&self) -> Vec<MlpSpec> {
        let d = |input, output, bias| MlpSpec {
            ensemble: 1,
            input,
            hidden: vec![],
            output,
            layer_norm: false,
            residual: false,
            output_bias: bias,
        };
        let h = self.hidden;
        let mut v = vec![d(self.input + 1, h, false)];
        for _ in 0..self.blocks {
            v.push(d(h, EXPANSION * h, false));
            v.push(d(EXPANSION * h, h, false));
        }
        for &out in &self.heads {
            v.push(d(h, h, false));
            v.push(d(h, out, true));
        }
        v
    }

    /// The scalers in order, `(width, init, scale)`: embedder, per block the
    /// MLP's and alpha, per head branch one (init and scale 1).
    fn scalers(&self) -> Vec<(usize, f64, f64)> {
        let h = self.hidden;
        let e = (EXPANSION as f64).sqrt();
        let mut v = vec![(h, self.scaler_init, self.scaler_scale)];
        for _ in 0..self.blocks {
            v.push((EXPANSION * h, self.scaler_init / e, self.scaler_scale / e));
            v.push((h, self.alpha_init, self.alpha_scale));
        }
        v.extend(self.heads.iter().map(|_| (h, 1.0, 1.0)));
        v
    }

    /// Output width: the branches side by side.
    pub fn output(&self) -> usize {
        self.heads.iter().sum()
    }
}

/// A hyperspherical network: dense layers, scalers and their optimiser.
pub struct HyperNet<B: Backend> {
    /// The shape.
    pub shape: HyperShape,
    /// The dense layers ([`HyperShape::dense_specs`]'s order).
    pub dense: Vec<Model<B>>,
    /// The scalers (embedder, per block MLP and alpha, per head branch).
    pub scalers: Vec<Scaler<B::Scalar>>,
    adam_steps: u64,
    hyper: AdamHyper,
    scratch: Vec<B::Scalar>,
}

/// One pass's tapes and activations through a [`HyperNet`], sized on first use.
pub struct HyperPass<B: Backend> {
    rows: usize,
    tapes: Vec<B::Tape>,
    xa: Vec<B::Scalar>,
    xn: Vec<B::Scalar>,
    xn_norms: Vec<B::Scalar>,
    /// Each scaler's output.
    scaled: Vec<Vec<B::Scalar>>,
    /// The residual stream: the embedder's output, then each block's.
    ys: Vec<Vec<B::Scalar>>,
    y_norms: Vec<Vec<B::Scalar>>,
    /// Per block: `relu(.) + eps`, `m` and its norms, the interpolation.
    relu: Vec<Vec<B::Scalar>>,
    m: Vec<Vec<B::Scalar>>,
    m_norms: Vec<Vec<B::Scalar>>,
    lerp: Vec<Vec<B::Scalar>>,
    /// The output `[rows, output]`, the branches side by side.
    pub out: Vec<B::Scalar>,
    g: Vec<B::Scalar>,
    g2: Vec<B::Scalar>,
    g3: Vec<B::Scalar>,
    gy: Vec<B::Scalar>,
}

impl<B: Backend> HyperNet<B> {
    /// A net of `shape` with dense `values` (one canonical vector per dense
    /// layer, already on the sphere) and fresh scalers.
    pub fn new(
        backend: &B,
        shape: HyperShape,
        values: &[Vec<B::Scalar>],
        hyper: AdamHyper,
    ) -> Self {
        let dense = shape
            .dense_specs()
            .iter()
            .zip(values)
            .map(|(s, v)| Model::new(backend, s, v, hyper))
            .collect();
        let scalers = shape
            .scalers()
            .into_iter()
            .map(|(w, i, s)| Scaler::new(w, i, s))
            .collect();
        Self {
            shape,
            dense,
            scalers,
            adam_steps: 0,
            hyper,
            scratch: Vec::new(),
        }
    }

    /// An empty pass.
    pub fn new_pass(&self, backend: &B) -> HyperPass<B> {
        let (ns, nb) = (self.scalers.len(), self.shape.blocks);
        HyperPass {
            rows: 0,
            tapes: self
                .dense
                .iter()
                .map(|m| backend.new_tape(backend.spec(&m.params)))
                .collect(),
            xa: Vec::new(),
            xn: Vec::new(),
            xn_norms: Vec::new(),
            scaled: vec![Vec::new(); ns],
            ys: vec![Vec::new(); nb + 1],
            y_norms: vec![Vec::new(); nb + 1],
            relu: vec![Vec::new(); nb],
            m: vec![Vec::new(); nb],
            m_norms: vec![Vec::new(); nb],
            lerp: vec![Vec::new(); nb],
            out: Vec::new(),
            g: Vec::new(),
            g2: Vec::new(),
            g3: Vec::new(),
            gy: Vec::new(),
        }
    }

    fn dense_forward(&self, backend: &B, pass: &mut HyperPass<B>, l: usize, input: &[B::Scalar]) {
        // Its output stays on the tape (`Backend::tape_output`).
        backend.mlp_forward(&self.dense[l].params, input, pass.rows, &mut pass.tapes[l]);
    }

    /// Forward pass of `rows` rows of `input` `[rows, shape.input]` into `pass.out`.
    pub fn forward(&self, backend: &B, pass: &mut HyperPass<B>, input: &[B::Scalar], rows: usize) {
        let (h, nb, d) = (self.shape.hidden, self.shape.blocks, self.shape.input);
        pass.rows = rows;
        pass.xa.resize(rows * (d + 1), B::Scalar::zero());
        for (a, x) in pass.xa.chunks_exact_mut(d + 1).zip(input.chunks_exact(d)) {
            a[..d].copy_from_slice(x);
            a[d] = B::Scalar::of(self.shape.c_shift);
        }
        l2n(&pass.xa, d + 1, &mut pass.xn, &mut pass.xn_norms);
        let xn = std::mem::take(&mut pass.xn);
        self.dense_forward(backend, pass, 0, &xn);
        pass.xn = xn;
        self.scalers[0].forward(backend.tape_output(&pass.tapes[0]), &mut pass.scaled[0]);
        l2n(&pass.scaled[0], h, &mut pass.ys[0], &mut pass.y_norms[0]);
        for b in 0..nb {
            let (w1, w2, s1, sa) = (1 + 2 * b, 2 + 2 * b, 1 + 2 * b, 2 + 2 * b);
            let y = std::mem::take(&mut pass.ys[b]);
            self.dense_forward(backend, pass, w1, &y);
            self.scalers[s1].forward(backend.tape_output(&pass.tapes[w1]), &mut pass.scaled[s1]);
            let eps = B::Scalar::of(RELU_EPS);
            pass.relu[b].resize(pass.scaled[s1].len(), B::Scalar::zero());
            for (r, &v) in pass.relu[b].iter_mut().zip(&pass.scaled[s1]) {
                *r = (if v > B::Scalar::zero() {
                    v
                } else {
                    B::Scalar::zero()
                }) + eps;
            }
            let relu = std::mem::take(&mut pass.relu[b]);
            self.dense_forward(backend, pass, w2, &relu);
            pass.relu[b] = relu;
            l2n(
                backend.tape_output(&pass.tapes[w2]),
                h,
                &mut pass.m[b],
                &mut pass.m_norms[b],
            );
            // y + alpha (m - y), alpha = s factor per feature.
            let a = &self.scalers[sa];
            pass.lerp[b].resize(y.len(), B::Scalar::zero());
            for ((l, yr), mr) in pass.lerp[b]
                .chunks_exact_mut(h)
                .zip(y.chunks_exact(h))
                .zip(pass.m[b].chunks_exact(h))
            {
                for j in 0..h {
                    l[j] = yr[j] + a.value[j] * a.factor * (mr[j] - yr[j]);
                }
            }
            pass.ys[b] = y;
            let (lerp, next) = (&pass.lerp[b], &mut pass.ys[b + 1]);
            l2n(lerp, h, next, &mut pass.y_norms[b + 1]);
        }
        let y = std::mem::take(&mut pass.ys[nb]);
        let out_w = self.shape.output();
        pass.out.resize(rows * out_w, B::Scalar::zero());
        let mut col = 0;
        for (k, &width) in self.shape.heads.iter().enumerate() {
            let (w1, w2, s) = (1 + 2 * nb + 2 * k, 2 + 2 * nb + 2 * k, 1 + 2 * nb + k);
            self.dense_forward(backend, pass, w1, &y);
            self.scalers[s].forward(backend.tape_output(&pass.tapes[w1]), &mut pass.scaled[s]);
            let scaled = std::mem::take(&mut pass.scaled[s]);
            self.dense_forward(backend, pass, w2, &scaled);
            pass.scaled[s] = scaled;
            for (o, z) in pass
                .out
                .chunks_exact_mut(out_w)
                .zip(backend.tape_output(&pass.tapes[w2]).chunks_exact(width))
            {
                o[col..col + width].copy_from_slice(z);
            }
            col += width;
        }
        pass.ys[nb] = y;
    }

    /// VJP of `pass`'s forward for `grad_out` `[rows, output]`. With
    /// `param_grads` every dense layer's and scaler's gradient is written for
    /// [`Self::step`]; `input_grad` `[rows, shape.input]`, when given,
    /// receives the input gradient.
    pub fn backward(
        &mut self,
        backend: &B,
        pass: &mut HyperPass<B>,
        grad_out: &[B::Scalar],
        param_grads: bool,
        input_grad: Option<&mut [B::Scalar]>,
    ) {
        let (h, nb, d, rows) = (
            self.shape.hidden,
            self.shape.blocks,
            self.shape.input,
            pass.rows,
        );
        let out_w = self.shape.output();
        pass.gy.clear();
        pass.gy.resize(rows * h, B::Scalar::zero());
        let mut col = 0;
        for k in 0..self.shape.heads.len() {
            let width = self.shape.heads[k];
            let (w1, w2, s) = (1 + 2 * nb + 2 * k, 2 + 2 * nb + 2 * k, 1 + 2 * nb + k);
            pass.g.resize(rows * width, B::Scalar::zero());
            for (g, o) in pass
                .g
                .chunks_exact_mut(width)
                .zip(grad_out.chunks_exact(out_w))
            {
                g.copy_from_slice(&o[col..col + width]);
            }
            col += width;
            self.dense_backward(backend, pass, w2, param_grads, Grad::G, Grad::G2);
            let HyperPass { tapes, g2, g3, .. } = &mut *pass;
            self.scalers[s].backward(backend.tape_output(&tapes[w1]), g2, g3);
            self.dense_backward(backend, pass, w1, param_grads, Grad::G3, Grad::G);
            for (a, &b) in pass.gy.iter_mut().zip(&pass.g) {
                *a += b;
            }
        }
        for b in (0..nb).rev() {
            let (w1, w2, s1, sa) = (1 + 2 * b, 2 + 2 * b, 1 + 2 * b, 2 + 2 * b);
            // Through y_{b+1} = l2n(lerp): into g (d lerp).
            l2n_backward(
                &pass.ys[b + 1],
                &pass.y_norms[b + 1],
                &pass.gy,
                h,
                &mut pass.g,
            );
            // lerp = y + a (m - y): d y = g (1 - a), d m = g a, d s = sum g (m - y) factor.
            let a = &mut self.scalers[sa];
            a.grad.fill(B::Scalar::zero());
            pass.g2.resize(rows * h, B::Scalar::zero());
            for r in 0..rows {
                for j in 0..h {
                    let k = r * h + j;
                    let (g, y, m) = (pass.g[k], pass.ys[b][k], pass.m[b][k]);
                    let alpha = a.value[j] * a.factor;
                    a.grad[j] += g * (m - y);
                    pass.g2[k] = g * alpha;
                    pass.gy[k] = g - g * alpha;
                }
            }
            let factor = a.factor;
            a.grad.iter_mut().for_each(|v| *v *= factor);
            // m = l2n(z_w2): into g.
            let HyperPass {
                m, m_norms, g, g2, ..
            } = &mut *pass;
            l2n_backward(&m[b], &m_norms[b], g2, h, g);
            self.dense_backward(backend, pass, w2, param_grads, Grad::G, Grad::G2);
            // relu(.) + eps.
            for (g, &v) in pass.g2.iter_mut().zip(&pass.scaled[s1]) {
                if v <= B::Scalar::zero() {
                    *g = B::Scalar::zero();
                }
            }
            let HyperPass { tapes, g2, g3, .. } = &mut *pass;
            self.scalers[s1].backward(backend.tape_output(&tapes[w1]), g2, g3);
            self.dense_backward(backend, pass, w1, param_grads, Grad::G3, Grad::G);
            for (a, &b) in pass.gy.iter_mut().zip(&pass.g) {
                *a += b;
            }
        }
        // The embedder.
        l2n_backward(&pass.ys[0], &pass.y_norms[0], &pass.gy, h, &mut pass.g);
        let HyperPass { tapes, g, g2, .. } = &mut *pass;
        self.scalers[0].backward(backend.tape_output(&tapes[0]), g, g2);
        if let Some(out) = input_grad {
            self.dense_backward(backend, pass, 0, param_grads, Grad::G2, Grad::G3);
            let HyperPass {
                xn,
                xn_norms,
                g3,
                g,
                ..
            } = &mut *pass;
            l2n_backward(xn, xn_norms, g3, d + 1, g);
            for (o, gr) in out.chunks_exact_mut(d).zip(pass.g.chunks_exact(d + 1)) {
                o.copy_from_slice(&gr[..d]);
            }
        } else if param_grads {
            let m = &mut self.dense[0];
            backend.mlp_backward(
                &m.params,
                &mut pass.tapes[0],
                &pass.g2,
                Some(&mut m.grads),
                None,
            );
        }
    }

    /// Dense layer `l`'s VJP from buffer `from` into buffer `into`.
    fn dense_backward(
        &mut self,
        backend: &B,
        pass: &mut HyperPass<B>,
        l: usize,
        param_grads: bool,
        from: Grad,
        into: Grad,
    ) {
        let spec = backend.spec(&self.dense[l].params);
        let inputs = spec.input;
        let model = &mut self.dense[l];
        let grads = if param_grads {
            Some(&mut model.grads)
        } else {
            None
        };
        let HyperPass {
            tapes,
            g,
            g2,
            g3,
            rows,
            ..
        } = pass;
        let (src, dst) = match (from, into) {
            (Grad::G, Grad::G2) => (&*g, g2),
            (Grad::G3, Grad::G) => (&*g3, g),
            (Grad::G2, Grad::G3) => (&*g2, g3),
            _ => unreachable!("the backward pass's buffer order"),
        };
        dst.resize(*rows * inputs, B::Scalar::zero());
        backend.mlp_backward(&model.params, &mut tapes[l], src, grads, Some(dst));
    }

    /// One Adam step of every dense layer and scaler at learning rate `lr`,
    /// then the dense weights back onto the sphere.
    pub fn step(&mut self, backend: &B, lr: f64) {
        self.hyper.lr = lr;
        for m in &mut self.dense {
            m.set_learning_rate(lr);
            m.step(backend);
            m.normalize_weight_columns(backend, &mut self.scratch);
        }
        self.adam_steps += 1;
        for s in &mut self.scalers {
            adam_update(
                &mut s.value,
                &s.grad,
                &mut s.m,
                &mut s.v,
                &self.hyper,
                self.adam_steps,
            );
        }
    }

    /// `self <- rate * source + (1 - rate) * self` on every parameter (a
    /// target network's Polyak step).
    pub fn polyak_from(&mut self, backend: &B, source: &HyperNet<B>, rate: f64) {
        let r = B::Scalar::of(rate);
        for (t, s) in self.dense.iter_mut().zip(&source.dense) {
            backend.polyak(&s.params, &mut t.params, r);
        }
        for (t, s) in self.scalers.iter_mut().zip(&source.scalers) {
            polyak_update(&s.value, &mut t.value, r);
        }
    }

    /// Copies every parameter of `source` (same shape), not its optimiser.
    pub fn copy_params_from(&mut self, backend: &B, source: &HyperNet<B>) {
        self.polyak_from(backend, source, 1.0);
    }

    /// New dense `values`, scalers at their initial values, fresh Adam.
    pub fn reinit(&mut self, backend: &B, values: &[Vec<B::Scalar>]) {
        for (m, v) in self.dense.iter_mut().zip(values) {
            m.reinit(backend, v);
        }
        self.scalers = self
            .shape
            .scalers()
            .into_iter()
            .map(|(w, i, s)| Scaler::new(w, i, s))
            .collect();
        self.adam_steps = 0;
    }

    /// Adds every dense layer (`{name}.dense{l}.*`), scaler
    /// (`{name}.scaler{l}`, with `adam_m.`/`adam_v.`) and the counter.
    pub fn export(&self, backend: &B, name: &str, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        for (l, m) in self.dense.iter().enumerate() {
            m.export(backend, &format!("{name}.dense{l}"), tensors, meta);
        }
        for (l, s) in self.scalers.iter().enumerate() {
            for (key, v) in [("", &s.value), ("adam_m.", &s.m), ("adam_v.", &s.v)] {
                tensors.insert(
                    format!("{name}.{key}scaler{l}"),
                    Tensor {
                        shape: vec![v.len()],
                        data: TensorData::F64(v.iter().map(|x| x.f64()).collect()),
                    },
                );
            }
        }
        meta.optimizer_steps
            .insert(format!("{name}.scalers"), self.adam_steps);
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
        for (l, s) in self.scalers.iter_mut().enumerate() {
            let n = s.value.len();
            for (key, v) in [
                ("", &mut s.value),
                ("adam_m.", &mut s.m),
                ("adam_v.", &mut s.v),
            ] {
                let src = get_f64(tensors, &format!("{name}.{key}scaler{l}"), &[n])?;
                for (d, &x) in v.iter_mut().zip(src) {
                    *d = B::Scalar::of(x);
                }
            }
        }
        self.adam_steps = meta.steps(&format!("{name}.scalers"))?;
        Ok(())
    }
}

/// The backward pass's three gradient buffers.
#[derive(Clone, Copy)]
enum Grad {
    G,
    G2,
    G3,
}
