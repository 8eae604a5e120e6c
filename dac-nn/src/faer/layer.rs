//! The per-layer backward steps the MLP and BroNet passes share: a layer's
//! parameter gradients (this thread's share of the reductions over rows)
//! and the LayerNorm VJP on this thread's rows.

use super::FaerScalar;
use super::kernels;
use super::layernorm;
use super::layout::LayerOffsets;
use super::narrow;
use super::pool::{ROW_CHUNKS, Team, chunk_rows};
use super::products::{Route, input_product, rm, weight_product};
use super::tape::{MemberPass, RowBuf};

/// Where a VJP writes its input gradient: columns `first..first + cols`
/// of dL/d(input), into `buf` `[batch, cols]` (every column when the
/// caller asked for the whole gradient, the action's alone for an actor's
/// loss through the critic).
#[derive(Clone, Copy, Debug)]
pub(super) struct InputGrad<T> {
    pub(super) buf: RowBuf<T>,
    pub(super) first: usize,
    pub(super) cols: usize,
}

impl<T: FaerScalar> InputGrad<T> {
    /// The same columns into another buffer (a member's own).
    pub(super) fn into_buf(self, buf: RowBuf<T>) -> Self {
        Self { buf, ..self }
    }

    /// `dx = du W[first..first + cols, :]^T` of the input layer `lo` (`du`
    /// its pre-activation gradient on this thread's `n` rows from `r0`):
    /// only the rows of `W` the asked-for columns read.
    pub(super) fn write(self, p: &[T], lo: &LayerOffsets, du: &[T], r0: usize, n: usize) {
        let fo = lo.fan_out;
        // SAFETY: this thread's own rows of the buffer.
        let dx = unsafe { self.buf.rows_mut(self.cols, r0..r0 + n) };
        let w = &p[lo.weight + self.first * fo..];
        if self.cols == 1 {
            // One column (a one-dimensional action): a dot product per row
            // in the backend's own order, the same on every CPU (faer's
            // matrix-vector path picks its order by the CPU's vector width).
            narrow::dot_rows(dx, &du[..n * fo], &w[..fo]);
        } else {
            input_product(dx, rm(du, n, fo), rm(w, self.cols, fo));
        }
    }
}

/// What a layer's VJP reads: its input `x` `[batch, fan_in]` and the
/// gradient `du` at its pre-activation `[batch, fan_out]`, both complete.
pub(super) struct Vjp<'a, T> {
    pub(super) x: &'a [T],
    pub(super) du: &'a [T],
    pub(super) batch: usize,
}

/// This thread's share of layer `lo`'s gradients: rows of `x^T du` and
/// columns of the bias gradient (zero when the bias is held at zero) and,
/// for a LayerNorm layer, columns of its scale and shift gradients from the
/// chunk partials `part`. `x` and `du` are complete (after a barrier).
pub(super) fn layer_grads<T: FaerScalar>(
    g: RowBuf<T>,
    lo: &LayerOffsets,
    vjp: Vjp<'_, T>,
    bias_trainable: bool,
    part: Option<RowBuf<T>>,
    team: Team<'_>,
) {
    let Vjp { x, du, batch } = vjp;
    let (fi, fo) = (lo.fan_in, lo.fan_out);
    let c = team.part(fo);
    // SAFETY: this thread's own columns and rows of the gradient block.
    let gb = unsafe { g.range_mut(lo.bias + c.start..lo.bias + c.end) };
    if bias_trainable {
        kernels::col_sum_cols(du, fo, c.start, gb);
    } else {
        gb.fill(T::zero());
    }
    let i = team.part(fi);
    weight_product(
        unsafe { g.range_mut(lo.weight + i.start * fo..lo.weight + i.end * fo) },
        rm(x, batch, fi).subcols(i.start, i.len()),
        rm(du, batch, fo),
        Route::Backend,
    );
    if let (Some(part), Some((s, t))) = (part, lo.ln) {
        let part = unsafe { part.range(0..ROW_CHUNKS * 2 * fo) };
        let gs = unsafe { g.range_mut(s + c.start..s + c.end) };
        let gt = unsafe { g.range_mut(t + c.start..t + c.end) };
        kernels::sum_chunks(part, fo, c.start, gs, gt);
    }
}

/// The LayerNorm (`relu`: with the ReLU after it) VJP of hidden layer `l`
/// on this thread's rows of `g` (starting at row `r0`), chunk by chunk,
/// leaving each chunk's scale and shift gradients in the layer's partials
/// when `with_params`.
pub(super) fn ln_vjp_rows<T: FaerScalar>(
    g: &mut [T],
    r0: usize,
    m: MemberPass<'_, T>,
    l: usize,
    relu: bool,
    with_params: bool,
    team: Team<'_>,
) {
    let MemberPass { p, batch, mv, .. } = m;
    let lo = &m.lay.layers[l];
    let w = lo.fan_out;
    let s = lo.ln.expect("LayerNorm").0;
    let scale = &p[s..s + w];
    for ch in team.chunks() {
        let rc = chunk_rows(batch, ch);
        let local = (rc.start - r0) * w..(rc.end - r0) * w;
        // SAFETY: this thread's own chunk of the partials and rows.
        let dparams = with_params.then(|| {
            let part = unsafe { mv.ln_part[l].range_mut(ch * 2 * w..(ch + 1) * 2 * w) };
            part.fill(T::zero());
            part.split_at_mut(w)
        });
        let (xhat, rstd) = unsafe {
            (
                mv.xhat[l].rows(w, rc.clone()),
                mv.rstd[l].rows(1, rc.clone()),
            )
        };
        if relu {
            let act = unsafe { mv.act[l].rows(w, rc.clone()) };
            layernorm::ln_relu_backward(&mut g[local], act, xhat, rstd, scale, dparams);
        } else {
            layernorm::ln_backward(&mut g[local], xhat, rstd, scale, dparams);
        }
    }
}

#[cfg(test)]
mod tests {
    use dac_core::{Backend, MlpSpec};

    use crate::Faer;

    /// A one-column input gradient is the backend's own dot product of each
    /// row's gradient with the column's weights, bit for bit, so that its
    /// bits do not depend on the CPU faer's matrix-vector path picks an
    /// order for.
    #[test]
    fn one_input_column_is_the_backends_dot_product() {
        let spec = MlpSpec {
            ensemble: 1,
            input: 5,
            hidden: vec![],
            output: 37,
            layer_norm: false,
            residual: false,
            output_bias: true,
        };
        let theta: Vec<f32> = (0..spec.num_params())
            .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
            .collect();
        let be = Faer::<f32>::new(1);
        let p = be.params_from_host(&spec, &theta);
        let mut tape = be.new_tape(&spec);
        let batch = 9;
        let x = vec![0.25f32; batch * spec.input];
        be.mlp_forward(&p, &x, batch, &mut tape);
        let r: Vec<f32> = (0..batch * spec.output)
            .map(|i| ((i * 104729) % 997) as f32 / 498.5 - 1.0)
            .collect();
        let mut got = vec![0.0f32; batch];
        be.mlp_backward_input_cols(&p, &mut tape, &r, 2..3, &mut got);
        // The canonical layout's first tensor is the weight `[in, out]`.
        let w = &theta[2 * spec.output..3 * spec.output];
        let mut want = vec![0.0f32; batch];
        super::narrow::dot_rows(&mut want, &r, w);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want));
    }
}
