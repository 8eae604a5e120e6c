//! finger-spin, finger-turn_easy, finger-turn_hard (`finger.xml`, not
//! edited; per-episode model edits: spin lowers the spinner's damping, turn
//! places and sizes the target site).

use dac_core::env::EnvError;

use crate::dmc::{ObsKeyLen, PaperSet, Task, TaskInfo, TaskRng, obs_len, sim_err};
use crate::randomizers::{contact_free_joints, uniform};
use crate::sim::{ObjKind, SensorSlot, Sim, vec3};
use crate::state::{ModelEdit, ModelField};

const SPIN_KEYS: &[ObsKeyLen] = &[("position", 4), ("velocity", 3), ("touch", 2)];
const TURN_KEYS: &[ObsKeyLen] = &[
    ("position", 4),
    ("velocity", 3),
    ("touch", 2),
    ("target_position", 2),
    ("dist_to_target", 1),
];

const fn info(name: &'static str, keys: &'static [ObsKeyLen]) -> TaskInfo {
    TaskInfo {
        name,
        obs_dim: obs_len(keys),
        obs_keys: keys,
        sets: &[PaperSet::Table3],
        action_dim: 2,
        n_sub_steps: 2,
        sizes: (3, 3, 2, 0),
    }
}

/// Static facts.
pub(crate) const SPIN: TaskInfo = info("finger-spin", SPIN_KEYS);
/// Static facts.
pub(crate) const TURN_EASY: TaskInfo = info("finger-turn_easy", TURN_KEYS);
/// Static facts.
pub(crate) const TURN_HARD: TaskInfo = info("finger-turn_hard", TURN_KEYS);

/// Spinner damping during finger-spin (the XML has 0.5).
const SPIN_DAMPING: f64 = 0.03;
/// Spin: reward 1 when the hinge turns at least this fast (rad/s, negative).
const SPIN_VELOCITY: f64 = -15.0;
const MAX_INIT_ATTEMPTS: usize = 1000;

/// Which finger task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Goal {
    /// Spin the body fast.
    Spin,
    /// Turn the tip into a target of this radius (0.07 easy, 0.03 hard).
    Turn(f64),
}

/// The turn tasks' target radii.
pub(crate) const EASY_RADIUS: f64 = 0.07;
/// The turn tasks' target radii.
pub(crate) const HARD_RADIUS: f64 = 0.03;

pub(crate) struct Finger {
    goal: Goal,
    hinge_dof: usize,
    spinner: usize,
    cap1: usize,
    target_site: usize,
    tip_site: usize,
    proximal: SensorSlot,
    distal: SensorSlot,
    velocities: [SensorSlot; 3],
    hinge_velocity: SensorSlot,
    tip: SensorSlot,
    target: SensorSlot,
    spinner_pos: SensorSlot,
    touch: [SensorSlot; 2],
    edits: Vec<ModelEdit>,
}

impl Finger {
    pub(crate) fn load(goal: Goal) -> Result<(Sim, Self), EnvError> {
        let sim = super::load_suite("finger.xml")?;
        let slot = |n: &str| sim.sensor_slot(n).map_err(sim_err);
        let hinge_dof = sim.joint_dof_adr("hinge").map_err(sim_err)?;
        let target_site = sim.id(ObjKind::Site, "target").map_err(sim_err)?;
        let tip_site = sim.id(ObjKind::Site, "tip").map_err(sim_err)?;
        let edit = |field, id, name| ModelEdit { field, id, name };
        let edits = match goal {
            Goal::Spin => vec![
                edit(ModelField::DofDamping, hinge_dof, "hinge"),
                edit(ModelField::SiteRgba, target_site, "target"),
                edit(ModelField::SiteRgba, tip_site, "tip"),
            ],
            Goal::Turn(_) => vec![
                edit(ModelField::SitePos, target_site, "target"),
                edit(ModelField::SiteSize, target_site, "target"),
            ],
        };
        let task = Finger {
            goal,
            hinge_dof,
            spinner: sim.id(ObjKind::Body, "spinner").map_err(sim_err)?,
            cap1: sim.id(ObjKind::Geom, "cap1").map_err(sim_err)?,
            target_site,
            tip_site,
            proximal: slot("proximal")?,
            distal: slot("distal")?,
            velocities: [
                slot("proximal_velocity")?,
                slot("distal_velocity")?,
                slot("hinge_velocity")?,
            ],
            hinge_velocity: slot("hinge_velocity")?,
            tip: slot("tip")?,
            target: slot("target")?,
            spinner_pos: slot("spinner")?,
            touch: [slot("touchtop")?, slot("touchbottom")?],
            edits,
        };
        Ok((sim, task))
    }

