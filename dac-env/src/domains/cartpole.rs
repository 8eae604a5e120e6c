//! cartpole-balance, cartpole-balance_sparse, cartpole-swingup,
//! cartpole-swingup_sparse (`cartpole.xml`, one pole, not edited; RK4).
//!
//! The four differ in two switches only: the initial state (balance or
//! swing-up) and the reward (sparse indicator or smooth product).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{normal, uniform};
use crate::sim::{ObjKind, Sim, mat};
use crate::tolerance::{Sigmoid, gaussian, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("position", 3), ("velocity", 2)];

const fn info(name: &'static str, sets: &'static [PaperSet]) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets,
        action_dim: 1,
        n_sub_steps: 1,
        sizes: (2, 2, 1, 0),
    }
}

/// Static facts.
pub(crate) const BALANCE: TaskInfo = info("cartpole-balance", &[PaperSet::Table3]);
/// Static facts.
pub(crate) const BALANCE_SPARSE: TaskInfo = info("cartpole-balance_sparse", &[PaperSet::Table3]);
/// Static facts.
pub(crate) const SWINGUP: TaskInfo = info("cartpole-swingup", &[PaperSet::Table3]);
/// Static facts.
pub(crate) const SWINGUP_SPARSE: TaskInfo = info(
    "cartpole-swingup_sparse",
    &[PaperSet::Table2, PaperSet::Table3],
);

pub(crate) struct Cartpole {
    swing_up: bool,
    sparse: bool,
    slider: usize,
    hinge: usize,
    hinge_dof: usize,
    pole: usize,
}

impl Cartpole {
    /// `swing_up`: start hanging down (else near upright); `sparse`: the
    /// indicator reward (else the smooth product).
    pub(crate) fn load(swing_up: bool, sparse: bool) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("cartpole.xml")?;
        let task = Cartpole {
            swing_up,
            sparse,
            slider: sim.joint_qpos_adr("slider").map_err(sim_err)?,
            hinge: sim.joint_qpos_adr("hinge_1").map_err(sim_err)?,
            hinge_dof: sim.joint_dof_adr("hinge_1").map_err(sim_err)?,
            pole: sim.id(ObjKind::Body, "pole_1").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for Cartpole {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let (slider, hinge) = if self.swing_up {
            let slider = 0.01 * normal(rng);
            (slider, std::f64::consts::PI + 0.01 * normal(rng))
        } else {
            let slider = uniform(rng, -0.1, 0.1);
            (slider, uniform(rng, -0.034, 0.034))
        };
        sim.qpos_mut()[self.slider] = slider;
        sim.qpos_mut()[self.hinge] = hinge;
        for v in sim.qvel_mut() {
            *v = 0.01 * normal(rng);
        }
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let xmat = sim.xmat();
        out[0] = sim.qpos()[self.slider];
        out[1] = mat(xmat, self.pole, 2, 2);
        out[2] = mat(xmat, self.pole, 0, 2);
        out[3..5].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let cart = sim.qpos()[self.slider];
        let zz = mat(sim.xmat(), self.pole, 2, 2);
        if self.sparse {
            let centered = tolerance(cart, -0.25, 0.25, 0.0, Sigmoid::Gaussian, 0.1);
            let upright = tolerance(zz, 0.995, 1.0, 0.0, Sigmoid::Gaussian, 0.1);
            return centered * upright;
        }
        let upright = (zz + 1.0) / 2.0;
        let centered = (1.0 + gaussian(cart, 0.0, 0.0, 2.0)) / 2.0;
        let u = sim.ctrl()[0];
        let small_control = (4.0 + tolerance(u, 0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0)) / 5.0;
        let omega = sim.qvel()[self.hinge_dof];
        let small_velocity = (1.0 + gaussian(omega, 0.0, 0.0, 5.0)) / 2.0;
        upright * small_control * small_velocity * centered
    }
}
