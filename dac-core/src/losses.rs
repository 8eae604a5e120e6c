//! The paper's objectives on host slices, each returning its value and its
//! gradient with respect to its inputs. The agents chain these through the
//! backend's VJPs. Equation numbers refer to the paper.
//!
//! Ensemble outputs are `[k, batch]` row-major (member-major).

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

/// One element of eq. 8, KL(N(m_o, s_o) || N(m_c, s_c)), with the pieces its
/// gradients need: `(term, m_o - m_c, 1 / s_c^2, s_o^2 / s_c^2)`.
#[inline]
fn kl_element<T: Real>(mo: T, lo: T, mc: T, lc: T) -> (T, T, T, T) {
    let half = T::of(0.5);
    let ratio = (T::of(2.0) * (lo - lc)).exp(); // s_o^2 / s_c^2
    let dm = mo - mc;
    let inv_var_c = (-T::of(2.0) * lc).exp();
    let term = (lc - lo) + half * ratio + half * dm * dm * inv_var_c - half;
    (term, dm, inv_var_c, ratio)
}

/// The base Normals of the optimistic and the conservative actor on one
/// batch, each `[batch, dim]`: `(m_o, log s_o)` and `(m_c, log s_c)`.
#[derive(Clone, Copy, Debug)]
pub struct NormalPair<'a, T> {
    /// m_o.
    pub mean_o: &'a [T],
    /// log s_o.
    pub log_std_o: &'a [T],
    /// m_c.
    pub mean_c: &'a [T],
    /// log s_c.
    pub log_std_c: &'a [T],
    /// |A|.
    pub dim: usize,
}

/// Eq. 8's closed-form KL between the optimistic and conservative base
/// Normals, per state `sum_i [log(s_c/s_o) + (s_o^2 + (m_o - m_c)^2)/(2 s_c^2) - 1/2]`
/// (the released code's orientation, KL(N_o || N_c)), with unscaled stds.
/// Returns the batch mean; writes `weight * d mean(KL) / d (m_o, log s_o)`
/// into `grad_mean`, `grad_log_std`, and the batch mean of each dimension's
/// term into `per_dim` `[dim]`.
pub fn kl_penalty<T: Real>(
    pair: NormalPair<'_, T>,
    weight: T,
    grad_mean: &mut [T],
    grad_log_std: &mut [T],
    per_dim: &mut [T],
) -> T {
    let NormalPair {
        mean_o,
        log_std_o,
        mean_c,
        log_std_c,
        dim,
    } = pair;
    let batch = mean_o.len() / dim;
    let bt = T::of(batch as f64);
    per_dim.iter_mut().for_each(|x| *x = T::zero());
    let mut total = T::zero();
    for j in 0..batch {
        for (i, acc) in per_dim.iter_mut().enumerate().take(dim) {
            let n = j * dim + i;
            let (term, dm, inv_var_c, ratio) =
                kl_element(mean_o[n], log_std_o[n], mean_c[n], log_std_c[n]);
            total += term;
            *acc += term / bt;
            grad_mean[n] = weight * dm * inv_var_c / bt;
            grad_log_std[n] = weight * (ratio - T::one()) / bt;
        }
    }
    total / bt
}

/// The "+KL" ablation's penalty on the conservative side: the same batch-mean
/// KL(N_o || N_c) as [`kl_penalty`], differentiated in pi_c's `(m_c, log s_c)`
/// instead: `d/dm_c = -(m_o - m_c)/s_c^2`,
/// `d/dlog s_c = 1 - (s_o^2 + (m_o - m_c)^2)/s_c^2`, times `weight / batch`.
pub fn kl_penalty_conservative<T: Real>(
    pair: NormalPair<'_, T>,
    weight: T,
    grad_mean_c: &mut [T],
    grad_log_std_c: &mut [T],
) -> T {
    let NormalPair {
        mean_o,
        log_std_o,
        mean_c,
        log_std_c,
        dim,
    } = pair;
    let batch = mean_o.len() / dim;
    let bt = T::of(batch as f64);
    let mut total = T::zero();
    for n in 0..batch * dim {
        let (term, dm, inv_var_c, ratio) =
            kl_element(mean_o[n], log_std_o[n], mean_c[n], log_std_c[n]);
        total += term;
        grad_mean_c[n] = -weight * dm * inv_var_c / bt;
        grad_log_std_c[n] = weight * (T::one() - ratio - dm * dm * inv_var_c) / bt;
    }
    total / bt
}