    /// `(x, z)` of a framepos sensor relative to the spinner.
    fn relative(&self, sim: &Sim, s: SensorSlot) -> [f64; 2] {
        let p = sim.sensor(s);
        let c = sim.sensor(self.spinner_pos);
        [p[0] - c[0], p[2] - c[2]]
    }

    /// `|target − tip| − target radius` (≤ 0: the tip is in the target).
    fn dist_to_target(&self, sim: &Sim) -> f64 {
        let t = self.relative(sim, self.target);
        let p = self.relative(sim, self.tip);
        let d = ((t[0] - p[0]).powi(2) + (t[1] - p[1]).powi(2)).sqrt();
        d - sim.site_size()[3 * self.target_site]
    }
}

impl Task for Finger {
    fn initialize_episode(&mut self, sim: &mut Sim, rng: &mut TaskRng) -> Result<(), EnvError> {
        match self.goal {
            Goal::Spin => {
                sim.dof_damping_mut()[self.hinge_dof] = SPIN_DAMPING;
                for s in [self.target_site, self.tip_site] {
                    sim.site_rgba_mut()[4 * s + 3] = 0.0;
                }
            }
            Goal::Turn(radius) => {
                use std::f64::consts::PI;
                let angle = uniform(rng, -PI, PI);
                // The hinge anchor is the spinner body's origin (fixed body).
                let hinge = vec3(sim.xpos(), self.spinner);
                let size = sim.geom_size();
                let reach = size[3 * self.cap1] + size[3 * self.cap1 + 1] + size[3 * self.cap1 + 2];
                let t = self.target_site;
                sim.site_pos_mut()[3 * t] = hinge[0] + reach * angle.sin();
                sim.site_pos_mut()[3 * t + 2] = hinge[2] + reach * angle.cos();
                sim.site_size_mut()[3 * t] = radius;
            }
        }
        contact_free_joints(sim, rng, MAX_INIT_ATTEMPTS, "finger")
    }

    fn observe(&self, sim: &Sim, out: &mut [f64]) {
        out[0] = sim.sensor(self.proximal)[0];
        out[1] = sim.sensor(self.distal)[0];
        out[2..4].copy_from_slice(&self.relative(sim, self.tip));
        for (o, &s) in out[4..7].iter_mut().zip(&self.velocities) {
            *o = sim.sensor(s)[0];
        }
        for (o, &s) in out[7..9].iter_mut().zip(&self.touch) {
            *o = sim.sensor(s)[0].ln_1p();
        }
        if let Goal::Turn(_) = self.goal {
            out[9..11].copy_from_slice(&self.relative(sim, self.target));
            out[11] = self.dist_to_target(sim);
        }
    }

    fn reward(&self, sim: &Sim) -> f64 {
        let hit = match self.goal {
            Goal::Spin => sim.sensor(self.hinge_velocity)[0] <= SPIN_VELOCITY,
            Goal::Turn(_) => self.dist_to_target(sim) <= 0.0,
        };
        if hit { 1.0 } else { 0.0 }
    }

    fn model_edits(&self) -> &[ModelEdit] {
        &self.edits
    }
}
