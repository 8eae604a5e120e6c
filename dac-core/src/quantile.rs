//! BRO's distributional critic on host slices (Nauman et al., 2024, after
//! QR-DQN): each critic member predicts `N` quantiles of the return at the
//! midpoint fractions `tau_i = (2i + 1) / (2N)`, and learns them with the
//! quantile Huber loss. Source: BRO's `jaxrl/bro/critic.py:35-80`
//! (docs/references.md, BRO §2).
//!
//! Quantile arrays are `[k, batch, N]` row-major (member, row, quantile),
//! as the backend's ensemble output; targets are `[batch, N]`.

use crate::losses::Bootstrap;
use crate::real::Real;

/// The quantile fractions `tau_i = (2i + 1) / (2N)`, `i = 0..N-1`, into `out`.
pub fn midpoint_fractions<T: Real>(out: &mut [T]) {
    let n = out.len() as f64;
    for (i, t) in out.iter_mut().enumerate() {
        *t = T::of((2 * i + 1) as f64 / (2.0 * n));
    }
}

/// The member statistics of quantile `j` of row `b`: mean and population
/// std over the `k` members (for two members `(z1 + z2) / 2` and
/// `|z1 - z2| / 2`).
#[inline]
fn member_stats<T: Real>(z: &[T], k: usize, batch: usize, n: usize, b: usize, j: usize) -> (T, T) {
    let kt = T::of(k as f64);
    let mut mean = T::zero();
    for i in 0..k {
        mean += z[(i * batch + b) * n + j];
    }
    mean /= kt;
    let mut var = T::zero();
    for i in 0..k {
        let d = z[(i * batch + b) * n + j] - mean;
        var += d * d;
    }
    (mean, (var / kt).sqrt())
}

/// BRO's TD target per quantile from the target critic's `z_next`
/// `[k, batch, N]` at `(s', a')`:
/// `y_bj = r_b + gamma m_b (zbar_bj - alpha log pi(a'_b|s'_b))` with
/// `zbar_bj = mean_i z_ibj + beta * std_i z_ibj`, quantile by quantile, in
/// the library's convention `Q_mu + beta Q_sigma` (BRO's pessimism `p` is
/// `beta = -p`; BRO: 0, the members' mean, no min, no sorting). Writes `y`
/// `[batch, N]`.
pub(crate) fn quantile_td_target<T: Real>(
    reward: &[f32],
    mask: &[f32],
    z_next: &[T],
    k: usize,
    log_prob_next: &[T],
    terms: Bootstrap<T>,
    y: &mut [T],
) {
    let Bootstrap {
        alpha,
        discount,
        pessimism: beta,
    } = terms;
    let batch = reward.len();
    let n = y.len() / batch;
    for b in 0..batch {
        let scale = discount * T::of_f32(mask[b]);
        let r = T::of_f32(reward[b]);
        let ent = alpha * log_prob_next[b];
        for j in 0..n {
            let (mean, std) = member_stats(z_next, k, batch, n, b, j);
            y[b * n + j] = r + scale * (mean + beta * std - ent);
        }
    }
}

/// Interleaved partial sums of the quantile Huber loss's inner sum.
const LANES: usize = 16;

/// One target's terms of the quantile Huber loss at TD error `d`: the
/// weighted loss `|tau - 1{d < 0}| H_kappa(d)` and its weighted clipped
/// error `|tau - 1{d < 0}| clamp(d, -kappa, kappa)`, branch-free so that a
/// row's targets vectorise.
#[inline(always)]
fn huber_terms<T: Real>(d: T, tau: T, kappa: T) -> (T, T) {
    let half = T::of(0.5);
    let neg = d < T::zero();
    let w = if neg { T::one() - tau } else { tau };
    let a = d.abs();
    let small = a <= kappa;
    let h = if small {
        half * d * d
    } else {
        kappa * (a - half * kappa)
    };
    let clip = if small {
        d
    } else if neg {
        -kappa
    } else {
        kappa
    };
    (w * h, w * clip)
}

/// `sum_l acc[l]`, pairwise in a fixed order.
#[inline(always)]
fn pairwise<T: Real>(mut acc: [T; LANES]) -> T {
    let mut width = LANES;
    while width > 1 {
        width /= 2;
        for l in 0..width {
            acc[l] += acc[l + width];
        }
    }
    acc[0]
}

