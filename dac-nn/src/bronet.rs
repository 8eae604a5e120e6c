//! BroNet's forward pass and hand-derived VJP for one ensemble member on the
//! faer backend (see [`dac_core::MlpSpec::bronet`]). Kept apart from the
//! plain MLP so that path is untouched.
//!
//! Forward: `h_0 = ReLU(LN(x W_0 + b_0))`; block `b` (hidden layers
//! `l = 2b + 1, 2b + 2`): `r = ReLU(LN(h W_l + b_l))`,
//! `h <- h + LN(r W_{l+1} + b_{l+1})`; head `h W_out + b_out`.
//!
//! Backward: at each add the incoming gradient goes both to the skip and into
//! the branch, whose VJP runs LN, Dense, ReLU+LN, Dense; the skip's share is
//! added to what the branch returns for the block's input.

use dac_core::backend::LAYER_NORM_EPS;
use faer::Accum;

use super::{FaerScalar, LayerOffsets, Layout, MemberTape, gemm, kernels, rm, rm_mut};

/// Forward pass of one member.
pub(crate) fn member_forward<T: FaerScalar>(
    lay: &Layout,
    p: &[T],
    input: &[T],
    batch: usize,
    mt: &mut MemberTape<T>,
    out: &mut [T],
) {
    let nl = lay.layers.len();
    let eps = T::of(LAYER_NORM_EPS);
    for (l, lo) in lay.layers.iter().enumerate() {
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        let w = rm(&p[lo.weight..], fi, fo);
        let bias = &p[lo.bias..lo.bias + fo];
        let (done, rest) = mt.act.split_at_mut(l);
        let x = if l == 0 { input } else { &done[l - 1][..] };
        let x = rm(x, batch, fi);
        if l + 1 == nl {
            gemm(rm_mut(out, batch, fo), Accum::Replace, x, w);
            kernels::add_bias(out, bias);
            continue;
        }
        let (s, t) = lo.ln.expect("a BroNet has LayerNorm on every hidden layer");
        let z = &mut mt.xhat[l];
        gemm(rm_mut(z, batch, fo), Accum::Replace, x, w);
        let (scale, shift) = (&p[s..s + fo], &p[t..t + fo]);
        if lay.spec.is_block_end(l) {
            let skip = &done[l - 2][..];
            kernels::bias_ln_add(
                z,
                &mut mt.rstd[l],
                &mut rest[0],
                bias,
                scale,
                shift,
                skip,
                eps,
            );
        } else {
            kernels::bias_ln_relu(z, &mut mt.rstd[l], &mut rest[0], bias, scale, shift, eps);
        }
    }
}

/// Writes layer `lo`'s weight and bias gradients (`x^T du`, `sum_rows du`)
/// into `g`; the bias gradient is zero when the bias is held at zero.
fn dense_grads<T: FaerScalar>(
    g: &mut [T],
    lo: &LayerOffsets,
    x: &[T],
    du: &[T],
    batch: usize,
    bias_trainable: bool,
) {
    let (fi, fo) = (lo.fan_in, lo.fan_out);
    let gb = &mut g[lo.bias..lo.bias + fo];
    if bias_trainable {
        kernels::col_sum(du, gb);
    } else {
        gb.fill(T::zero());
    }
    gemm(
        rm_mut(&mut g[lo.weight..], fi, fo),
        Accum::Replace,
        rm(x, batch, fi).transpose(),
        rm(du, batch, fo),
    );
}

/// The zeroed LayerNorm parameter gradients of `lo` inside `g`.
fn ln_grads<'g, T: FaerScalar>(
    g: Option<&'g mut [T]>,
    lo: &LayerOffsets,
) -> Option<(&'g mut [T], &'g mut [T])> {
    let (s, t) = lo.ln.expect("LayerNorm");
    let fo = lo.fan_out;
    g.map(|g| {
        let (gs, gt) = g[s..t + fo].split_at_mut(fo);
        gs.fill(T::zero());
        gt.fill(T::zero());
        (gs, gt)
    })
}

/// `dx = du W^T` for layer `lo`.
fn input_grad<T: FaerScalar>(p: &[T], lo: &LayerOffsets, du: &[T], dx: &mut [T], batch: usize) {
    let (fi, fo) = (lo.fan_in, lo.fan_out);
    gemm(
        rm_mut(dx, batch, fi),
        Accum::Replace,
        rm(du, batch, fo),
        rm(&p[lo.weight..], fi, fo).transpose(),
    );
}

#[allow(clippy::too_many_arguments)]
/// VJP of one member. `grads` is this member's parameter-gradient block,
/// `gin` its input gradient `[batch, input]`.
pub(crate) fn member_backward<T: FaerScalar>(
    lay: &Layout,
    p: &[T],
    input: &[T],
    batch: usize,
    mt: &mut MemberTape<T>,
    gout: &[T],
    mut grads: Option<&mut [T]>,
    gin: Option<&mut [T]>,
) {
    let nl = lay.layers.len();
    let MemberTape {
        act,
        xhat,
        rstd,
        ga,
        gb,
        gc,
        ..
    } = mt;
    let layers = &lay.layers;
    // Head: dL/d h_N into `ga`.
    let head = &layers[nl - 1];
    let w = head.fan_in;
    let n = batch * w;
    let du = &gout[..batch * head.fan_out];
    if let Some(g) = grads.as_deref_mut() {
        dense_grads(g, head, &act[nl - 2], du, batch, lay.spec.output_bias);
    }
    input_grad(p, head, du, &mut ga[..n], batch);
    // Blocks, last first: `ga` holds dL/d(residual stream after the block).
    let mut l = nl - 2;
    while l >= 2 {
        let (second, first) = (&layers[l], &layers[l - 1]);
        let skip = &mut gc[..n];
        skip.copy_from_slice(&ga[..n]);
        // Second Dense's LayerNorm, then its Dense.
        let du = &mut ga[..n];
        let sc = second.ln.expect("LayerNorm").0;
        kernels::ln_backward(
            du,
            &xhat[l],
            &rstd[l],
            &p[sc..sc + w],
            ln_grads(grads.as_deref_mut(), second),
        );
        if let Some(g) = grads.as_deref_mut() {
            dense_grads(g, second, &act[l - 1], du, batch, true);
        }
        let dr = &mut gb[..n];
        input_grad(p, second, du, dr, batch);
        // First Dense's ReLU and LayerNorm, then its Dense.
        let fc = first.ln.expect("LayerNorm").0;
        kernels::ln_relu_backward(
            dr,
            &act[l - 1],
            &xhat[l - 1],
            &rstd[l - 1],
            &p[fc..fc + w],
            ln_grads(grads.as_deref_mut(), first),
        );
        if let Some(g) = grads.as_deref_mut() {
            dense_grads(g, first, &act[l - 2], dr, batch, true);
        }
        input_grad(p, first, dr, &mut ga[..n], batch);
        kernels::add_assign(&mut ga[..n], &gc[..n]);
        l -= 2;
    }
    // Input layer: ReLU and LayerNorm, then its Dense.
    let lo = &layers[0];
    let du = &mut ga[..n];
    let s0 = lo.ln.expect("LayerNorm").0;
    kernels::ln_relu_backward(
        du,
        &act[0],
        &xhat[0],
        &rstd[0],
        &p[s0..s0 + w],
        ln_grads(grads.as_deref_mut(), lo),
    );
    if let Some(g) = grads {
        dense_grads(g, lo, input, du, batch, true);
    }
    if let Some(gi) = gin {
        input_grad(p, lo, du, gi, batch);
    }
}
