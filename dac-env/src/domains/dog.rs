//! dog-stand, dog-walk, dog-trot, dog-run (`dog.xml`, edited: floor size,
//! no ball, target, walls or ball/head cameras; meshes in `dog_assets/`).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{normal, uniform};
use crate::sim::{JointType, ObjKind, SensorSlot, Sim, mat, to_local};
use crate::tolerance::{Sigmoid, gaussian, tolerance};
use crate::xml_edit;

/// dm_control's observation keys and their lengths (`joint_velocites` sic).
const KEYS: &[ObsKeyLen] = &[
    ("joint_angles", 73),
    ("joint_velocites", 73),
    ("torso_pelvis_height", 2),
    ("z_projection", 9),
    ("torso_com_velocity", 3),
    ("inertial_sensors", 9),
    ("foot_forces", 12),
    ("touch_sensors", 4),
    ("actuator_state", 38),
];

const fn info(name: &'static str) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets: &[PaperSet::Dog],
        action_dim: 38,
        n_sub_steps: 3,
        sizes: (80, 79, 38, 38),
    }
}

/// Static facts.
pub(crate) const STAND: TaskInfo = info("dog-stand");
/// Static facts.
pub(crate) const WALK: TaskInfo = info("dog-walk");
/// Static facts.
pub(crate) const TROT: TaskInfo = info("dog-trot");
/// Static facts.
pub(crate) const RUN: TaskInfo = info("dog-run");

const N_HINGES: usize = 73;
const WALLS: [&str; 4] = ["wall_px", "wall_nx", "wall_py", "wall_ny"];
const INERTIAL: [&str; 3] = ["accelerometer", "velocimeter", "gyro"];
const FORCES: [&str; 4] = ["foot_L", "foot_R", "hand_L", "hand_R"];
const TOUCHES: [&str; 4] = ["palm_L", "palm_R", "sole_L", "sole_R"];

/// Which dog task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Goal {
    /// Stand up.
    Stand,
    /// Move forward at 1 m/s.
    Walk,
    /// Move forward at 3 m/s.
    Trot,
    /// Move forward at 9 m/s.
    Run,
}

impl Goal {
    /// Desired speed (0 for stand).
    fn speed(self) -> f64 {
        match self {
            Goal::Stand => 0.0,
            Goal::Walk => 1.0,
            Goal::Trot => 3.0,
            Goal::Run => 9.0,
        }
    }

    /// The floor size attribute: `F F .1`, F = 15 × max(speed, 1) as an int.
    fn floor_size(self) -> &'static str {
        match self {
            Goal::Stand | Goal::Walk => "15 15 .1",
            Goal::Trot => "45 45 .1",
            Goal::Run => "135 135 .1",
        }
    }
}

/// dm_control's `dog.make_model(floor_size, remove_ball=True)`.
pub(crate) fn edited_xml(original: &str, goal: Goal) -> Result<String, EnvError> {
    let mut root = xml_edit::parse(original)?;
    xml_edit::set_attr(&mut root, "geom", "floor", "size", goal.floor_size())?;
    xml_edit::remove(&mut root, "body", "ball")?;
    xml_edit::remove(&mut root, "geom", "target")?;
    xml_edit::remove(&mut root, "camera", "ball")?;
    xml_edit::remove(&mut root, "camera", "head")?;
    for wall in WALLS {
        xml_edit::remove(&mut root, "geom", wall)?;
    }
    xml_edit::write(&root)
}

pub(crate) struct Dog {
    goal: Goal,
    root: usize,
    torso: usize,
    pelvis: usize,
    skull: usize,
    hinge_qpos: Vec<usize>,
    hinge_dof: Vec<usize>,
    com_vel: SensorSlot,
    inertial: [SensorSlot; 3],
    forces: [SensorSlot; 4],
    touches: [SensorSlot; 4],
    /// 0.9 × the default pose's torso and pelvis heights.
    stand_height: [f64; 2],
    /// −gravity_z × the torso's subtree mass.
    body_weight: f64,
}

