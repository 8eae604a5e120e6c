//! The host-side rows a critic of `[s, a]` reads and writes: its input
//! joined from observations and actions, and the action columns of its
//! input gradient. Every critic (the MLP ensemble, CrossQ's batch-renormalised
//! nets, SimbaV2's hyperspherical ones) uses the same two loops.

use crate::real::Real;

/// `[s, a]` rows of `obs` (f32, `od` wide) and `action` (`ad` wide) into
/// `out`, `rows` of them.
pub(crate) fn join_rows<T: Real>(
    obs: &[f32],
    action: &[T],
    (od, ad): (usize, usize),
    rows: usize,
    out: &mut Vec<T>,
) {
    out.resize(rows * (od + ad), T::zero());
    for (r, row) in out.chunks_exact_mut(od + ad).enumerate() {
        for (d, &s) in row[..od].iter_mut().zip(&obs[r * od..(r + 1) * od]) {
            *d = T::of_f32(s);
        }
        row[od..].copy_from_slice(&action[r * ad..(r + 1) * ad]);
    }
}

/// `action_grad += ` the action columns of `input_grad`, the `[s, a]`
/// input gradient of `rows` rows (`od` observation and `ad` action
/// columns): one critic's share of dQ/da.
pub(crate) fn add_action_columns<T: Real>(
    input_grad: &[T],
    (od, ad): (usize, usize),
    rows: usize,
    action_grad: &mut [T],
) {
    let w = od + ad;
    for j in 0..rows {
        for a in 0..ad {
            action_grad[j * ad + a] += input_grad[j * w + od + a];
        }
    }
}
