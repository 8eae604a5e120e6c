//! acrobot-swingup (`acrobot.xml`, not edited; RK4).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::uniform;
use crate::sim::{ObjKind, Sim, mat, vec3};
use crate::tolerance::gaussian;

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("orientations", 4), ("velocity", 2)];

/// Static facts.
pub(crate) const SWINGUP: TaskInfo = TaskInfo {
    name: "acrobot-swingup",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table3],
    action_dim: 1,
    n_sub_steps: 1,
    sizes: (2, 2, 1, 0),
};

pub(crate) struct Acrobot {
    shoulder: usize,
    elbow: usize,
    upper_arm: usize,
    lower_arm: usize,
    target: usize,
    tip: usize,
}

impl Acrobot {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("acrobot.xml")?;
        let body = |n: &str| sim.id(ObjKind::Body, n).map_err(sim_err);
        let site = |n: &str| sim.id(ObjKind::Site, n).map_err(sim_err);
        let task = Acrobot {
            shoulder: sim.joint_qpos_adr("shoulder").map_err(sim_err)?,
            elbow: sim.joint_qpos_adr("elbow").map_err(sim_err)?,
            upper_arm: body("upper_arm")?,
            lower_arm: body("lower_arm")?,
            target: site("target")?,
            tip: site("tip")?,
        };
        Ok((sim, task))
    }
}

impl Task for Acrobot {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        use std::f64::consts::PI;
        let shoulder = uniform(rng, -PI, PI);
        let elbow = uniform(rng, -PI, PI);
        sim.qpos_mut()[self.shoulder] = shoulder;
        sim.qpos_mut()[self.elbow] = elbow;
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let xmat = sim.xmat();
        out[0] = mat(xmat, self.upper_arm, 0, 2);
        out[1] = mat(xmat, self.lower_arm, 0, 2);
        out[2] = mat(xmat, self.upper_arm, 2, 2);
        out[3] = mat(xmat, self.lower_arm, 2, 2);
        out[4..6].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let t = vec3(sim.site_xpos(), self.target);
        let p = vec3(sim.site_xpos(), self.tip);
        let d = ((t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2) + (t[2] - p[2]).powi(2)).sqrt();
        let radius = sim.site_size()[3 * self.target];
        gaussian(d, 0.0, radius, 1.0)
    }
}
