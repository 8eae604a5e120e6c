//! ball_in_cup-catch (`ball_in_cup.xml`, not edited; DreamerV3's `cup_catch`).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::uniform;
use crate::sim::{ObjKind, Sim, vec3};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("position", 4), ("velocity", 4)];

/// Static facts.
pub(crate) const CATCH: TaskInfo = TaskInfo {
    name: "ball_in_cup-catch",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table3],
    action_dim: 2,
    n_sub_steps: 10,
    sizes: (4, 4, 2, 0),
};

const MAX_INIT_ATTEMPTS: usize = 10_000;

pub(crate) struct BallInCup {
    ball_x: usize,
    ball_z: usize,
    ball_body: usize,
    ball_geom: usize,
    target: usize,
}

impl BallInCup {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("ball_in_cup.xml")?;
        let task = BallInCup {
            ball_x: sim.joint_qpos_adr("ball_x").map_err(sim_err)?,
            ball_z: sim.joint_qpos_adr("ball_z").map_err(sim_err)?,
            ball_body: sim.id(ObjKind::Body, "ball").map_err(sim_err)?,
            ball_geom: sim.id(ObjKind::Geom, "ball").map_err(sim_err)?,
            target: sim.id(ObjKind::Site, "target").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for BallInCup {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        // Find a collision-free random initial position of the ball.
        for _ in 0..MAX_INIT_ATTEMPTS {
            let x = uniform(rng, -0.2, 0.2);
            let z = uniform(rng, 0.2, 0.5);
            sim.qpos_mut()[self.ball_x] = x;
            sim.qpos_mut()[self.ball_z] = z;
            sim.forward_without_actuation().map_err(sim_err)?;
            if sim.ncon() == 0 {
                return Ok(());
            }
        }
        Err(EnvError::Other(format!(
            "ball_in_cup: no contact-free initial state in {MAX_INIT_ATTEMPTS} attempts"
        )))
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[..4].copy_from_slice(sim.qpos());
        out[4..8].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let target = vec3(sim.site_xpos(), self.target);
        let ball = vec3(sim.xpos(), self.ball_body);
        let size = sim.site_size();
        let ball_radius = sim.geom_size()[3 * self.ball_geom];
        let dx = (target[0] - ball[0]).abs();
        let dz = (target[2] - ball[2]).abs();
        let in_x = dx < size[3 * self.target] - ball_radius;
        let in_z = dz < size[3 * self.target + 2] - ball_radius;
        if in_x && in_z { 1.0 } else { 0.0 }
    }
}
