//! walker-stand, walker-walk, walker-run (`walker.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::randomize_limited_and_rotational_joints;
use crate::sim::{ObjKind, SensorSlot, Sim, mat};
use crate::tolerance::{Sigmoid, gaussian, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("orientations", 14), ("height", 1), ("velocity", 9)];

const fn info(name: &'static str) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets: &[PaperSet::Table3],
        action_dim: 6,
        n_sub_steps: 10,
        sizes: (9, 9, 6, 0),
    }
}

/// Static facts.
pub(crate) const STAND: TaskInfo = info("walker-stand");
/// Static facts.
pub(crate) const WALK: TaskInfo = info("walker-walk");
/// Static facts.
pub(crate) const RUN: TaskInfo = info("walker-run");

const STAND_HEIGHT: f64 = 1.2;

pub(crate) struct Walker {
    /// Desired forward speed (0: stand).
    speed: f64,
    torso: usize,
    com_vel: SensorSlot,
}

impl Walker {
    /// `speed`: 0 (stand), 1 (walk) or 8 (run).
    pub(crate) fn load(speed: f64) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("walker.xml")?;
        if sim.nbody() != 8 {
            return Err(EnvError::Other(format!(
                "walker: expected 8 bodies (world + 7), found {}",
                sim.nbody()
            )));
        }
        let task = Walker {
            speed,
            torso: sim.id(ObjKind::Body, "torso").map_err(sim_err)?,
            com_vel: sim.sensor_slot("torso_subtreelinvel").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for Walker {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        randomize_limited_and_rotational_joints(sim, rng);
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let xmat = sim.xmat();
        // Bodies 1..7 (all but the world): xx, xz of each, interleaved.
        for b in 1..8 {
            out[2 * (b - 1)] = mat(xmat, b, 0, 0);
            out[2 * (b - 1) + 1] = mat(xmat, b, 0, 2);
        }
        out[14] = sim.xpos()[3 * self.torso + 2];
        out[15..24].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let height = sim.xpos()[3 * self.torso + 2];
        let standing = gaussian(height, STAND_HEIGHT, f64::INFINITY, STAND_HEIGHT / 2.0);
        let upright = (1.0 + mat(sim.xmat(), self.torso, 2, 2)) / 2.0;
        let stand_reward = (3.0 * standing + upright) / 4.0;
        if self.speed == 0.0 {
            return stand_reward;
        }
        let vx = sim.sensor(self.com_vel)[0];
        let s = self.speed;
        let move_ = tolerance(vx, s, f64::INFINITY, s / 2.0, Sigmoid::Linear, 0.5);
        stand_reward * (5.0 * move_ + 1.0) / 6.0
    }
}
