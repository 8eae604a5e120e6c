//! humanoid-stand, humanoid-walk, humanoid-run (`humanoid.xml`, not edited).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::contact_free_joints;
use crate::sim::{ObjKind, SensorSlot, Sim, mat, to_local, vec3};
use crate::tolerance::{Sigmoid, gaussian, tolerance};

/// dm_control's observation keys and their lengths.
const KEYS: &[ObsKeyLen] = &[
    ("joint_angles", 21),
    ("head_height", 1),
    ("extremities", 12),
    ("torso_vertical", 3),
    ("com_velocity", 3),
    ("velocity", 27),
];

const fn info(name: &'static str) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(KEYS),
        obs_keys: KEYS,
        sets: &[PaperSet::Table2],
        action_dim: 21,
        n_sub_steps: 5,
        sizes: (28, 27, 21, 0),
    }
}

/// Static facts.
pub(crate) const STAND: TaskInfo = info("humanoid-stand");
/// Static facts.
pub(crate) const WALK: TaskInfo = info("humanoid-walk");
/// Static facts.
pub(crate) const RUN: TaskInfo = info("humanoid-run");

const STAND_HEIGHT: f64 = 1.4;
const MAX_INIT_ATTEMPTS: usize = 10_000;

/// Which humanoid task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Goal {
    Stand,
    Walk,
    Run,
}

impl Goal {
    fn speed(self) -> f64 {
        match self {
            Goal::Stand => 0.0,
            Goal::Walk => 1.0,
            Goal::Run => 10.0,
        }
    }
}

pub(crate) struct Humanoid {
    goal: Goal,
    head: usize,
    torso: usize,
    /// left_hand, left_foot, right_hand, right_foot.
    limbs: [usize; 4],
    com_vel: SensorSlot,
}

impl Humanoid {
    pub(crate) fn load(goal: Goal) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("humanoid.xml")?;
        let body = |n: &str| sim.id(ObjKind::Body, n).map_err(sim_err);
        let task = Humanoid {
            goal,
            head: body("head")?,
            torso: body("torso")?,
            limbs: [
                body("left_hand")?,
                body("left_foot")?,
                body("right_hand")?,
                body("right_foot")?,
            ],
            com_vel: sim.sensor_slot("torso_subtreelinvel").map_err(sim_err)?,
        };
        Ok((sim, task))
    }
}

impl Task for Humanoid {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        contact_free_joints(sim, rng, MAX_INIT_ATTEMPTS, "humanoid")
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        let (xpos, xmat) = (sim.xpos(), sim.xmat());
        out[..21].copy_from_slice(&sim.qpos()[7..28]);
        out[21] = xpos[3 * self.head + 2];
        let torso = vec3(xpos, self.torso);
        for (k, &b) in self.limbs.iter().enumerate() {
            let p = vec3(xpos, b);
            let local = to_local(
                xmat,
                self.torso,
                [p[0] - torso[0], p[1] - torso[1], p[2] - torso[2]],
            );
            out[22 + 3 * k..25 + 3 * k].copy_from_slice(&local);
        }
        for c in 0..3 {
            out[34 + c] = mat(xmat, self.torso, 2, c);
        }
        out[37..40].copy_from_slice(sim.sensor(self.com_vel));
        out[40..67].copy_from_slice(sim.qvel());
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let head_height = sim.xpos()[3 * self.head + 2];
        let standing = gaussian(head_height, STAND_HEIGHT, f64::INFINITY, STAND_HEIGHT / 4.0);
        let zz = mat(sim.xmat(), self.torso, 2, 2);
        let upright = tolerance(zz, 0.9, f64::INFINITY, 1.9, Sigmoid::Linear, 0.0);
        let stand_reward = standing * upright;
        let small_control = super::small_control(sim.ctrl());
        let v = sim.sensor(self.com_vel);
        let speed = self.goal.speed();
        if self.goal == Goal::Stand {
            let dont_move = (gaussian(v[0], 0.0, 0.0, 2.0) + gaussian(v[1], 0.0, 0.0, 2.0)) / 2.0;
            small_control * stand_reward * dont_move
        } else {
            let com_speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
            let move_ = tolerance(com_speed, speed, f64::INFINITY, speed, Sigmoid::Linear, 0.0);
            let move_ = (5.0 * move_ + 1.0) / 6.0;
            small_control * stand_reward * move_
        }
    }
}
