//! quadruped-run, quadruped-walk (`quadruped.xml`, edited: floor 100 m
//! (run) or 10 m (walk), no walls, ball, target, terrain or rangefinders).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{normal, normalised_quat};
use crate::sim::{JointType, ObjKind, SensorSlot, Sim, mat};
use crate::tolerance::{Sigmoid, tolerance};
use crate::xml_edit;

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[
    ("egocentric_state", 44),
    ("torso_velocity", 3),
    ("torso_upright", 1),
    ("imu", 6),
    ("force_torque", 24),
];

const fn info(name: &'static str, sets: &'static [PaperSet]) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets,
        action_dim: 12,
        n_sub_steps: 4,
        sizes: (23, 22, 12, 12),
    }
}

/// Static facts.
pub(crate) const RUN: TaskInfo = info("quadruped-run", &[PaperSet::Table2]);
/// Static facts (in none of the paper's sets; the sibling of quadruped-run).
pub(crate) const WALK: TaskInfo = info("quadruped-walk", &[]);

/// Which quadruped task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Goal {
    /// Desired speed 0.5 m/s, floor 10 m.
    Walk,
    /// Desired speed 5 m/s, floor 100 m.
    Run,
}

impl Goal {
    fn speed(self) -> f64 {
        match self {
            Goal::Walk => 0.5,
            Goal::Run => 5.0,
        }
    }

    /// The floor size attribute as dm_control writes it: `str(20 * speed)`
    /// (an int for run, a float for walk).
    fn floor_size(self) -> &'static str {
        match self {
            Goal::Walk => "10.0 10.0 .5",
            Goal::Run => "100 100 .5",
        }
    }
}
const WALLS: [&str; 4] = ["wall_px", "wall_py", "wall_nx", "wall_ny"];
const MAX_INIT_ATTEMPTS: usize = 10_000;
const FORCE_TORQUE: [&str; 8] = [
    "force_toe_front_left",
    "force_toe_front_right",
    "force_toe_back_right",
    "force_toe_back_left",
    "torque_toe_front_left",
    "torque_toe_front_right",
    "torque_toe_back_right",
    "torque_toe_back_left",
];

/// dm_control's `quadruped.make_model(floor_size=20 * speed)`.
pub(crate) fn edited_xml(original: &str, goal: Goal) -> Result<String, EnvError> {
    let mut root = xml_edit::parse(original)?;
    xml_edit::set_attr(&mut root, "geom", "floor", "size", goal.floor_size())?;
    for wall in WALLS {
        xml_edit::remove(&mut root, "geom", wall)?;
    }
    xml_edit::remove(&mut root, "body", "ball")?;
    xml_edit::remove(&mut root, "site", "target")?;
    xml_edit::remove(&mut root, "geom", "terrain")?;
    xml_edit::remove_all(&mut root, "rangefinder");
    xml_edit::write(&root)
}

pub(crate) struct Quadruped {
    goal: Goal,
    root: usize,
    torso: usize,
    hinge_qpos: Vec<usize>,
    hinge_dof: Vec<usize>,
    velocimeter: SensorSlot,
    imu: [SensorSlot; 2],
    force_torque: [SensorSlot; 8],
}

impl Quadruped {
    pub(crate) fn load(goal: Goal) -> Result<(Sim, Self), EnvError> {
        let xml = edited_xml(&super::read_suite("quadruped.xml")?, goal)?;
        let sim = super::load_edited("quadruped.xml", &xml)?;
        let (mut hinge_qpos, mut hinge_dof) = (Vec::new(), Vec::new());
        for j in 0..sim.njnt() {
            if sim.joint_type(j) == JointType::Hinge {
                hinge_qpos.push(sim.jnt_qposadr()[j] as usize);
                hinge_dof.push(sim.jnt_dofadr()[j] as usize);
            }
        }
        let slot = |n: &str| sim.sensor_slot(n).map_err(sim_err);
        let mut force_torque = [crate::sim::SensorSlot { adr: 0, dim: 0 }; 8];
        for (s, name) in force_torque.iter_mut().zip(FORCE_TORQUE) {
            *s = slot(name)?;
        }
        let task = Quadruped {
            goal,
            root: sim.joint_qpos_adr("root").map_err(sim_err)?,
            torso: sim.id(ObjKind::Body, "torso").map_err(sim_err)?,
            hinge_qpos,
            hinge_dof,
            velocimeter: slot("velocimeter")?,
            imu: [slot("imu_accel")?, slot("imu_gyro")?],
            force_torque,
        };
        if task.hinge_qpos.len() != 16 {
            return Err(EnvError::Other(format!(
                "quadruped: expected 16 hinge joints, found {}",
                task.hinge_qpos.len()
            )));
        }
        Ok((sim, task))
    }
}

impl Task for Quadruped {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        let orientation = normalised_quat(rng, normal);
        // Move up from inside the floor in 1 cm steps until nothing touches.
        let mut z = 0.0;
        for _ in 0..MAX_INIT_ATTEMPTS {
            sim.reset_data().map_err(sim_err)?;
            sim.forward_without_actuation().map_err(sim_err)?;
            let r = self.root;
            sim.qpos_mut()[r..r + 3].copy_from_slice(&[0.0, 0.0, z]);
            sim.qpos_mut()[r + 3..r + 7].copy_from_slice(&orientation);
            sim.forward_without_actuation().map_err(sim_err)?;
            if sim.ncon() == 0 {
                return Ok(());
            }
            z += 0.01;
        }
        Err(EnvError::Other(format!(
            "quadruped: no contact-free start height in {MAX_INIT_ATTEMPTS} attempts"
        )))
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let (qpos, qvel) = (sim.qpos(), sim.qvel());
        for (k, (&q, &v)) in self.hinge_qpos.iter().zip(&self.hinge_dof).enumerate() {
            out[k] = qpos[q];
            out[16 + k] = qvel[v];
        }
        out[32..44].copy_from_slice(sim.act());
        out[44..47].copy_from_slice(sim.sensor(self.velocimeter));
        out[47] = mat(sim.xmat(), self.torso, 2, 2);
        out[48..51].copy_from_slice(sim.sensor(self.imu[0]));
        out[51..54].copy_from_slice(sim.sensor(self.imu[1]));
        for (k, &s) in self.force_torque.iter().enumerate() {
            for (o, &x) in out[54 + 3 * k..57 + 3 * k].iter_mut().zip(sim.sensor(s)) {
                *o = x.asinh();
            }
        }
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let zz = mat(sim.xmat(), self.torso, 2, 2);
        let upright = tolerance(zz, 1.0, f64::INFINITY, 2.0, Sigmoid::Linear, 0.0);
        let vx = sim.sensor(self.velocimeter)[0];
        let s = self.goal.speed();
        let move_ = tolerance(vx, s, f64::INFINITY, s, Sigmoid::Linear, 0.5);
        upright * move_
    }
}