/// Eq. 3 in its SAC form `alpha (H - H*)` with `alpha = exp(p)`: returns
/// the loss and `d loss / d p`. A positive gradient (entropy above target)
/// lowers alpha.
pub fn temperature_loss(log_alpha: f64, entropy: f64, target_entropy: f64) -> (f64, f64) {
    let alpha = log_alpha.exp();
    let l = alpha * (entropy - target_entropy);
    (l, l)
}

/// Where the optimism barrier engages: below this beta_ub the adjuster
/// pushes beta_ub back up whatever the KL says.
pub const OPTIMISM_FLOOR: f64 = -0.999;

/// Eq. 9 with `beta_ub = exp(p) - 1` (so beta_ub > beta_lb = -1):
/// `(beta_ub + 1) (KL/|A| - KL*)`, plus, below [`OPTIMISM_FLOOR`], the
/// barrier `-(beta_ub + 1)` that pushes it back up. Returns the loss and
/// `d loss / d p`.
pub fn optimism_loss(log_shifted_beta: f64, kl_per_dim: f64, target_kl: f64) -> (f64, f64) {
    let shifted = log_shifted_beta.exp(); // beta_ub + 1
    let mut l = shifted * (kl_per_dim - target_kl);
    if shifted - 1.0 < OPTIMISM_FLOOR {
        l -= shifted;
    }
    (l, l)
}

