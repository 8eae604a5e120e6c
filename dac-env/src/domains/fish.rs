//! fish-swim (`fish.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{normal, normalised_quat, uniform};
use crate::sim::{ObjKind, Sim, mat, to_local, vec3};
use crate::state::{ModelEdit, ModelField};
use crate::tolerance::gaussian;

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[
    ("joint_angles", 7),
    ("upright", 1),
    ("target", 3),
    ("velocity", 13),
];

/// Static facts.
pub(crate) const SWIM: TaskInfo = TaskInfo {
    name: "fish-swim",
    obs_dim: obs_len(KEYS),
    obs_keys: KEYS,
    sets: &[PaperSet::Table2],
    action_dim: 5,
    n_sub_steps: 10,
    sizes: (14, 13, 5, 0),
};

const JOINTS: [&str; 7] = [
    "tail1",
    "tail_twist",
    "tail2",
    "finright_roll",
    "finright_pitch",
    "finleft_roll",
    "finleft_pitch",
];

pub(crate) struct Fish {
    root: usize,
    joints: [usize; 7],
    torso: usize,
    mouth: usize,
    target: usize,
    edits: [ModelEdit; 1],
}

impl Fish {
    pub(crate) fn load() -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("fish.xml")?;
        let mut joints = [0; 7];
        for (j, name) in joints.iter_mut().zip(JOINTS) {
            *j = sim.joint_qpos_adr(name).map_err(sim_err)?;
        }
        let target = sim.id(ObjKind::Geom, "target").map_err(sim_err)?;
        let task = Fish {
            root: sim.joint_qpos_adr("root").map_err(sim_err)?,
            joints,
            torso: sim.id(ObjKind::Body, "torso").map_err(sim_err)?,
            mouth: sim.id(ObjKind::Geom, "mouth").map_err(sim_err)?,
            target,
            edits: [ModelEdit {
                field: ModelField::GeomPos,
                id: target,
                name: "target",
            }],
        };
        Ok((sim, task))
    }

    fn mouth_to_target(&self, sim: &Sim) -> [f64; 3] {
        let t = vec3(sim.geom_xpos(), self.target);
        let m = vec3(sim.geom_xpos(), self.mouth);
        to_local(
            sim.geom_xmat(),
            self.mouth,
            [t[0] - m[0], t[1] - m[1], t[2] - m[2]],
        )
    }
}

impl Task for Fish {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let quat = normalised_quat(rng, normal);
        sim.qpos_mut()[self.root + 3..self.root + 7].copy_from_slice(&quat);
        for &j in &self.joints {
            sim.qpos_mut()[j] = uniform(rng, -0.2, 0.2);
        }
        let x = uniform(rng, -0.4, 0.4);
        let y = uniform(rng, -0.4, 0.4);
        let z = uniform(rng, 0.1, 0.3);
        let t = self.target;
        sim.geom_pos_mut()[3 * t..3 * t + 3].copy_from_slice(&[x, y, z]);
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        for (o, &j) in out[..7].iter_mut().zip(&self.joints) {
            *o = sim.qpos()[j];
        }
        out[7] = mat(sim.xmat(), self.torso, 2, 2);
        out[8..11].copy_from_slice(&self.mouth_to_target(sim));
        out[11..24].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let size = sim.geom_size();
        let radii = size[3 * self.mouth] + size[3 * self.target];
        let d = self.mouth_to_target(sim);
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let in_target = gaussian(dist, 0.0, radii, 2.0 * radii);
        let is_upright = 0.5 * (mat(sim.xmat(), self.torso, 2, 2) + 1.0);
        (7.0 * in_target + is_upright) / 8.0
    }

    fn model_edits(&self) -> &[ModelEdit] {
        &self.edits
    }
}
