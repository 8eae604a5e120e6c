//! pendulum-swingup (`pendulum.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::uniform;
use crate::sim::{ObjKind, Sim, mat};
use crate::tolerance::{Sigmoid, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("orientation", 2), ("velocity", 1)];

/// Static facts.
pub(crate) const SWINGUP: TaskInfo = TaskInfo {
    name: "pendulum-swingup",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table2, PaperSet::Table3],
    action_dim: 1,
    n_sub_steps: 1,
    sizes: (1, 1, 1, 0),
};

pub(crate) struct Pendulum {
    hinge_q: usize,
    hinge_v: usize,
    pole: usize,
    cos_bound: f64,
}

impl Pendulum {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("pendulum.xml")?;
        let task = Pendulum {
            hinge_q: sim.joint_qpos_adr("hinge").map_err(sim_err)?,
            hinge_v: sim.joint_dof_adr("hinge").map_err(sim_err)?,
            pole: sim.id(ObjKind::Body, "pole").map_err(sim_err)?,
            // np.cos(np.deg2rad(8))
            cos_bound: (8.0 * (std::f64::consts::PI / 180.0)).cos(),
        };
        Ok((sim, task))
    }
}

impl Task for Pendulum {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        use std::f64::consts::PI;
        sim.qpos_mut()[self.hinge_q] = uniform(rng, -PI, PI);
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let xmat = sim.xmat();
        out[0] = mat(xmat, self.pole, 2, 2);
        out[1] = mat(xmat, self.pole, 0, 2);
        out[2] = sim.qvel()[self.hinge_v];
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let zz = mat(sim.xmat(), self.pole, 2, 2);
        tolerance(zz, self.cos_bound, 1.0, 0.0, Sigmoid::Gaussian, 0.1)
    }
}
