//! SimbaV2's categorical critic (github.com/dojeon-ai/SimbaV2,
//! `simbaV2_layer.py`'s `HyperCategoricalValue` and `simbaV2_update.py`'s
//! `categorical_td_loss`): a softmax over `bins` equally spaced values on
//! `[min_v, max_v]`, the TD target's distribution projected onto them, and
//! the cross-entropy between the two.

use crate::real::Real;

/// The bins' support: `v_i = min_v + i (max_v - min_v) / (bins - 1)`, as
/// `jnp.linspace`.
pub fn bin_values<T: Real>(min_v: f64, max_v: f64, bins: usize, out: &mut Vec<T>) {
    out.clear();
    let step = (max_v - min_v) / (bins - 1) as f64;
    out.extend((0..bins).map(|i| {
        if i + 1 == bins {
            T::of(max_v)
        } else {
            T::of(min_v + i as f64 * step)
        }
    }));
}

/// Per row of `logits` `[rows, bins]`: `log_softmax` into `log_probs`, its
/// exponent into `probs`, and the value `sum_i p_i v_i` into `value` `[rows]`.
pub fn softmax_value<T: Real>(
    logits: &[T],
    support: &[T],
    log_probs: &mut Vec<T>,
    probs: &mut Vec<T>,
    value: &mut Vec<T>,
) {
    let bins = support.len();
    log_probs.resize(logits.len(), T::zero());
    probs.resize(logits.len(), T::zero());
    value.resize(logits.len() / bins, T::zero());
    for (((z, lp), p), v) in logits
        .chunks_exact(bins)
        .zip(log_probs.chunks_exact_mut(bins))
        .zip(probs.chunks_exact_mut(bins))
        .zip(value.iter_mut())
    {
        let max = z.iter().copied().fold(T::neg_infinity(), T::max);
        let log_sum = z.iter().map(|&x| (x - max).exp()).sum::<T>().ln();
        *v = T::zero();
        for i in 0..bins {
            lp[i] = (z[i] - max) - log_sum;
            p[i] = lp[i].exp();
            *v += p[i] * support[i];
        }
    }
}

/// `d value / d logits = p_i (v_i - value)` per row, times `scale[row]`,
/// into `grad` `[rows, bins]`.
pub fn value_grad<T: Real>(probs: &[T], support: &[T], value: &[T], scale: &[T], grad: &mut [T]) {
    let bins = support.len();
    for (((g, p), &v), &s) in grad
        .chunks_exact_mut(bins)
        .zip(probs.chunks_exact(bins))
        .zip(value)
        .zip(scale)
    {
        for i in 0..bins {
            g[i] = s * p[i] * (support[i] - v);
        }
    }
}

/// The TD target's distribution on the bins: each bin `v_i` of the next
/// state's distribution `next_probs` `[rows, bins]` moves to
/// `clip(r + gamma mask (v_i - entropy), min_v, max_v)`, and its mass is
/// split between the two bins around it by distance (`categorical_td_loss`;
/// on a bin exactly, all to it). `entropy[row]` is `alpha log pi(a'|s')`.
pub fn project_target<T: Real>(
    next_probs: &[T],
    support: &[T],
    reward: &[f32],
    mask: &[f32],
    entropy: &[T],
    gamma: f64,
    target: &mut Vec<T>,
) {
    let bins = support.len();
    let (min_v, max_v) = (support[0], support[bins - 1]);
    let delta = (max_v - min_v) / T::of((bins - 1) as f64);
    target.clear();
    target.resize(next_probs.len(), T::zero());
    let gamma = T::of(gamma);
    for (r, (p, t)) in next_probs
        .chunks_exact(bins)
        .zip(target.chunks_exact_mut(bins))
        .enumerate()
    {
        let (rew, m) = (T::of_f32(reward[r]), T::of_f32(mask[r]));
        for i in 0..bins {
            let z = rew + gamma * (support[i] - entropy[r]) * m;
            let z = if z < min_v {
                min_v
            } else if z > max_v {
                max_v
            } else {
                z
            };
            let b = (z - min_v) / delta;
            let (l, u) = (b.floor(), b.ceil());
            let same = if l == u { T::one() } else { T::zero() };
            let (li, ui) = (l.to_usize().expect("a bin"), u.to_usize().expect("a bin"));
            t[li] += p[i] * (u + same - b);
            t[ui] += p[i] * (b - l);
        }
    }
}

