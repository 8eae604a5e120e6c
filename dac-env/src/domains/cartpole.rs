//! cartpole-swingup_sparse (`cartpole.xml`, one pole, not edited; RK4).

use dac_core::env::EnvError;

use crate::dmc::{Task, TaskInfo, TaskRng, sim_err};
use crate::randomizers::normal;
use crate::sim::{ObjKind, Sim, mat};
use crate::tolerance::{Sigmoid, tolerance};

/// Static facts.
pub(crate) const SWINGUP_SPARSE: TaskInfo = TaskInfo {
    name: "cartpole-swingup_sparse",
    obs_dim: 5,
    action_dim: 1,
    n_sub_steps: 1,
    sizes: (2, 2, 1, 0),
};

pub(crate) struct Cartpole {
    slider: usize,
    hinge: usize,
    pole: usize,
}

impl Cartpole {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("cartpole.xml")?;
        let task = Cartpole {
            slider: sim.joint_qpos_adr("slider").map_err(sim_err)?,
            hinge: sim.joint_qpos_adr("hinge_1").map_err(sim_err)?,
            pole: sim.id(ObjKind::Body, "pole_1").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for Cartpole {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let slider = 0.01 * normal(rng);
        let hinge = std::f64::consts::PI + 0.01 * normal(rng);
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
        let centered = tolerance(cart, -0.25, 0.25, 0.0, Sigmoid::Gaussian, 0.1);
        let upright = tolerance(zz, 0.995, 1.0, 0.0, Sigmoid::Gaussian, 0.1);
        centered * upright
    }
}
