//! Where each canonical tensor sits ([`Layout`]), the parameters as candle
//! tensors ([`CandleParams`]) and what a forward pass saves for its VJP
//! ([`CandleTape`]).

use std::marker::PhantomData;
use std::sync::Arc;

use candle_core::Tensor;
use dac_core::MlpSpec;

use super::Vjp;

/// Indices of one dense layer's tensors in the canonical list.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct LayerIdx {
    pub(super) fan_in: usize,
    pub(super) fan_out: usize,
    pub(super) weight: usize,
    pub(super) bias: usize,
    /// `(ln_scale, ln_shift)` for hidden layers with LayerNorm.
    pub(super) ln: Option<(usize, usize)>,
}

/// The canonical tensors of one [`MlpSpec`] and each layer's indices
/// among them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Layout {
    pub(super) spec: MlpSpec,
    /// (offset, shape) of each canonical tensor.
    pub(super) tensors: Vec<(usize, Vec<usize>)>,
    pub(super) layers: Vec<LayerIdx>,
}

impl Layout {
    pub(super) fn new(spec: &MlpSpec) -> Self {
        if let Err(e) = spec.validate() {
            panic!("{e}");
        }
        let infos = spec.tensors();
        let find = |name: String| {
            infos
                .iter()
                .position(|t| t.name == name)
                .expect("canonical tensor")
        };
        let w = spec.widths();
        let layers = (0..spec.layers())
            .map(|l| LayerIdx {
                fan_in: w[l],
                fan_out: w[l + 1],
                weight: find(format!("layer{l}.weight")),
                bias: find(format!("layer{l}.bias")),
                ln: (spec.layer_norm && l + 1 < spec.layers()).then(|| {
                    (
                        find(format!("layer{l}.ln_scale")),
                        find(format!("layer{l}.ln_shift")),
                    )
                }),
            })
            .collect();
        Self {
            spec: spec.clone(),
            tensors: infos.into_iter().map(|t| (t.offset, t.shape)).collect(),
            layers,
        }
    }
}

/// Parameters (or gradients, or Adam moments) of one [`MlpSpec`]: one candle
/// tensor per canonical tensor, in canonical order and shape.
#[derive(Clone, Debug)]
pub struct CandleParams<T> {
    pub(super) layout: Arc<Layout>,
    pub(super) tensors: Vec<Tensor>,
    pub(super) _scalar: PhantomData<fn() -> T>,
}

impl<T> CandleParams<T> {
    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.layout.spec
    }
    /// The tensors, in the order of [`MlpSpec::tensors`].
    pub fn tensors(&self) -> &[Tensor] {
        &self.tensors
    }
}

/// What one forward pass saved for its VJP.
#[derive(Debug)]
pub struct CandleTape<T> {
    pub(super) layout: Arc<Layout>,
    pub(super) batch: usize,
    /// How the pass was recorded.
    pub(super) vjp: Vjp,
    /// The input `[batch, input]` (a `Var` under autograd).
    pub(super) input: Option<Tensor>,
    /// The output tensor `[ensemble, batch, output]` (the graph root under autograd).
    pub(super) out: Option<Tensor>,
    /// The output on the host.
    pub(super) output: Vec<T>,
    /// Post-ReLU activation of each hidden layer `[ensemble, batch, width]`.
    pub(super) acts: Vec<Tensor>,
    /// Normalised pre-activation of each hidden layer with LayerNorm.
    pub(super) xhat: Vec<Tensor>,
    /// `1 / sqrt(var + eps)` of each hidden layer with LayerNorm `[ensemble, batch, 1]`.
    pub(super) rstd: Vec<Tensor>,
}
