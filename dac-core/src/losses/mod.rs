//! The paper's objectives on host slices, each returning its value and its
//! gradient with respect to its inputs. The agents chain these through the
//! backend's VJPs. Equation numbers refer to the paper.
//!
//! Ensemble outputs are `[k, batch]` row-major (member-major).
//!
//! One family of objectives per module, all re-exported here: `bound`
//! (eqs. 4-5), `critic` (eq. 1), `kl` (eq. 8) and `adjusters` (eqs. 3, 9,
//! 10); `categorical` is SimbaV2's critic loss.

mod adjusters;
mod bound;
pub mod categorical;
mod critic;
mod kl;

pub use adjusters::{OPTIMISM_FLOOR, kl_weight_loss, optimism_loss, temperature_loss};
pub use bound::{bound_mean, ensemble_stats};
pub use critic::{Bootstrap, critic_loss, td_target};
pub use kl::{NormalPair, kl_penalty, kl_penalty_conservative};

/// The central difference of `f` at `x`, for the modules' gradient checks.
#[cfg(test)]
fn fd(f: impl Fn(f64) -> f64, x: f64) -> f64 {
    let h = 1e-6;
    (f(x + h) - f(x - h)) / (2.0 * h)
}
