//! cheetah-run (`cheetah.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::uniform;
use crate::sim::{SensorSlot, Sim};
use crate::tolerance::{Sigmoid, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("position", 8), ("velocity", 9)];

/// Static facts.
pub(crate) const RUN: TaskInfo = TaskInfo {
    name: "cheetah-run",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table2],
    action_dim: 6,
    n_sub_steps: 1,
    sizes: (9, 9, 6, 0),
};

const RUN_SPEED: f64 = 10.0;

pub(crate) struct Cheetah {
    speed: SensorSlot,
}

impl Cheetah {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("cheetah.xml")?;
        let speed = sim.sensor_slot("torso_subtreelinvel").map_err(sim_err)?;
        Ok((sim, Cheetah { speed }))
    }
}

impl Task for Cheetah {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        // The limited joints (all but the root) ← U(range), in joint order.
        for j in 0..sim.njnt() {
            if sim.jnt_limited()[j] != 0 {
                let (lo, hi) = (sim.jnt_range()[2 * j], sim.jnt_range()[2 * j + 1]);
                let adr = sim.jnt_qposadr()[j] as usize;
                sim.qpos_mut()[adr] = uniform(rng, lo, hi);
            }
        }
        // Let the cheetah settle: 200 physics steps with ctrl = 0.
        let before = sim.warning_counts();
        sim.legacy_step(200).map_err(sim_err)?;
        if let Some(w) = sim.new_warning(&before) {
            return Err(EnvError::Diverged {
                reason: format!("cheetah-run: while settling at reset: {w}"),
            });
        }
        sim.set_time(0.0);
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[..8].copy_from_slice(&sim.qpos()[1..9]);
        out[8..17].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let speed = sim.sensor(self.speed)[0];
        tolerance(
            speed,
            RUN_SPEED,
            f64::INFINITY,
            RUN_SPEED,
            Sigmoid::Linear,
            0.0,
        )
    }
}
