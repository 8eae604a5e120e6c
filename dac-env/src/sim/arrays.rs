//! The model's and data's arrays as typed slices, their lengths from the
//! compiled model.

use std::ffi::c_int;

use super::{JointType, SensorSlot, Sim};
use crate::ffi::bindings as mj;

macro_rules! data_slices {
    ($($(#[$doc:meta])* $get:ident, $get_mut:ident, $field:ident, $len:expr;)*) => {
        $(
            $(#[$doc])*
            pub fn $get(&self) -> &[f64] {
                let len = { let m = self.model(); $len(m) };
                // SAFETY: MuJoCo allocated `len` mjtNums for this field in mj_makeData.
                unsafe { slice_or_empty(self.data().$field, len) }
            }
            $(#[$doc])*
            pub fn $get_mut(&mut self) -> &mut [f64] {
                let len = { let m = self.model(); $len(m) };
                // SAFETY: as above, and `&mut self` gives exclusive access.
                unsafe { slice_or_empty_mut(self.data_mut().$field, len) }
            }
        )*
    };
}

macro_rules! model_slices {
    ($($(#[$doc:meta])* $get:ident, $get_mut:ident, $field:ident, $ty:ty, $len:expr;)*) => {
        $(
            $(#[$doc])*
            pub fn $get(&self) -> &[$ty] {
                let m = self.model();
                // SAFETY: MuJoCo allocated `len` entries for this field when compiling.
                unsafe { slice_or_empty(m.$field, $len(m)) }
            }
            $(#[$doc])*
            pub fn $get_mut(&mut self) -> &mut [$ty] {
                let len = { let m = self.model(); $len(m) };
                // SAFETY: as above, and `&mut self` gives exclusive access.
                unsafe { slice_or_empty_mut(self.model_mut().$field, len) }
            }
        )*
    };
}

macro_rules! model_slices_ro {
    ($($(#[$doc:meta])* $get:ident, $field:ident, $ty:ty, $len:expr;)*) => {
        $(
            $(#[$doc])*
            pub fn $get(&self) -> &[$ty] {
                let m = self.model();
                // SAFETY: MuJoCo allocated `len` entries for this field when compiling.
                unsafe { slice_or_empty(m.$field, $len(m)) }
            }
        )*
    };
}

pub(super) unsafe fn slice_or_empty<'a, T>(p: *const T, len: usize) -> &'a [T] {
    if p.is_null() || len == 0 {
        &[]
    } else {
        // SAFETY: the caller guarantees `p` points at `len` initialised values.
        unsafe { std::slice::from_raw_parts(p, len) }
    }
}

unsafe fn slice_or_empty_mut<'a, T>(p: *mut T, len: usize) -> &'a mut [T] {
    if p.is_null() || len == 0 {
        &mut []
    } else {
        // SAFETY: the caller guarantees `p` points at `len` initialised values
        // and that nothing else aliases them for `'a`.
        unsafe { std::slice::from_raw_parts_mut(p, len) }
    }
}

/// A MuJoCo count or index as a `usize` (negative: 0).
pub(super) fn n(x: c_int) -> usize {
    usize::try_from(x).unwrap_or(0)
}

impl Sim {
    data_slices! {
        /// Generalised positions (nq).
        qpos, qpos_mut, qpos, |m: &mj::mjModel| n(m.nq);
        /// Generalised velocities (nv).
        qvel, qvel_mut, qvel, |m: &mj::mjModel| n(m.nv);
        /// Generalised accelerations (nv).
        qacc, qacc_mut, qacc, |m: &mj::mjModel| n(m.nv);
        /// Actuator activations (na).
        act, act_mut, act, |m: &mj::mjModel| n(m.na);
        /// The constraint solver's warm start, the previous step's qacc (nv).
        qacc_warmstart, qacc_warmstart_mut, qacc_warmstart, |m: &mj::mjModel| n(m.nv);
        /// Controls (nu).
        ctrl, ctrl_mut, ctrl, |m: &mj::mjModel| n(m.nu);
        /// Body frame positions (nbody × 3).
        xpos, xpos_mut, xpos, |m: &mj::mjModel| 3 * n(m.nbody);
        /// Body frame orientations, row-major 3×3 (nbody × 9).
        xmat, xmat_mut, xmat, |m: &mj::mjModel| 9 * n(m.nbody);
        /// Body centres of mass (nbody × 3).
        xipos, xipos_mut, xipos, |m: &mj::mjModel| 3 * n(m.nbody);
        /// Geom positions (ngeom × 3).
        geom_xpos, geom_xpos_mut, geom_xpos, |m: &mj::mjModel| 3 * n(m.ngeom);
        /// Geom orientations (ngeom × 9).
        geom_xmat, geom_xmat_mut, geom_xmat, |m: &mj::mjModel| 9 * n(m.ngeom);
        /// Site positions (nsite × 3).
        site_xpos, site_xpos_mut, site_xpos, |m: &mj::mjModel| 3 * n(m.nsite);
        /// Sensor values (nsensordata).
        sensordata, sensordata_mut, sensordata, |m: &mj::mjModel| n(m.nsensordata);
    }

    // Index and type arrays are read-only: a bad value there would make
    // MuJoCo index out of bounds.
    model_slices_ro! {
        /// Joint types, raw `mjtJoint` (njnt).
        jnt_type, jnt_type, c_int, |m: &mj::mjModel| n(m.njnt);
        /// First qpos index of each joint (njnt).
        jnt_qposadr, jnt_qposadr, c_int, |m: &mj::mjModel| n(m.njnt);
        /// First dof index of each joint (njnt).
        jnt_dofadr, jnt_dofadr, c_int, |m: &mj::mjModel| n(m.njnt);
        /// Whether each joint is limited (njnt).
        jnt_limited, jnt_limited, u8, |m: &mj::mjModel| n(m.njnt);
        /// First sensordata index of each sensor (nsensor).
        sensor_adr, sensor_adr, c_int, |m: &mj::mjModel| n(m.nsensor);
        /// Number of values of each sensor (nsensor).
        sensor_dim, sensor_dim, c_int, |m: &mj::mjModel| n(m.nsensor);
    }

    // Value arrays may be edited (dm_control's per-episode model edits).
    model_slices! {
        /// Joint ranges in radians / metres (njnt × 2).
        jnt_range, jnt_range_mut, jnt_range, f64, |m: &mj::mjModel| 2 * n(m.njnt);
        /// Control ranges (nu × 2).
        actuator_ctrlrange, actuator_ctrlrange_mut, actuator_ctrlrange, f64, |m: &mj::mjModel| 2 * n(m.nu);
        /// Geom positions in the parent body frame (ngeom × 3).
        geom_pos, geom_pos_mut, geom_pos, f64, |m: &mj::mjModel| 3 * n(m.ngeom);
        /// Geom sizes (ngeom × 3).
        geom_size, geom_size_mut, geom_size, f64, |m: &mj::mjModel| 3 * n(m.ngeom);
        /// Site sizes (nsite × 3).
        site_size, site_size_mut, site_size, f64, |m: &mj::mjModel| 3 * n(m.nsite);
        /// Site positions in the parent body frame (nsite × 3).
        site_pos, site_pos_mut, site_pos, f64, |m: &mj::mjModel| 3 * n(m.nsite);
        /// Site colours, RGBA (nsite × 4; visual only).
        site_rgba, site_rgba_mut, site_rgba, f32, |m: &mj::mjModel| 4 * n(m.nsite);
        /// Damping of each degree of freedom (nv).
        dof_damping, dof_damping_mut, dof_damping, f64, |m: &mj::mjModel| n(m.nv);
        /// Light positions (nlight × 3).
        light_pos, light_pos_mut, light_pos, f64, |m: &mj::mjModel| 3 * n(m.nlight);
        /// Mass of each body's subtree (nbody).
        body_subtreemass, body_subtreemass_mut, body_subtreemass, f64, |m: &mj::mjModel| n(m.nbody);
        /// Initial qpos (nq).
        qpos0, qpos0_mut, qpos0, f64, |m: &mj::mjModel| n(m.nq);
    }

    /// Joint `j`'s type.
    pub fn joint_type(&self, j: usize) -> JointType {
        match self.jnt_type()[j] as u32 {
            mj::mjJNT_FREE => JointType::Free,
            mj::mjJNT_BALL => JointType::Ball,
            mj::mjJNT_SLIDE => JointType::Slide,
            _ => JointType::Hinge,
        }
    }

    /// The values of one sensor.
    #[inline]
    pub fn sensor(&self, slot: SensorSlot) -> &[f64] {
        &self.sensordata()[slot.adr..slot.adr + slot.dim]
    }
}
