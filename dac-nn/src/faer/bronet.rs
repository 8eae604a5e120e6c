//! BroNet's forward pass and hand-derived VJP for one ensemble member on the
//! faer backend (see [`dac_core::MlpSpec::bronet`]). Kept apart from the
//! plain MLP so that path is untouched. Like the MLP's, the passes are
//! shared by a [`Team`]: each thread takes its row chunks of every
//! row-local step and its share of the reductions over rows, with a barrier
//! between the two (two per residual block, one for the input layer).
//!
//! Forward: `h_0 = ReLU(LN(x W_0 + b_0))`; block `b` (hidden layers
//! `l = 2b + 1, 2b + 2`): `r = ReLU(LN(h W_l + b_l))`,
//! `h <- h + LN(r W_{l+1} + b_{l+1})`; head `h W_out + b_out`.
//!
//! Backward: at each add the incoming gradient goes both to the skip and into
//! the branch, whose VJP runs LN, Dense, ReLU+LN, Dense; the skip's share is
//! added to what the branch returns for the block's input.

use dac_core::backend::LAYER_NORM_EPS;

use super::FaerScalar;
use super::kernels;
use super::layer::{InputGrad, Vjp, layer_grads, ln_vjp_rows};
use super::layernorm;
use super::layout::LayerOffsets;
use super::pool::Team;
use super::products::{Route, forward_product, input_product, rm};
use super::tape::{MemberPass, RowBuf};

/// Forward pass of one member over this thread's rows (row-local: no
/// barrier).
pub(crate) fn member_forward<T: FaerScalar>(m: MemberPass<'_, T>, out: RowBuf<T>, team: Team<'_>) {
    let MemberPass {
        lay,
        p,
        input,
        batch,
        mv,
    } = m;
    let r = team.rows(batch);
    let n = r.len();
    if n == 0 {
        return;
    }
    let nl = lay.layers.len();
    let eps = T::of(LAYER_NORM_EPS);
    for (l, lo) in lay.layers.iter().enumerate() {
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        let w = rm(&p[lo.weight..], fi, fo);
        let bias = &p[lo.bias..lo.bias + fo];
        // SAFETY (all views): this thread alone touches rows `r` of this
        // member's buffers during the pass.
        let x = if l == 0 {
            &input[r.start * fi..r.end * fi]
        } else {
            unsafe { mv.act[l - 1].rows(fi, r.clone()) }
        };
        let x = rm(x, n, fi);
        if l + 1 == nl {
            let o = unsafe { out.rows_mut(fo, r.clone()) };
            forward_product(o, x, w, Route::Backend);
            kernels::add_bias(o, bias);
            continue;
        }
        let (s, t) = lo.ln.expect("a BroNet has LayerNorm on every hidden layer");
        let z = unsafe { mv.xhat[l].rows_mut(fo, r.clone()) };
        forward_product(z, x, w, Route::Backend);
        let layer = layernorm::NormedBias {
            bias,
            scale: &p[s..s + fo],
            shift: &p[t..t + fo],
            eps,
        };
        let rstd = unsafe { mv.rstd[l].rows_mut(1, r.clone()) };
        let a = unsafe { mv.act[l].rows_mut(fo, r.clone()) };
        if lay.spec.is_block_end(l) {
            let skip = unsafe { mv.act[l - 2].rows(fo, r.clone()) };
            layernorm::bias_ln_add(z, rstd, a, layer, skip);
        } else {
            layernorm::bias_ln_relu(z, rstd, a, layer);
        }
    }
}

/// `dx = du W^T` for layer `lo` on `n` rows.
fn input_grad<T: FaerScalar>(p: &[T], lo: &LayerOffsets, du: &[T], dx: &mut [T], n: usize) {
    let (fi, fo) = (lo.fan_in, lo.fan_out);
    let w = rm(&p[lo.weight..], fi, fo);
    input_product(dx, rm(du, n, fo), w);
}

/// VJP of one member, shared by the team. `grads` is this member's
/// parameter-gradient block, `gin` where its input gradient goes.
pub(crate) fn member_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    gout: &[T],
    grads: Option<RowBuf<T>>,
    gin: Option<InputGrad<T>>,
    team: Team<'_>,
) {
    let MemberPass { lay, batch, mv, .. } = m;
    let nl = lay.layers.len();
    let r = team.rows(batch);
    let w = lay.layers[nl - 1].fan_in;
    // SAFETY (all views below and in the steps): rows `r` of ga, gb and gc
    // are this thread's alone; a buffer is read whole only between the
    // barrier after its last write and the barrier before its next one.
    let (ga, gb, gc) = unsafe {
        (
            mv.ga.rows_mut(w, r.clone()),
            mv.gb.rows_mut(w, r.clone()),
            mv.gc.rows_mut(w, r.clone()),
        )
    };
    head_backward(m, gout, grads, ga, team);
    // Blocks, last first: `ga` holds dL/d(residual stream after the block).
    let mut l = nl - 2;
    while l >= 2 {
        block_backward(m, l, grads, [&mut *ga, &mut *gb, &mut *gc], team);
        l -= 2;
    }
    input_backward(m, grads, gin, ga, team);
}

