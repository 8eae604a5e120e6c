//! reacher-easy, reacher-hard (`reacher.xml`, not edited; per-episode model
//! edits: the target's size and position).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{randomize_limited_and_rotational_joints, uniform};
use crate::sim::{ObjKind, Sim, vec3};
use crate::state::{ModelEdit, ModelField};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[("position", 2), ("to_target", 2), ("velocity", 2)];

const fn info(name: &'static str) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets: &[PaperSet::Table3],
        action_dim: 2,
        n_sub_steps: 1,
        sizes: (2, 2, 2, 0),
    }
}

/// Static facts.
pub(crate) const EASY: TaskInfo = info("reacher-easy");
/// Static facts.
pub(crate) const HARD: TaskInfo = info("reacher-hard");

/// Target radius of reacher-easy.
pub(crate) const EASY_SIZE: f64 = 0.05;
/// Target radius of reacher-hard.
pub(crate) const HARD_SIZE: f64 = 0.015;

pub(crate) struct Reacher {
    target_size: f64,
    target: usize,
    finger: usize,
    edits: [ModelEdit; 2],
}

impl Reacher {
    pub(crate) fn load(target_size: f64) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("reacher.xml")?;
        let target = sim.id(ObjKind::Geom, "target").map_err(sim_err)?;
        let edit = |field| ModelEdit {
            field,
            id: target,
            name: "target",
        };
        let task = Reacher {
            target_size,
            target,
            finger: sim.id(ObjKind::Geom, "finger").map_err(sim_err)?,
            edits: [edit(ModelField::GeomSize), edit(ModelField::GeomPos)],
        };
        Ok((sim, task))
    }

    fn to_target(&self, sim: &Sim) -> [f64; 2] {
        let t = vec3(sim.geom_xpos(), self.target);
        let f = vec3(sim.geom_xpos(), self.finger);
        [t[0] - f[0], t[1] - f[1]]
    }
}

impl Task for Reacher {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let t = self.target;
        sim.geom_size_mut()[3 * t] = self.target_size;
        randomize_limited_and_rotational_joints(sim, rng);
        let angle = uniform(rng, 0.0, 2.0 * std::f64::consts::PI);
        let radius = uniform(rng, 0.05, 0.20);
        sim.geom_pos_mut()[3 * t] = radius * angle.sin();
        sim.geom_pos_mut()[3 * t + 1] = radius * angle.cos();
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[..2].copy_from_slice(sim.qpos());
        out[2..4].copy_from_slice(&self.to_target(sim));
        out[4..6].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let size = sim.geom_size();
        let radii = size[3 * self.target] + size[3 * self.finger];
        let d = self.to_target(sim);
        let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if dist <= radii { 1.0 } else { 0.0 }
    }

    fn model_edits(&self) -> &[ModelEdit] {
        &self.edits
    }
}
