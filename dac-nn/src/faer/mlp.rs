//! The plain MLP's forward pass and hand-derived VJP for one ensemble member
//! (BroNet's are in `bronet`). The team sharing a pass splits the batch's
//! rows for the row-local steps and the reductions over rows by columns,
//! with one barrier per layer of the backward pass.

use dac_core::backend::LAYER_NORM_EPS;

use super::FaerScalar;
use super::kernels;
use super::layer::{InputGrad, Vjp, layer_grads, ln_vjp_rows};
use super::layernorm;
use super::pool::Team;
use super::products::{Route, forward_product, input_product, rm};
use super::tape::{MemberPass, RowBuf};

/// Forward pass of one member over this thread's rows of the batch (every
/// operation is row-local, so the threads need no barrier).
pub(super) fn member_forward<T: FaerScalar>(m: MemberPass<'_, T>, out: RowBuf<T>, team: Team<'_>) {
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
        // SAFETY (all views below): this thread alone writes rows `r` of
        // this member's buffers during the pass, and reads only those.
        let x = if l == 0 {
            &input[r.start * fi..r.end * fi]
        } else {
            unsafe { mv.act[l - 1].rows(fi, r.clone()) }
        };
        if l + 1 == nl {
            let o = unsafe { out.rows_mut(fo, r.clone()) };
            forward_product(o, rm(x, n, fi), w, Route::Backend);
            kernels::add_bias(o, bias);
        } else if let Some((s, t)) = lo.ln {
            let z = unsafe { mv.xhat[l].rows_mut(fo, r.clone()) };
            forward_product(z, rm(x, n, fi), w, Route::Backend);
            layernorm::bias_ln_relu(
                z,
                unsafe { mv.rstd[l].rows_mut(1, r.clone()) },
                unsafe { mv.act[l].rows_mut(fo, r.clone()) },
                layernorm::NormedBias {
                    bias,
                    scale: &p[s..s + fo],
                    shift: &p[t..t + fo],
                    eps,
                },
            );
        } else {
            let a = unsafe { mv.act[l].rows_mut(fo, r.clone()) };
            forward_product(a, rm(x, n, fi), w, Route::Backend);
            kernels::bias_relu(a, bias);
        }
    }
}

/// VJP of one member, shared by the team: each thread takes its rows of
/// every row-local step (`dx = du W^T`, the ReLU and LayerNorm backward) and
/// its share of the reductions over rows (weight-gradient rows, bias and
/// LayerNorm columns), with one barrier per layer between the two. `grads`
/// is this member's parameter-gradient block, `gin` where its input
/// gradient goes.
pub(super) fn member_backward<T: FaerScalar>(
    m: MemberPass<'_, T>,
    gout: &[T],
    grads: Option<RowBuf<T>>,
    gin: Option<InputGrad<T>>,
    team: Team<'_>,
) {
    let MemberPass {
        lay,
        p,
        input,
        batch,
        mv,
    } = m;
    let nl = lay.layers.len();
    let r = team.rows(batch);
    let n = r.len();
    // `cur` holds dL/d(pre-activation) of layer l (for the output layer, the
    // incoming gradient itself); `next` receives dL/d(input of layer l).
    let (mut cur, mut next) = (mv.ga, mv.gb);
    for l in (0..nl).rev() {
        let lo = &lay.layers[l];
        let (fi, fo) = (lo.fan_in, lo.fan_out);
        // SAFETY (all views below): rows of `cur` were written by their
        // threads before the barrier that ended the previous layer; this
        // layer writes only this thread's rows of `next` and its own share
        // of the gradient block.
        let du: &[T] = if l + 1 == nl {
            &gout[..batch * fo]
        } else {
            unsafe { cur.range(0..batch * fo) }
        };
        let x = if l == 0 {
            input
        } else {
            unsafe { mv.act[l - 1].range(0..batch * fi) }
        };
        if let Some(g) = grads {
            let hidden = l + 1 < nl;
            let part = if hidden {
                lo.ln.map(|_| mv.ln_part[l])
            } else {
                None
            };
            let bias_trainable = hidden || lay.spec.output_bias;
            layer_grads(g, lo, Vjp { x, du, batch }, bias_trainable, part, team);
        }
        let du_rows = &du[r.start * fo..r.end * fo];
        if l == 0 {
            if let Some(gi) = gin {
                gi.write(p, lo, du_rows, r.start, n);
            }
            break;
        }
        let (w, du_own) = (rm(&p[lo.weight..], fi, fo), rm(du_rows, n, fo));
        let dx = unsafe { next.rows_mut(fi, r.clone()) };
        input_product(dx, du_own, w);
        // Through layer l-1's activation (and LayerNorm) to its pre-activation.
        let prev = &lay.layers[l - 1];
        match prev.ln {
            Some(_) => {
                let with_params = grads.is_some();
                ln_vjp_rows(dx, r.start, m, l - 1, true, with_params, team);
            }
            None => kernels::relu_backward(dx, unsafe { mv.act[l - 1].rows(fi, r.clone()) }),
        }
        std::mem::swap(&mut cur, &mut next);
        team.sync();
    }
}
