//! The ensemble's mean and spread (eq. 4) and the generalised bound
//! `Q_mu + beta * Q_sigma` (eq. 5) that the TD target takes of the target
//! critic and the actors maximise (eq. 7's upper bound).

use crate::real::Real;

/// Mean and population std of the `k` ensemble values of row `j`:
/// `Q_mu = mean_i q_i`, `Q_sigma = sqrt(mean_i (q_i - Q_mu)^2)`.
/// For `k = 2` this is `(q1 + q2) / 2` and `|q1 - q2| / 2` (eq. 4).
#[inline]
pub fn ensemble_stats<T: Real>(q: &[T], k: usize, batch: usize, j: usize) -> (T, T) {
    let kt = T::of(k as f64);
    let mut mean = T::zero();
    for i in 0..k {
        mean += q[i * batch + j];
    }
    mean /= kt;
    let mut var = T::zero();
    for i in 0..k {
        let d = q[i * batch + j] - mean;
        var += d * d;
    }
    (mean, (var / kt).sqrt())
}

/// The generalised bound `Q_mu + beta * Q_sigma` (eq. 5; eq. 7's upper bound
/// with `beta = beta_ub`), averaged over the batch. Writes
/// `scale * d mean(bound) / d q` into `grad_q` `[k, batch]`.
pub fn bound_mean<T: Real>(
    q: &[T],
    k: usize,
    batch: usize,
    beta: T,
    scale: T,
    grad_q: &mut [T],
) -> T {
    let kt = T::of(k as f64);
    let bt = T::of(batch as f64);
    let mut total = T::zero();
    for j in 0..batch {
        let (mean, std) = ensemble_stats(q, k, batch, j);
        total += mean + beta * std;
        for i in 0..k {
            // d std / d q_i = (q_i - mean) / (k std); zero where the members agree.
            let dstd = if std > T::zero() {
                (q[i * batch + j] - mean) / (kt * std)
            } else {
                T::zero()
            };
            grad_q[i * batch + j] = scale * (T::one() / kt + beta * dstd) / bt;
        }
    }
    total / bt
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_pessimism_is_the_min_of_two_critics() {
        let q = [1.0f64, 5.0, -2.0, 3.0]; // members [1, 5] and [-2, 3]
        let (mut g, k, b) = ([0.0; 4], 2, 2);
        let m = bound_mean(&q, k, b, -1.0, 1.0, &mut g);
        assert!((m - (-2.0f64 + 3.0) / 2.0).abs() < 1e-12);
        let (mu, sd) = ensemble_stats(&q, k, b, 0);
        assert_eq!((mu, sd), (-0.5, 1.5));
        // The lower bound's gradient picks the smaller member.
        assert_eq!(g, [0.0, 0.0, 0.5, 0.5]);
    }
}
