//! The physics state of a task: what [`crate::DmcEnv::physics_state`] reads
//! and [`crate::DmcEnv::set_physics_state`] writes, so that one call puts a
//! task into a recorded state (e.g. one taken from dm_control).
//!
//! Besides the `mjData` state (time, qpos, qvel, act, ctrl and the solver's
//! warm start) it holds the model values the task edits at each reset
//! (docs/references.md, DMC §4: fish, swimmer, finger and reacher targets, swimmer's
//! light, finger-spin's damping), since rewards and observations read them.

use crate::sim::Sim;

/// A model array that a task edits at each reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ModelField {
    /// `model.geom_pos` (3 per geom).
    GeomPos,
    /// `model.geom_size` (3 per geom).
    GeomSize,
    /// `model.site_pos` (3 per site).
    SitePos,
    /// `model.site_size` (3 per site).
    SiteSize,
    /// `model.site_rgba` (4 per site; visual only; f32 in MuJoCo, exact in f64).
    SiteRgba,
    /// `model.light_pos` (3 per light).
    LightPos,
    /// `model.dof_damping` (1 per dof).
    DofDamping,
}

impl ModelField {
    /// Values per element.
    pub fn width(self) -> usize {
        match self {
            ModelField::SiteRgba => 4,
            ModelField::DofDamping => 1,
            _ => 3,
        }
    }

    /// MuJoCo's name of the array.
    pub fn name(self) -> &'static str {
        match self {
            ModelField::GeomPos => "geom_pos",
            ModelField::GeomSize => "geom_size",
            ModelField::SitePos => "site_pos",
            ModelField::SiteSize => "site_size",
            ModelField::SiteRgba => "site_rgba",
            ModelField::LightPos => "light_pos",
            ModelField::DofDamping => "dof_damping",
        }
    }

    /// Reads element `id` of this array.
    pub fn read(self, sim: &Sim, id: usize) -> Vec<f64> {
        let w = self.width();
        let r = w * id..w * id + w;
        match self {
            ModelField::GeomPos => sim.geom_pos()[r].to_vec(),
            ModelField::GeomSize => sim.geom_size()[r].to_vec(),
            ModelField::SitePos => sim.site_pos()[r].to_vec(),
            ModelField::SiteSize => sim.site_size()[r].to_vec(),
            ModelField::SiteRgba => sim.site_rgba()[r].iter().map(|&x| f64::from(x)).collect(),
            ModelField::LightPos => sim.light_pos()[r].to_vec(),
            ModelField::DofDamping => sim.dof_damping()[r].to_vec(),
        }
    }

    /// Writes element `id` of this array (`values.len()` must be the width).
    pub fn write(self, sim: &mut Sim, id: usize, values: &[f64]) {
        let w = self.width();
        let r = w * id..w * id + w;
        match self {
            ModelField::GeomPos => sim.geom_pos_mut()[r].copy_from_slice(values),
            ModelField::GeomSize => sim.geom_size_mut()[r].copy_from_slice(values),
            ModelField::SitePos => sim.site_pos_mut()[r].copy_from_slice(values),
            ModelField::SiteSize => sim.site_size_mut()[r].copy_from_slice(values),
            ModelField::SiteRgba => {
                for (o, &v) in sim.site_rgba_mut()[r].iter_mut().zip(values) {
                    *o = v as f32;
                }
            }
            ModelField::LightPos => sim.light_pos_mut()[r].copy_from_slice(values),
            ModelField::DofDamping => sim.dof_damping_mut()[r].copy_from_slice(values),
        }
    }
}

/// One element of a model array that a task edits at each reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ModelEdit {
    /// The array.
    pub field: ModelField,
    /// The element (geom, site, light or dof id).
    pub id: usize,
    /// The element's name in the model (e.g. `"target"`).
    pub name: &'static str,
}

/// The values of one [`ModelEdit`].
#[derive(Clone, Debug, PartialEq)]
pub struct ModelValues {
    /// Which array element.
    pub edit: ModelEdit,
    /// Its values (`edit.field.width()` of them).
    pub values: Vec<f64>,
}

/// A task's complete physics state.
///
/// `qacc_warmstart` is the constraint solver's starting point for the next
/// step (the previous step's accelerations); with a finite number of solver
/// iterations it changes the next state, so an exact continuation needs it.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsState {
    /// Simulation time (s).
    pub time: f64,
    /// Generalised positions (nq).
    pub qpos: Vec<f64>,
    /// Generalised velocities (nv).
    pub qvel: Vec<f64>,
    /// Actuator activations (na).
    pub act: Vec<f64>,
    /// Controls (nu): the last action, as passed (rewards read it).
    pub ctrl: Vec<f64>,
    /// The solver's warm start (nv).
    pub qacc_warmstart: Vec<f64>,
    /// The task's per-episode model edits, in the task's order.
    pub model: Vec<ModelValues>,
}