/// The quantile Huber loss summed over the `k` members, each member's
/// `(1 / (B N)) sum_b sum_i sum_j |tau_i - 1{d_bij < 0}| H_kappa(d_bij) / kappa`
/// with `d_bij = y_bj - q_bi` (sum over the predicted index `i`, mean over
/// the target index `j` and the batch, as QR-DQN and BRO's code). Writes
/// `d loss / d q` into `grad_q` `[k, batch, N]` and returns the loss.
///
/// This is the `N^2` part of BRO's critic step: the sum over targets `j`
/// runs in 16 interleaved partial sums (added pairwise, then the
/// leftover targets in order), one branch-free pass per predicted quantile.
pub fn quantile_huber_loss<T: Real>(
    q: &[T],
    y: &[T],
    taus: &[T],
    k: usize,
    kappa: T,
    grad_q: &mut [T],
) -> T {
    let n = taus.len();
    let batch = y.len() / n;
    let inv = T::one() / (T::of((batch * n) as f64) * kappa);
    let zero = T::zero();
    let body = n - n % LANES;
    let mut total = T::zero();
    for m in 0..k {
        for b in 0..batch {
            let yb = &y[b * n..(b + 1) * n];
            let row = (m * batch + b) * n;
            for i in 0..n {
                let qi = q[row + i];
                let tau = taus[i];
                let (mut loss, mut grad) = ([zero; LANES], [zero; LANES]);
                for ys in yb[..body].chunks_exact(LANES) {
                    for ((l, g), &yj) in loss.iter_mut().zip(grad.iter_mut()).zip(ys) {
                        let (h, c) = huber_terms(yj - qi, tau, kappa);
                        *l += h;
                        *g += c;
                    }
                }
                let (mut loss, mut grad) = (pairwise(loss), pairwise(grad));
                for &yj in &yb[body..] {
                    let (h, c) = huber_terms(yj - qi, tau, kappa);
                    loss += h;
                    grad += c;
                }
                total += loss;
                // d d_bij / d q_bi = -1.
                grad_q[row + i] = -grad * inv;
            }
        }
    }
    total * inv
}

