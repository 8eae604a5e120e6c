//! [`Model`]: one network's parameters with their gradient buffer and
//! Adam state, and their checkpoint entries.

use crate::backend::{Backend, MlpSpec};
use crate::optim::AdamHyper;
use crate::real::{Float, Real, Zero};
use crate::state::{AgentMeta, StateError, TensorMap};

use super::params::{export_params, import_params};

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
    pub(crate) fn reset_optimizer(&mut self, backend: &B) {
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
    pub(crate) fn reinit(&mut self, backend: &B, values: &[B::Scalar]) {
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
    pub(crate) fn export_with_target(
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
    pub(crate) fn import_with_target(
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

    /// SimbaV2's projection after each optimiser step: every output unit's
    /// weight column of a one-layer model divided by its L2 norm,
    /// `w[:, j] / max(||w[:, j]||, 1e-8)` (`simbaV2_update.py`'s
    /// `l2normalize` on axis 0); the bias is left alone. `scratch` holds the
    /// canonical values between reading and writing, then the columns'
    /// norms. Both sweeps run along the rows of the row-major weight (a
    /// column at a time would touch a new cache line per element); each
    /// column's squares are still summed in row order.
    pub fn normalize_weight_columns(&mut self, backend: &B, scratch: &mut Vec<B::Scalar>) {
        let spec = backend.spec(&self.params);
        assert!(
            spec.hidden.is_empty() && spec.ensemble == 1,
            "a one-layer model"
        );
        let (rows, cols, n) = (spec.input, spec.output, spec.num_params());
        scratch.resize(n + cols, B::Scalar::zero());
        let (values, norms) = scratch.split_at_mut(n);
        backend.params_to_host(&self.params, values);
        let weight = &mut values[..rows * cols];
        norms.fill(B::Scalar::zero());
        for row in weight.chunks_exact(cols) {
            for (sq, &w) in norms.iter_mut().zip(row) {
                *sq += w * w;
            }
        }
        let eps = B::Scalar::of(1e-8);
        for sq in norms.iter_mut() {
            let norm = sq.sqrt();
            *sq = if norm > eps { norm } else { eps };
        }
        for row in weight.chunks_exact_mut(cols) {
            for (w, &norm) in row.iter_mut().zip(norms.iter()) {
                *w /= norm;
            }
        }
        backend.params_load_host(&mut self.params, values);
    }

    /// Sets the Adam learning rate of the next steps (a schedule's value).
    pub fn set_learning_rate(&mut self, lr: f64) {
        self.hyper.lr = lr;
    }

    /// The gradient in canonical layout.
    pub fn grads_to_host(&self, backend: &B) -> Vec<B::Scalar> {
        let mut out = vec![B::Scalar::zero(); backend.spec(&self.grads).num_params()];
        backend.params_to_host(&self.grads, &mut out);
        out
    }
}