/// Eq. 10 with `tau = exp(p)`: `-tau (KL/|A| - KL*)`. Returns the loss and
/// `d loss / d p`. KL above target raises tau.
pub fn kl_weight_loss(log_tau: f64, kl_per_dim: f64, target_kl: f64) -> (f64, f64) {
    let l = -log_tau.exp() * (kl_per_dim - target_kl);
    (l, l)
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
    fn kl_is_zero_for_equal_policies_and_positive_otherwise() {
        let m = [0.3f64, -0.2];
        let l = [-0.5f64, 0.1];
        let (mut gm, mut gl, mut pd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        assert_eq!(
            kl_penalty(
                NormalPair {
                    mean_o: &m,
                    log_std_o: &l,
                    mean_c: &m,
                    log_std_c: &l,
                    dim: 2
                },
                1.0,
                &mut gm,
                &mut gl,
                &mut pd
            ),
            0.0
        );
        let m2 = [0.5f64, -0.2];
        assert!(
            kl_penalty(
                NormalPair {
                    mean_o: &m2,
                    log_std_o: &l,
                    mean_c: &m,
                    log_std_c: &l,
                    dim: 2
                },
                1.0,
                &mut gm,
                &mut gl,
                &mut pd
            ) > 0.0
        );
    }
}

#[cfg(test)]
mod checks {
    use super::*;
    use crate::optim::{AdamHyper, ScalarAdam};
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn closed_form_kl_matches_monte_carlo() {
        // KL(N_o || N_c) = E_{x ~ N_o}[log N_o(x) - log N_c(x)].
        let (mo, lo, mc, lc) = (
            [0.4f64, -1.0],
            [-0.3f64, 0.2],
            [-0.1f64, -0.5],
            [0.1f64, -0.4],
        );
        let (mut gm, mut gl, mut pd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let closed = kl_penalty(
            NormalPair {
                mean_o: &mo,
                log_std_o: &lo,
                mean_c: &mc,
                log_std_c: &lc,
                dim: 2,
            },
            1.0,
            &mut gm,
            &mut gl,
            &mut pd,
        );
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let n = 400_000;
        let mut mc_sum = 0.0;
        for _ in 0..n {
            for i in 0..2 {
                let (so, sc) = (lo[i].exp(), lc[i].exp());
                let x = mo[i] + so * rng.sample::<f64, _>(StandardNormal);
                let log_n = |m: f64, s: f64| -0.5 * ((x - m) / s).powi(2) - s.ln();
                mc_sum += log_n(mo[i], so) - log_n(mc[i], sc);
            }
        }
        let estimate = mc_sum / n as f64;
        assert!(
            (closed - estimate).abs() < 0.01,
            "closed {closed} vs MC {estimate}"
        );
    }

    fn fd(f: impl Fn(f64) -> f64, x: f64) -> f64 {
        let h = 1e-6;
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    #[test]
    fn scalar_loss_gradients_match_central_differences() {
        for p in [-1.3, 0.0, 0.8] {
            for (kl, ent) in [(0.2, -1.0), (0.9, 2.0)] {
                let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-12);
                assert!(
                    rel(
                        temperature_loss(p, ent, -3.0).1,
                        fd(|x| temperature_loss(x, ent, -3.0).0, p)
                    ) < 1e-6
                );
                assert!(
                    rel(
                        optimism_loss(p, kl, 0.5).1,
                        fd(|x| optimism_loss(x, kl, 0.5).0, p)
                    ) < 1e-6
                );
                assert!(
                    rel(
                        kl_weight_loss(p, kl, 0.5).1,
                        fd(|x| kl_weight_loss(x, kl, 0.5).0, p)
                    ) < 1e-6
                );
            }
        }
    }

    #[test]
    fn kl_gradient_matches_central_differences() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let mut r = |n| {
            (0..n)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect::<Vec<_>>()
        };
        let (mo, lo, mc, lc) = (r(6), r(6), r(6), r(6));
        let (mut gm, mut gl, mut pd) = (vec![0.0; 6], vec![0.0; 6], vec![0.0; 3]);
        kl_penalty(
            NormalPair {
                mean_o: &mo,
                log_std_o: &lo,
                mean_c: &mc,
                log_std_c: &lc,
                dim: 3,
            },
            2.5,
            &mut gm,
            &mut gl,
            &mut pd,
        );
        let value = |mo: &[f64], lo: &[f64]| {
            let (mut a, mut b, mut c) = (vec![0.0; 6], vec![0.0; 6], vec![0.0; 3]);
            2.5 * kl_penalty(
                NormalPair {
                    mean_o: mo,
                    log_std_o: lo,
                    mean_c: &mc,
                    log_std_c: &lc,
                    dim: 3,
                },
                1.0,
                &mut a,
                &mut b,
                &mut c,
            )
        };
        for i in 0..6 {
            let h = 1e-6;
            let (mut p, mut m) = (mo.clone(), mo.clone());
            p[i] += h;
            m[i] -= h;
            let f = (value(&p, &lo) - value(&m, &lo)) / (2.0 * h);
            assert!((f - gm[i]).abs() < 1e-6 * f.abs().max(1.0), "mean {i}");
            let (mut p, mut m) = (lo.clone(), lo.clone());
            p[i] += h;
            m[i] -= h;
            let f = (value(&mo, &p) - value(&mo, &m)) / (2.0 * h);
            assert!((f - gl[i]).abs() < 1e-6 * f.abs().max(1.0), "log_std {i}");
        }
    }

    #[test]
    fn conservative_kl_gradient_matches_central_differences() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(19);
        let mut r = |n| {
            (0..n)
                .map(|_| rng.sample::<f64, _>(StandardNormal))
                .collect::<Vec<_>>()
        };
        let (mo, lo, mc, lc) = (r(6), r(6), r(6), r(6));
        let (mut gm, mut gl) = (vec![0.0; 6], vec![0.0; 6]);
        let kl = kl_penalty_conservative(
            NormalPair {
                mean_o: &mo,
                log_std_o: &lo,
                mean_c: &mc,
                log_std_c: &lc,
                dim: 3,
            },
            2.5,
            &mut gm,
            &mut gl,
        );
        // The same KL as pi_o's side computes.
        let (mut a, mut b, mut c) = (vec![0.0; 6], vec![0.0; 6], vec![0.0; 3]);
        assert_eq!(
            kl,
            kl_penalty(
                NormalPair {
                    mean_o: &mo,
                    log_std_o: &lo,
                    mean_c: &mc,
                    log_std_c: &lc,
                    dim: 3
                },
                1.0,
                &mut a,
                &mut b,
                &mut c
            )
        );
        let value = |mc: &[f64], lc: &[f64]| {
            let (mut a, mut b) = (vec![0.0; 6], vec![0.0; 6]);
            2.5 * kl_penalty_conservative(
                NormalPair {
                    mean_o: &mo,
                    log_std_o: &lo,
                    mean_c: mc,
                    log_std_c: lc,
                    dim: 3,
                },
                1.0,
                &mut a,
                &mut b,
            )
        };
        for i in 0..6 {
            let h = 1e-6;
            let (mut p, mut m) = (mc.clone(), mc.clone());
            p[i] += h;
            m[i] -= h;
            let f = (value(&p, &lc) - value(&m, &lc)) / (2.0 * h);
            assert!((f - gm[i]).abs() < 1e-6 * f.abs().max(1.0), "mean {i}");
            let (mut p, mut m) = (lc.clone(), lc.clone());
            p[i] += h;
            m[i] -= h;
            let f = (value(&mc, &p) - value(&mc, &m)) / (2.0 * h);
            assert!((f - gl[i]).abs() < 1e-6 * f.abs().max(1.0), "log_std {i}");
        }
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

    /// `steps` Adam steps of both adjusters (lr 3e-5, beta1 0.5, as in
    /// the paper) at a fixed KL per dimension against target 0.5, from
    /// `beta_ub = init_beta`, `tau = 1`. Returns the final beta_ub, the final
    /// tau and the lowest beta_ub reached after the first half of the steps.
    fn adjust(kl: f64, steps: usize, init_beta: f64) -> (f64, f64, f64) {
        let hyper = AdamHyper {
            lr: 3e-5,
            beta1: 0.5,
            ..AdamHyper::NETWORK
        };
        let mut beta = ScalarAdam::new((init_beta + 1.0f64).ln(), hyper);
        let mut tau = ScalarAdam::new(0.0, hyper);
        let mut lowest = f64::INFINITY;
        for i in 0..steps {
            beta.step(optimism_loss(beta.value, kl, 0.5).1);
            tau.step(kl_weight_loss(tau.value, kl, 0.5).1);
            if i >= steps / 2 {
                lowest = lowest.min(beta.value.exp() - 1.0);
            }
        }
        (beta.value.exp() - 1.0, tau.value.exp(), lowest)
    }

    #[test]
    fn adjusters_move_the_right_way() {
        // KL under target: beta_ub rises, tau falls.
        let (beta, tau, _) = adjust(0.1, 1000, 0.0);
        assert!(beta > 0.0 && tau < 1.0, "beta {beta} tau {tau}");
        // KL above target: beta_ub falls, tau rises.
        let (beta, tau, _) = adjust(2.0, 1000, 0.0);
        assert!(beta < 0.0 && tau > 1.0, "beta {beta} tau {tau}");
    }

    #[test]
    fn barrier_holds_beta_ub_at_the_floor() {
        // KL just above target (1.2 vs 0.5) for 200,000 steps from near the
        // floor: eq. 9 alone drives log(beta_ub + 1) down by ~lr per step, to
        // beta_ub ~ -1 + 1e-5 and below; the barrier -(beta_ub + 1) below
        // -0.999 outweighs the pull (0.7 < 1) and holds beta_ub at the
        // released code's clip, -0.999, to within one Adam step.
        let (beta, _, lowest) = adjust(1.2, 200_000, -0.998);
        assert!(
            lowest >= -0.9991,
            "beta_ub sank to {lowest} below the barrier at {OPTIMISM_FLOOR}"
        );
        assert!(beta < -0.998, "beta_ub {beta} should sit at the floor");
    }

    #[test]
    fn barrier_gradient_matches_central_differences_below_the_floor() {
        // exp(p) - 1 < -0.999 for p < ln(1e-3) = -6.9, where the barrier is on.
        for p in [-9.0f64, -8.0, -7.2] {
            assert!(p.exp() - 1.0 < OPTIMISM_FLOOR);
            for kl in [0.2, 1.2, 3.0] {
                let analytic = optimism_loss(p, kl, 0.5).1;
                let numeric = fd(|x| optimism_loss(x, kl, 0.5).0, p);
                assert!(
                    (analytic - numeric).abs() <= 1e-6 * analytic.abs().max(1e-12),
                    "p {p} kl {kl}: analytic {analytic} numeric {numeric}"
                );
                // The barrier's own part: -(beta_ub + 1) added to eq. 9.
                let plain = p.exp() * (kl - 0.5);
                assert!((analytic - (plain - p.exp())).abs() < 1e-15);
            }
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