/// The head's gradients and dL/d h_N into this thread's rows `ga`.
fn head_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    gout: &[T],
    grads: Option<RowBuf<T>>,
    ga: &mut [T],
    team: Team<'_>,
) {
    let MemberPass {
        lay, p, batch, mv, ..
    } = m;
    let nl = lay.layers.len();
    let r = team.rows(batch);
    let n = r.len();
    let head = &lay.layers[nl - 1];
    let w = head.fan_in;
    let du = &gout[..batch * head.fan_out];
    if let Some(g) = grads {
        let x = unsafe { mv.act[nl - 2].range(0..batch * w) };
        layer_grads(
            g,
            head,
            Vjp { x, du, batch },
            lay.spec.output_bias,
            None,
            team,
        );
    }
    let du_own = &du[r.start * head.fan_out..r.end * head.fan_out];
    input_grad(p, head, du_own, ga, n);
}

/// The residual block ending at hidden layer `l`: dL/d(stream after it) in
/// this thread's rows `g[0]` becomes dL/d(stream before it); `g[1]` and
/// `g[2]` are the branch's and the skip's scratch rows.
fn block_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    l: usize,
    grads: Option<RowBuf<T>>,
    g: [&mut [T]; 3],
    team: Team<'_>,
) {
    let MemberPass {
        lay, p, batch, mv, ..
    } = m;
    let [ga, gb, gc] = g;
    let layers = &lay.layers;
    let r = team.rows(batch);
    let n = r.len();
    let with_params = grads.is_some();
    let w = layers[layers.len() - 1].fan_in;
    let all = |b: RowBuf<T>| unsafe { b.range(0..batch * w) };
    let (second, first) = (&layers[l], &layers[l - 1]);
    gc.copy_from_slice(ga);
    // Second Dense's LayerNorm, then its Dense.
    ln_vjp_rows(ga, r.start, m, l, false, with_params, team);
    team.sync();
    if let Some(g) = grads {
        let x = unsafe { mv.act[l - 1].range(0..batch * w) };
        let part = Some(mv.ln_part[l]);
        layer_grads(
            g,
            second,
            Vjp {
                x,
                du: all(mv.ga),
                batch,
            },
            true,
            part,
            team,
        );
    }
    input_grad(p, second, ga, gb, n);
    // First Dense's ReLU and LayerNorm, then its Dense.
    ln_vjp_rows(gb, r.start, m, l - 1, true, with_params, team);
    team.sync();
    if let Some(g) = grads {
        let x = unsafe { mv.act[l - 2].range(0..batch * w) };
        let part = Some(mv.ln_part[l - 1]);
        layer_grads(
            g,
            first,
            Vjp {
                x,
                du: all(mv.gb),
                batch,
            },
            true,
            part,
            team,
        );
    }
    input_grad(p, first, gb, ga, n);
    kernels::add_assign(ga, gc);
}

/// The input layer: its ReLU and LayerNorm, then its Dense, from
/// dL/d h_0 in this thread's rows `ga`.
fn input_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    grads: Option<RowBuf<T>>,
    gin: Option<InputGrad<T>>,
    ga: &mut [T],
    team: Team<'_>,
) {
    let MemberPass {
        lay,
        p,
        input,
        batch,
        mv,
    } = m;
    let r = team.rows(batch);
    let n = r.len();
    let w = lay.layers[lay.layers.len() - 1].fan_in;
    let all = |b: RowBuf<T>| unsafe { b.range(0..batch * w) };
    let lo = &lay.layers[0];
    ln_vjp_rows(ga, r.start, m, 0, true, grads.is_some(), team);
    team.sync();
    if let Some(g) = grads {
        let part = Some(mv.ln_part[0]);
        layer_grads(
            g,
            lo,
            Vjp {
                x: input,
                du: all(mv.ga),
                batch,
            },
            true,
            part,
            team,
        );
    }
    if let Some(gi) = gin {
        gi.write(p, lo, ga, r.start, n);
    }
}
