//! The scalar adjusters' losses in their log-parameters: the temperature
//! alpha (eq. 3), the optimism beta_ub with its barrier (eq. 9) and the KL
//! weight tau (eq. 10).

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
    use crate::losses::fd;
    use crate::optim::{AdamHyper, ScalarAdam};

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
}
