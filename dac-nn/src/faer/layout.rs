//! The parameter layout: where each layer's weights, bias and LayerNorm
//! parameters sit in a member's block, and [`FaerParams`], the flat
//! member-major vector of one [`MlpSpec`].

use std::sync::Arc;

use dac_core::MlpSpec;

use super::FaerScalar;

/// Offsets of one dense layer inside a member's parameter block.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct LayerOffsets {
    pub(super) fan_in: usize,
    pub(super) fan_out: usize,
    /// `[fan_in, fan_out]` row-major.
    pub(super) weight: usize,
    pub(super) bias: usize,
    /// `(scale, shift)` for hidden layers with LayerNorm.
    pub(super) ln: Option<(usize, usize)>,
}

/// Internal layout: member-major blocks of `per_member` scalars.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Layout {
    pub(super) spec: MlpSpec,
    pub(super) per_member: usize,
    pub(super) layers: Vec<LayerOffsets>,
    pub(super) max_hidden: usize,
    /// Multiply-adds of one member's forward pass per batch row.
    pub(super) macs_per_row: usize,
    /// Per canonical tensor and member, in canonical order: (canonical
    /// offset, internal offset, length). Listed once here, so copying
    /// parameters to and from the host (SimbaV2's projection after every
    /// step) allocates nothing.
    blocks: Vec<(usize, usize, usize)>,
}

impl Layout {
    pub(super) fn new(spec: &MlpSpec) -> Self {
        if let Err(e) = spec.validate() {
            panic!("{e}");
        }
        let w = spec.widths();
        let mut off = 0;
        let mut layers = Vec::with_capacity(spec.layers());
        for l in 0..spec.layers() {
            let (fan_in, fan_out) = (w[l], w[l + 1]);
            let weight = off;
            off += fan_in * fan_out;
            let bias = off;
            off += fan_out;
            let ln = if spec.layer_norm && l + 1 < spec.layers() {
                let s = off;
                off += 2 * fan_out;
                Some((s, s + fan_out))
            } else {
                None
            };
            layers.push(LayerOffsets {
                fan_in,
                fan_out,
                weight,
                bias,
                ln,
            });
        }
        Self {
            spec: spec.clone(),
            per_member: off,
            blocks: blocks(spec, off, &layers),
            layers,
            max_hidden: spec.hidden.iter().copied().max().unwrap_or(0),
            macs_per_row: w.windows(2).map(|p| p[0] * p[1]).sum(),
        }
    }

    pub(super) fn len(&self) -> usize {
        self.per_member * self.spec.ensemble
    }

    /// For each canonical tensor, per member: (canonical offset, internal
    /// offset, length), in canonical order.
    pub(super) fn for_each_block(&self, mut f: impl FnMut(usize, usize, usize)) {
        for &(c, i, n) in &self.blocks {
            f(c, i, n);
        }
    }
}

/// [`Layout::blocks`] of `spec` with the member blocks of `per_member`
/// scalars and the offsets `layers`.
fn blocks(
    spec: &MlpSpec,
    per_member: usize,
    layers: &[LayerOffsets],
) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for t in spec.tensors() {
        let (layer, kind) = t
            .name
            .strip_prefix("layer")
            .and_then(|s| s.split_once('.'))
            .expect("canonical tensor name");
        let lay = &layers[layer.parse::<usize>().expect("layer index")];
        let inner = match kind {
            "weight" => lay.weight,
            "bias" => lay.bias,
            "ln_scale" => lay.ln.expect("ln").0,
            "ln_shift" => lay.ln.expect("ln").1,
            other => panic!("unknown canonical tensor kind {other}"),
        };
        let len = t.len() / spec.ensemble;
        for e in 0..spec.ensemble {
            out.push((t.offset + e * len, e * per_member + inner, len));
        }
    }
    out
}

/// Parameters (or gradients, or Adam moments) of one [`MlpSpec`]: one flat
/// vector, member-major.
#[derive(Clone, Debug, PartialEq)]
pub struct FaerParams<T> {
    pub(super) layout: Arc<Layout>,
    pub(super) data: Vec<T>,
}

impl<T> FaerParams<T> {
    /// The shape.
    pub fn spec(&self) -> &MlpSpec {
        &self.layout.spec
    }
    /// Every scalar, in the backend's internal (member-major) order.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }
}

impl<T: FaerScalar> FaerParams<T> {
    /// `values` (the canonical order of [`MlpSpec::tensors`]) laid out
    /// member-major.
    pub(super) fn from_host(spec: &MlpSpec, values: &[T]) -> Self {
        let layout = Arc::new(Layout::new(spec));
        assert_eq!(values.len(), spec.num_params(), "params_from_host: length");
        let mut data = vec![T::zero(); layout.len()];
        layout.for_each_block(|c, i, n| data[i..i + n].copy_from_slice(&values[c..c + n]));
        FaerParams { layout, data }
    }

    /// Overwrites every scalar from `values` (canonical order), in place.
    pub(super) fn load_host(&mut self, values: &[T]) {
        assert_eq!(values.len(), self.data.len(), "params_load_host: length");
        let data = &mut self.data;
        self.layout
            .for_each_block(|c, i, n| data[i..i + n].copy_from_slice(&values[c..c + n]));
    }

    /// Every scalar into `out`, in the canonical order.
    pub(super) fn to_host(&self, out: &mut [T]) {
        assert_eq!(out.len(), self.data.len(), "params_to_host: length");
        let data = &self.data;
        self.layout
            .for_each_block(|c, i, n| out[c..c + n].copy_from_slice(&data[i..i + n]));
    }

    /// Zeros of the same layout.
    pub(super) fn zeros_like(&self) -> Self {
        FaerParams {
            layout: Arc::clone(&self.layout),
            data: vec![T::zero(); self.data.len()],
        }
    }
}