impl Dog {
    pub(crate) fn load(goal: Goal) -> Result<(Sim, Self), EnvError> {
        let xml = edited_xml(&super::read_suite("dog.xml")?, goal)?;
        let mut sim = super::load_edited("dog.xml", &xml)?;
        let (mut hinge_qpos, mut hinge_dof) = (Vec::new(), Vec::new());
        for j in 0..sim.njnt() {
            if sim.joint_type(j) == JointType::Hinge {
                hinge_qpos.push(sim.jnt_qposadr()[j] as usize);
                hinge_dof.push(sim.jnt_dofadr()[j] as usize);
            }
        }
        if hinge_qpos.len() != N_HINGES {
            return Err(EnvError::Other(format!(
                "dog: expected {N_HINGES} hinge joints, found {}",
                hinge_qpos.len()
            )));
        }
        let slots = |names: &[&str]| -> Result<Vec<SensorSlot>, EnvError> {
            names
                .iter()
                .map(|n| sim.sensor_slot(n).map_err(sim_err))
                .collect()
        };
        let arr3 = |v: Vec<SensorSlot>| [v[0], v[1], v[2]];
        let arr4 = |v: Vec<SensorSlot>| [v[0], v[1], v[2], v[3]];
        let body = |n: &str| sim.id(ObjKind::Body, n).map_err(sim_err);
        let (torso, pelvis) = (body("torso")?, body("pelvis")?);
        let mut task = Dog {
            goal,
            root: sim.joint_qpos_adr("root").map_err(sim_err)?,
            torso,
            pelvis,
            skull: body("skull")?,
            hinge_qpos,
            hinge_dof,
            com_vel: sim.sensor_slot("torso_linvel").map_err(sim_err)?,
            inertial: arr3(slots(&INERTIAL)?),
            forces: arr4(slots(&FORCES)?),
            touches: arr4(slots(&TOUCHES)?),
            stand_height: [0.0; 2],
            body_weight: 0.0,
        };
        // The reset-time constants, from the default pose.
        sim.reset_data().map_err(sim_err)?;
        sim.forward().map_err(sim_err)?;
        let z = |b: usize| sim.xpos()[3 * b + 2];
        task.stand_height = [0.9 * z(torso), 0.9 * z(pelvis)];
        task.body_weight = -sim.gravity()[2] * sim.body_subtreemass()[torso];
        Ok((sim, task))
    }

    /// The torso's centre-of-mass velocity in the torso frame.
    fn torso_com_velocity(&self, sim: &Sim) -> [f64; 3] {
        let v = sim.sensor(self.com_vel);
        to_local(sim.xmat(), self.torso, [v[0], v[1], v[2]])
    }

    /// The six factors of the stand reward, multiplied.
    fn stand_reward(&self, sim: &Sim) -> f64 {
        let z = |b: usize| sim.xpos()[3 * b + 2];
        let [ht, hp] = self.stand_height;
        let torso = gaussian(z(self.torso), ht, f64::INFINITY, ht);
        let pelvis = gaussian(z(self.pelvis), hp, f64::INFINITY, hp);
        let cos30 = (30f64).to_radians().cos();
        let upright: f64 = [self.skull, self.torso, self.pelvis]
            .iter()
            .map(|&b| {
                let zz = mat(sim.xmat(), b, 2, 2);
                tolerance(zz, cos30, f64::INFINITY, cos30 + 1.0, Sigmoid::Linear, 0.0)
            })
            .product();
        let touch_sum: f64 = self.touches.iter().map(|&s| sim.sensor(s)[0]).sum();
        let w = self.body_weight;
        let touch = tolerance(touch_sum, w, f64::INFINITY, w, Sigmoid::Linear, 0.9);
        torso * pelvis * upright * touch
    }
}

impl Task for Dog {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let a = uniform(rng, 0.0, 2.0 * std::f64::consts::PI);
        let (s, c) = (a / 2.0).sin_cos();
        let r = self.root;
        sim.qpos_mut()[r + 3..r + 7].copy_from_slice(&[c, 0.0, 0.0, s]);
        for dof in [0, 1, 5] {
            sim.qvel_mut()[dof] = 2.0 * normal(rng);
        }
        let range = sim.actuator_ctrlrange().to_vec();
        for (i, act) in sim.act_mut().iter_mut().enumerate() {
            *act = uniform(rng, range[2 * i], range[2 * i + 1]);
        }
        Ok(())
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let (qpos, qvel, xmat) = (sim.qpos(), sim.qvel(), sim.xmat());
        for (k, (&q, &v)) in self.hinge_qpos.iter().zip(&self.hinge_dof).enumerate() {
            out[k] = qpos[q];
            out[N_HINGES + k] = qvel[v];
        }
        let mut i = 2 * N_HINGES;
        out[i] = sim.xpos()[3 * self.torso + 2];
        out[i + 1] = sim.xpos()[3 * self.pelvis + 2];
        i += 2;
        for b in [self.skull, self.torso, self.pelvis] {
            for c in 0..3 {
                out[i] = mat(xmat, b, 2, c);
                i += 1;
            }
        }
        out[i..i + 3].copy_from_slice(&self.torso_com_velocity(sim));
        i += 3;
        for &s in self.inertial.iter().chain(&self.forces) {
            out[i..i + 3].copy_from_slice(sim.sensor(s));
            i += 3;
        }
        for &s in &self.touches {
            out[i] = sim.sensor(s)[0];
            i += 1;
        }
        out[i..i + 38].copy_from_slice(sim.act());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let stand = self.stand_reward(sim);
        let s = self.goal.speed();
        if self.goal == Goal::Stand {
            return stand;
        }
        let fv = self.torso_com_velocity(sim)[0];
        let move_ = tolerance(fv, s, 2.0 * s, s.max(1.0), Sigmoid::Linear, 0.0);
        stand * (4.0 * move_ + 1.0) / 5.0
    }
}