/// The actors' objective on quantile critics: the batch mean of
/// `(1 / N) sum_j (mean_i q_ibj + beta * std_i q_ibj)` (BRO: `beta = 0`
/// for pi_c, the optimism `beta_o` for pi_o's `Q_ub`; the spread taken
/// per quantile, then averaged). Writes `scale * d bound / d q` into
/// `grad_q` `[k, batch, N]`.
pub(crate) fn quantile_bound_mean<T: Real>(
    q: &[T],
    k: usize,
    batch: usize,
    beta: T,
    scale: T,
    grad_q: &mut [T],
) -> T {
    let n = q.len() / (k * batch);
    let kt = T::of(k as f64);
    let norm = T::one() / T::of((batch * n) as f64);
    let mut total = T::zero();
    for b in 0..batch {
        for j in 0..n {
            let (mean, std) = member_stats(q, k, batch, n, b, j);
            total += mean + beta * std;
            for i in 0..k {
                let at = (i * batch + b) * n + j;
                // d std / d q_i = (q_i - mean) / (k std); zero where members agree.
                let dstd = if std > T::zero() {
                    (q[at] - mean) / (kt * std)
                } else {
                    T::zero()
                };
                grad_q[at] = scale * (T::one() / kt + beta * dstd) * norm;
            }
        }
    }
    total * norm
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd(mut f: impl FnMut(f64) -> f64) -> f64 {
        let h = 1e-6;
        (f(h) - f(-h)) / (2.0 * h)
    }

    #[test]
    fn fractions_are_midpoints() {
        let mut t = [0.0f64; 100];
        midpoint_fractions(&mut t);
        assert!((t[0] - 0.005).abs() < 1e-15 && (t[99] - 0.995).abs() < 1e-15);
        assert!((t[1] - 0.015).abs() < 1e-15);
    }

    /// The loss and gradient as the plain sequential sums over targets.
    fn huber_reference(
        q: &[f64],
        y: &[f64],
        taus: &[f64],
        k: usize,
        kappa: f64,
    ) -> (f64, Vec<f64>) {
        let n = taus.len();
        let batch = y.len() / n;
        let inv = 1.0 / ((batch * n) as f64 * kappa);
        let mut g = vec![0.0; q.len()];
        let mut total = 0.0;
        for m in 0..k {
            for b in 0..batch {
                for (i, &tau) in taus.iter().enumerate() {
                    let at = (m * batch + b) * n + i;
                    for &yj in &y[b * n..(b + 1) * n] {
                        let d = yj - q[at];
                        let w = (tau - if d < 0.0 { 1.0 } else { 0.0 }).abs();
                        let h = if d.abs() <= kappa {
                            0.5 * d * d
                        } else {
                            kappa * (d.abs() - 0.5 * kappa)
                        };
                        total += w * h;
                        g[at] -= w * d.clamp(-kappa, kappa) * inv;
                    }
                }
            }
        }
        (total * inv, g)
    }

    #[test]
    fn huber_loss_is_the_sum_over_every_target() {
        // 100 quantiles: the interleaved partial sums and the leftover
        // targets; errors on both sides of kappa and of zero.
        let (k, batch, n, kappa) = (2, 3, 100, 0.8);
        let q: Vec<f64> = (0..k * batch * n)
            .map(|i| ((i * 7 % 23) as f64 - 11.0) * 0.13)
            .collect();
        let y: Vec<f64> = (0..batch * n)
            .map(|i| ((i * 5 % 19) as f64 - 9.0) * 0.17)
            .collect();
        let mut taus = vec![0.0; n];
        midpoint_fractions(&mut taus);
        let mut g = vec![0.0; q.len()];
        let loss = quantile_huber_loss(&q, &y, &taus, k, kappa, &mut g);
        let (want, want_g) = huber_reference(&q, &y, &taus, k, kappa);
        assert!((loss - want).abs() < 1e-12 * want.abs(), "{loss} vs {want}");
        for (i, (a, b)) in g.iter().zip(&want_g).enumerate() {
            assert!((a - b).abs() < 1e-14, "{i}: {a} vs {b}");
        }
    }

    #[test]
    fn huber_loss_gradient_matches_finite_differences() {
        // Two members, batch 3, 5 quantiles; TD errors on both sides of kappa.
        let (k, batch, n) = (2, 3, 5);
        let q: Vec<f64> = (0..k * batch * n)
            .map(|i| ((i * 7 % 11) as f64 - 5.0) * 0.37)
            .collect();
        let y: Vec<f64> = (0..batch * n)
            .map(|i| ((i * 5 % 9) as f64 - 4.0) * 0.61)
            .collect();
        let mut taus = vec![0.0; n];
        midpoint_fractions(&mut taus);
        let mut g = vec![0.0; q.len()];
        let loss = quantile_huber_loss(&q, &y, &taus, k, 1.0, &mut g);
        assert!(loss > 0.0);
        let mut scratch = vec![0.0; q.len()];
        for i in 0..q.len() {
            let num = fd(|h| {
                let mut p = q.clone();
                p[i] += h;
                quantile_huber_loss(&p, &y, &taus, k, 1.0, &mut scratch)
            });
            assert!((num - g[i]).abs() < 1e-7, "{i}: {num} vs {}", g[i]);
        }
        // The stated closed form for one element, and the reductions: the
        // sum over members (each member's loss alone adds up).
        let d: Vec<f64> = (0..n).map(|j| y[j] - q[0]).collect();
        let want: f64 = -d
            .iter()
            .map(|&d| (taus[0] - if d < 0.0 { 1.0 } else { 0.0 }).abs() * d.clamp(-1.0, 1.0))
            .sum::<f64>()
            / (batch * n) as f64;
        assert!((g[0] - want).abs() < 1e-15);
        let l0 = quantile_huber_loss(&q[..batch * n], &y, &taus, 1, 1.0, &mut scratch);
        let l1 = quantile_huber_loss(&q[batch * n..], &y, &taus, 1, 1.0, &mut scratch);
        assert!((l0 + l1 - loss).abs() < 1e-12);
    }

    #[test]
    fn target_averages_members_per_quantile() {
        let (k, batch, n) = (2, 1, 3);
        let z = [1.0f64, 2.0, 3.0, 3.0, 0.0, 5.0];
        let mut y = vec![0.0; batch * n];
        quantile_td_target(
            &[1.0],
            &[1.0],
            &z,
            k,
            &[0.5],
            Bootstrap {
                alpha: 0.2,
                discount: 0.9,
                pessimism: 0.0,
            },
            &mut y,
        );
        for j in 0..n {
            let zbar = (z[j] + z[n + j]) / 2.0;
            assert!((y[j] - (1.0 + 0.9 * (zbar - 0.1))).abs() < 1e-15);
        }
        // Pessimism 1 (beta -1) subtracts |z1 - z2| / 2 quantile by quantile.
        quantile_td_target(
            &[1.0],
            &[0.0],
            &z,
            k,
            &[0.5],
            Bootstrap {
                alpha: 0.2,
                discount: 0.9,
                pessimism: -1.0,
            },
            &mut y,
        );
        assert_eq!(y, vec![1.0; 3], "mask 0: the reward alone");
        quantile_td_target(
            &[0.0],
            &[1.0],
            &z,
            k,
            &[0.0],
            Bootstrap {
                alpha: 0.2,
                discount: 1.0,
                pessimism: -1.0,
            },
            &mut y,
        );
        assert_eq!(y, vec![1.0, 0.0, 3.0]);
    }

    #[test]
    fn bound_gradient_matches_finite_differences() {
        let (k, batch, n) = (2, 2, 4);
        let q: Vec<f64> = (0..k * batch * n)
            .map(|i| ((i * 3 % 7) as f64) * 0.3)
            .collect();
        for beta in [0.0, 0.8] {
            let mut g = vec![0.0; q.len()];
            quantile_bound_mean(&q, k, batch, beta, -1.0, &mut g);
            let mut scratch = vec![0.0; q.len()];
            for i in 0..q.len() {
                let num = fd(|h| {
                    let mut p = q.clone();
                    p[i] += h;
                    -quantile_bound_mean(&p, k, batch, beta, 1.0, &mut scratch)
                });
                assert!(
                    (num - g[i]).abs() < 1e-7,
                    "beta {beta}, {i}: {num} vs {}",
                    g[i]
                );
            }
        }
    }
}
