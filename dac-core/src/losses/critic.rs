//! Eq. 1: the TD target and the critic's squared-error loss.

use super::ensemble_stats;
use crate::real::Real;

/// The scalars of a TD target (eq. 1): the temperature of its entropy
/// term, the discount, and the bound `Q_mu + pessimism * Q_sigma` it takes
/// of the target ensemble (-1: the two-member minimum; 0: the mean).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bootstrap<T> {
    /// alpha (0 for TD3).
    pub alpha: T,
    /// gamma.
    pub discount: T,
    /// beta_lb in eq. 5's `Q_lb = Q_mu + beta_lb Q_sigma`.
    pub pessimism: T,
}

/// Eq. 1's TD target `y = r + gamma * mask * (Q_lb(s', a') - alpha log pi(a'|s'))`
/// from the target critic's `q_next` `[k, batch]`.
pub fn td_target<T: Real>(
    reward: &[f32],
    mask: &[f32],
    q_next: &[T],
    k: usize,
    log_prob_next: &[T],
    terms: Bootstrap<T>,
    y: &mut [T],
) {
    let Bootstrap {
        alpha,
        discount,
        pessimism,
    } = terms;
    let batch = y.len();
    for j in 0..batch {
        let (mean, std) = ensemble_stats(q_next, k, batch, j);
        let q_lb = mean + pessimism * std;
        y[j] = T::of_f32(reward[j])
            + discount * T::of_f32(mask[j]) * (q_lb - alpha * log_prob_next[j]);
    }
}

/// Eq. 1's critic loss, summed over members and averaged over the batch:
/// `sum_i mean_j (q_ij - y_j)^2`. Writes `d loss / d q` into `grad_q`.
pub fn critic_loss<T: Real>(q: &[T], y: &[T], k: usize, grad_q: &mut [T]) -> T {
    let batch = y.len();
    let bt = T::of(batch as f64);
    let mut loss = T::zero();
    for i in 0..k {
        for j in 0..batch {
            let d = q[i * batch + j] - y[j];
            loss += d * d;
            grad_q[i * batch + j] = T::of(2.0) * d / bt;
        }
    }
    loss / bt
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::losses::{bound_mean, fd};

    #[test]
    fn td_target_bootstraps_unless_terminal() {
        let q_next = [2.0f64, 4.0, 2.0, 4.0];
        let mut y = [0.0; 2];
        td_target(
            &[1.0, 1.0],
            &[1.0, 0.0],
            &q_next,
            2,
            &[0.5, 0.5],
            Bootstrap {
                alpha: 0.2,
                discount: 0.9,
                pessimism: -1.0,
            },
            &mut y,
        );
        assert!((y[0] - (1.0 + 0.9 * (2.0 - 0.1))).abs() < 1e-12);
        assert_eq!(y[1], 1.0);
    }

    #[test]
    fn critic_and_bound_gradients_match_central_differences() {
        let q = [0.3f64, -1.2, 2.0, 0.1, 0.5, 0.9, -0.4, 1.7, 0.0];
        let (k, b) = (3, 3);
        let y = [0.2, -0.5, 1.0];
        let mut g = [0.0; 9];
        critic_loss(&q, &y, k, &mut g);
        let mut gb = [0.0; 9];
        bound_mean(&q, k, b, 0.7, -2.0, &mut gb);
        for i in 0..9 {
            let f = |x: f64| {
                let mut qq = q;
                qq[i] = x;
                let mut s = [0.0; 9];
                critic_loss(&qq, &y, k, &mut s)
            };
            assert!((fd(f, q[i]) - g[i]).abs() < 1e-6);
            let f = |x: f64| {
                let mut qq = q;
                qq[i] = x;
                let mut s = [0.0; 9];
                -2.0 * bound_mean(&qq, k, b, 0.7, 1.0, &mut s)
            };
            assert!((fd(f, q[i]) - gb[i]).abs() < 1e-6);
        }
    }

    #[test]
    fn td_target_interpolates_min_mean_and_bound_of_distinct_members() {
        // Two members that differ: Q1 = 1, Q2 = 5 (mean 3, std 2) in row 0,
        // Q1 = 4, Q2 = -2 (mean 1, std 3) in row 1.
        let q_next = [1.0f64, 4.0, 5.0, -2.0];
        let (r, mask, logp) = ([0.5f32, -1.0], [1.0f32, 1.0], [0.2f64, -0.4]);
        let (alpha, gamma) = (0.1, 0.9);
        let target = |pessimism: f64| {
            let mut y = [0.0; 2];
            td_target(
                &r,
                &mask,
                &q_next,
                2,
                &logp,
                Bootstrap {
                    alpha,
                    discount: gamma,
                    pessimism,
                },
                &mut y,
            );
            y
        };
        let expect = |q: [f64; 2]| {
            [
                0.5 + gamma * (q[0] - alpha * 0.2),
                -1.0 + gamma * (q[1] - alpha * -0.4),
            ]
        };
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12;
        // beta_lb = -1: the minimum of the two members.
        assert!(close(target(-1.0), expect([1.0, -2.0])));
        // 0: their mean.
        assert!(close(target(0.0), expect([3.0, 1.0])));
        // -0.5: eq. 5, Q_mu + beta Q_sigma = (3 - 1, 1 - 1.5).
        assert!(close(target(-0.5), expect([2.0, -0.5])));
        // Three members, eq. 5 with the population std: mean 2, std sqrt(8/3).
        let q3 = [0.0f64, 2.0, 4.0];
        let mut y = [0.0; 1];
        td_target(
            &[0.0],
            &[1.0],
            &q3,
            3,
            &[0.0],
            Bootstrap {
                alpha: 0.0,
                discount: 1.0,
                pessimism: -0.5,
            },
            &mut y,
        );
        assert!((y[0] - (2.0 - 0.5 * (8.0f64 / 3.0).sqrt())).abs() < 1e-12);
    }
}
