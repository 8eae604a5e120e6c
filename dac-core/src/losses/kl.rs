//! Eq. 8's closed-form KL between the optimistic and the conservative
//! actor's base Normals, differentiated on either side (pi_o's penalty in
//! eq. 7; pi_c's in the "+KL" ablation).

use crate::real::Real;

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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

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
}