/// `-mean_rows sum_i target_i log_probs_i`; its gradient with respect to
/// the logits, `(p_i sum_j target_j - target_i) / rows`, into `grad`.
pub fn cross_entropy<T: Real>(
    target: &[T],
    log_probs: &[T],
    probs: &[T],
    bins: usize,
    grad: &mut [T],
) -> T {
    let rows = target.len() / bins;
    let n = T::of(rows as f64);
    let mut total = T::zero();
    for (((t, lp), p), g) in target
        .chunks_exact(bins)
        .zip(log_probs.chunks_exact(bins))
        .zip(probs.chunks_exact(bins))
        .zip(grad.chunks_exact_mut(bins))
    {
        let mass = t.iter().copied().sum::<T>();
        let mut row = T::zero();
        for i in 0..bins {
            row += t[i] * lp[i];
            g[i] = (p[i] * mass - t[i]) / n;
        }
        total -= row;
    }
    total / n
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A target on a bin puts all its mass there; between two bins it splits
    /// by distance; past the range it lands on the end bin; done rows
    /// collapse to the reward.
    #[test]
    fn projection_splits_mass_by_distance() {
        let mut support = Vec::new();
        bin_values::<f64>(-2.0, 2.0, 5, &mut support);
        assert_eq!(support, vec![-2.0, -1.0, 0.0, 1.0, 2.0]);
        let mut p = vec![0.0; 5];
        p[2] = 1.0; // all mass on v = 0
        let mut t = Vec::new();
        // r = 0.25, not done, gamma 1, no entropy: 0 -> 0.25, 3/4 to bin 2, 1/4 to bin 3.
        project_target(&p, &support, &[0.25], &[1.0], &[0.0], 1.0, &mut t);
        assert_eq!(t, vec![0.0, 0.0, 0.75, 0.25, 0.0]);
        // On a bin exactly.
        project_target(&p, &support, &[1.0], &[1.0], &[0.0], 1.0, &mut t);
        assert_eq!(t, vec![0.0, 0.0, 0.0, 1.0, 0.0]);
        // Clipped at the top.
        project_target(&p, &support, &[7.0], &[1.0], &[0.0], 1.0, &mut t);
        assert_eq!(t, vec![0.0, 0.0, 0.0, 0.0, 1.0]);
        // Done: the reward alone (every bin to -1.5), whatever the next state.
        let uniform = vec![0.2; 5];
        project_target(&uniform, &support, &[-1.5], &[0.0], &[0.3], 0.99, &mut t);
        let want = [0.5, 0.5, 0.0, 0.0, 0.0];
        for (a, b) in t.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{t:?}");
        }
    }

    /// The cross-entropy's logit gradient against central differences.
    #[test]
    fn cross_entropy_gradient_matches_central_differences() {
        let bins = 4;
        let logits = vec![0.3, -1.2, 0.7, 0.1, 1.5, 0.2, -0.4, 0.0];
        let target = vec![0.1, 0.2, 0.3, 0.4, 0.0, 0.5, 0.5, 0.0];
        let support = vec![-1.0, 0.0, 1.0, 2.0];
        let loss = |z: &[f64]| {
            let (mut lp, mut p, mut v) = (Vec::new(), Vec::new(), Vec::new());
            softmax_value(z, &support, &mut lp, &mut p, &mut v);
            let mut g = vec![0.0; z.len()];
            cross_entropy(&target, &lp, &p, bins, &mut g)
        };
        let (mut lp, mut p, mut v) = (Vec::new(), Vec::new(), Vec::new());
        softmax_value(&logits, &support, &mut lp, &mut p, &mut v);
        let mut g = vec![0.0; logits.len()];
        cross_entropy(&target, &lp, &p, bins, &mut g);
        for k in 0..logits.len() {
            let (mut a, mut b) = (logits.clone(), logits.clone());
            a[k] += 1e-6;
            b[k] -= 1e-6;
            let fd = (loss(&a) - loss(&b)) / 2e-6;
            assert!((fd - g[k]).abs() < 1e-8, "{k}: {fd} vs {}", g[k]);
        }
        // And the value's gradient.
        let mut gv = vec![0.0; logits.len()];
        value_grad(&p, &support, &v, &[1.0, 1.0], &mut gv);
        for k in 0..logits.len() {
            let (mut a, mut b) = (logits.clone(), logits.clone());
            a[k] += 1e-6;
            b[k] -= 1e-6;
            let val = |z: &[f64]| {
                let (mut lp, mut p, mut v) = (Vec::new(), Vec::new(), Vec::new());
                softmax_value(z, &support, &mut lp, &mut p, &mut v);
                v[k / bins]
            };
            let fd = (val(&a) - val(&b)) / 2e-6;
            assert!((fd - gv[k]).abs() < 1e-8);
        }
    }
}
