//! hopper-stand, hopper-hop (`hopper.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::randomize_limited_and_rotational_joints;
use crate::sim::{ObjKind, SensorSlot, Sim};
use crate::tolerance::{Sigmoid, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("position", 6), ("velocity", 7), ("touch", 2)];

const fn info(name: &'static str, sets: &'static [PaperSet]) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets,
        action_dim: 4,
        n_sub_steps: 4,
        sizes: (7, 7, 4, 0),
    }
}

/// Static facts.
pub(crate) const STAND: TaskInfo = info("hopper-stand", &[PaperSet::Table3]);
/// Static facts.
pub(crate) const HOP: TaskInfo = info("hopper-hop", &[PaperSet::Table2, PaperSet::Table3]);

const STAND_HEIGHT: f64 = 0.6;
const HOP_SPEED: f64 = 2.0;

/// Which hopper task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Goal {
    /// Stand still with small controls.
    Stand,
    /// Hop forward at 2 m/s or more.
    Hop,
}

pub(crate) struct Hopper {
    goal: Goal,
    torso: usize,
    foot: usize,
    speed: SensorSlot,
    touch_toe: SensorSlot,
    touch_heel: SensorSlot,
}

impl Hopper {
    pub(crate) fn load(goal: Goal) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("hopper.xml")?;
        let task = Hopper {
            goal,
            torso: sim.id(ObjKind::Body, "torso").map_err(sim_err)?,
            foot: sim.id(ObjKind::Body, "foot").map_err(sim_err)?,
            speed: sim.sensor_slot("torso_subtreelinvel").map_err(sim_err)?,
            touch_toe: sim.sensor_slot("touch_toe").map_err(sim_err)?,
            touch_heel: sim.sensor_slot("touch_heel").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for Hopper {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        randomize_limited_and_rotational_joints(sim, rng);
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[..6].copy_from_slice(&sim.qpos()[1..7]);
        out[6..13].copy_from_slice(sim.qvel());
        out[13] = sim.sensor(self.touch_toe)[0].ln_1p();
        out[14] = sim.sensor(self.touch_heel)[0].ln_1p();
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let xipos = sim.xipos();
        let height = xipos[3 * self.torso + 2] - xipos[3 * self.foot + 2];
        let standing = tolerance(height, STAND_HEIGHT, 2.0, 0.0, Sigmoid::Gaussian, 0.1);
        if self.goal == Goal::Stand {
            return standing * super::small_control(sim.ctrl());
        }
        let speed = sim.sensor(self.speed)[0];
        let hopping = tolerance(
            speed,
            HOP_SPEED,
            f64::INFINITY,
            HOP_SPEED / 2.0,
            Sigmoid::Linear,
            0.5,
        );
        standing * hopping
    }
}
