//! Initial-state draws: uniform/normal helpers and dm_control's
//! `randomize_limited_and_rotational_joints`, and the rejection loop that
//! redraws them until the model is free of contacts.

use dac_core::env::EnvError;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

use crate::dmc::{TaskRng, sim_err};
use crate::sim::{JointType, Sim};

/// `U(lo, hi)` as numpy draws it: `lo + (hi - lo) * U[0, 1)`.
#[inline]
pub(crate) fn uniform(rng: &mut TaskRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A standard normal draw.
#[inline]
pub(crate) fn normal(rng: &mut TaskRng) -> f64 {
    StandardNormal.sample(rng)
}

/// A unit quaternion from 4 draws of `draw`, normalised.
pub(crate) fn normalised_quat(rng: &mut TaskRng, draw: fn(&mut TaskRng) -> f64) -> [f64; 4] {
    let mut q = [draw(rng), draw(rng), draw(rng), draw(rng)];
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    for x in &mut q {
        *x /= norm;
    }
    q
}

fn unit(rng: &mut TaskRng) -> f64 {
    rng.random::<f64>()
}

/// dm_control's `random_limited_quaternion`: a random axis (normalised N³)
/// and an angle `U(0, 1) * limit`.
fn limited_quat(rng: &mut TaskRng, limit: f64) -> [f64; 4] {
    let mut axis = [normal(rng), normal(rng), normal(rng)];
    let norm = axis.iter().map(|x| x * x).sum::<f64>().sqrt();
    for x in &mut axis {
        *x /= norm;
    }
    let angle = unit(rng) * limit;
    let (s, c) = (angle / 2.0).sin_cos();
    [c, s * axis[0], s * axis[1], s * axis[2]]
}

/// Loops over joints in id order: limited hinge/slide ← U(range); limited
/// ball ← random limited quaternion; unlimited hinge ← U(−π, π); unlimited
/// ball ← normalised N⁴; free joint quaternion ← normalised U(0,1)⁴.
/// Unlimited slides and free-joint positions are left as they are.
pub(crate) fn randomize_limited_and_rotational_joints(sim: &mut Sim, rng: &mut TaskRng) {
    use std::f64::consts::PI;
    for j in 0..sim.njnt() {
        let kind = sim.joint_type(j);
        let limited = sim.jnt_limited()[j] != 0;
        let (lo, hi) = (sim.jnt_range()[2 * j], sim.jnt_range()[2 * j + 1]);
        let adr = sim.jnt_qposadr()[j] as usize;
        let qpos = sim.qpos_mut();
        match (kind, limited) {
            (JointType::Hinge | JointType::Slide, true) => qpos[adr] = uniform(rng, lo, hi),
            (JointType::Ball, true) => qpos[adr..adr + 4].copy_from_slice(&limited_quat(rng, hi)),
            (JointType::Hinge, false) => qpos[adr] = uniform(rng, -PI, PI),
            (JointType::Ball, false) => {
                qpos[adr..adr + 4].copy_from_slice(&normalised_quat(rng, normal))
            }
            (JointType::Free, _) => {
                qpos[adr + 3..adr + 7].copy_from_slice(&normalised_quat(rng, unit))
            }
            (JointType::Slide, false) => {}
        }
    }
}

/// dm_control's rejection loop: joints drawn by
/// [`randomize_limited_and_rotational_joints`] (and a forward pass without
/// actuation) until the model has no contact, at most `attempts` draws;
/// `domain` names the task in the error.
pub(crate) fn contact_free_joints(
    sim: &mut Sim,
    rng: &mut TaskRng,
    attempts: usize,
    domain: &str,
) -> Result<(), EnvError> {
    for _ in 0..attempts {
        randomize_limited_and_rotational_joints(sim, rng);
        sim.forward_without_actuation().map_err(sim_err)?;
        if sim.ncon() == 0 {
            return Ok(());
        }
    }
    Err(EnvError::Other(format!(
        "{domain}: no contact-free initial state in {attempts} attempts"
    )))
}
