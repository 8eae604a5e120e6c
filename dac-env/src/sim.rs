//! A safe owner of one MuJoCo `mjModel` + `mjData` pair.
//!
//! [`Sim`] frees both on drop, exposes the arrays the tasks read as typed
//! slices (lengths from the compiled model), resolves names to ids (done once
//! at task construction, never per step), and runs MuJoCo's stepping calls
//! with the error hook checked after each (see [`crate::ffi`]).

use std::ffi::{CString, c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

use crate::ffi::{self, bindings as mj};

/// Number of MuJoCo warning kinds (`mjNWARNING`).
pub const N_WARNINGS: usize = mj::mjNWARNING as usize;

/// Errors from loading or driving a simulation.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// The library could not be used (wrong version).
    #[error("{0}")]
    Library(String),
    /// `mj_loadXML` refused the file.
    #[error("MuJoCo could not load {path}: {message}")]
    Load {
        /// The XML file.
        path: String,
        /// MuJoCo's compiler message.
        message: String,
    },
    /// A named object is not in the model.
    #[error("model {model} has no {kind} named {name:?}")]
    UnknownName {
        /// The model's file name.
        model: String,
        /// Object kind (body, joint, ...).
        kind: &'static str,
        /// The name looked up.
        name: String,
    },
    /// MuJoCo raised an error (`mju_error`) during a call; the simulation
    /// must not be used any more.
    #[error("MuJoCo error: {0}")]
    Mujoco(String),
    /// I/O while writing an edited model file.
    #[error("{0}")]
    Io(String),
}

/// Kinds of named model objects (`mjtObj`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjKind {
    /// A body (`mjOBJ_BODY`).
    Body,
    /// A joint (`mjOBJ_JOINT`).
    Joint,
    /// A geom (`mjOBJ_GEOM`).
    Geom,
    /// A site (`mjOBJ_SITE`).
    Site,
    /// A sensor (`mjOBJ_SENSOR`).
    Sensor,
    /// An actuator (`mjOBJ_ACTUATOR`).
    Actuator,
    /// A light (`mjOBJ_LIGHT`).
    Light,
    /// A camera (`mjOBJ_CAMERA`).
    Camera,
}

impl ObjKind {
    fn raw(self) -> c_int {
        (match self {
            ObjKind::Body => mj::mjOBJ_BODY,
            ObjKind::Joint => mj::mjOBJ_JOINT,
            ObjKind::Geom => mj::mjOBJ_GEOM,
            ObjKind::Site => mj::mjOBJ_SITE,
            ObjKind::Sensor => mj::mjOBJ_SENSOR,
            ObjKind::Actuator => mj::mjOBJ_ACTUATOR,
            ObjKind::Light => mj::mjOBJ_LIGHT,
            ObjKind::Camera => mj::mjOBJ_CAMERA,
        }) as c_int
    }

    fn label(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Geom => "geom",
            ObjKind::Site => "site",
            ObjKind::Sensor => "sensor",
            ObjKind::Actuator => "actuator",
            ObjKind::Light => "light",
            ObjKind::Camera => "camera",
        }
    }
}

/// Where one sensor's values sit in `sensordata`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SensorSlot {
    /// First index in `sensordata`.
    pub adr: usize,
    /// Number of values.
    pub dim: usize,
}

/// Joint types (`mjtJoint`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointType {
    /// Free joint: 7 qpos (position, quaternion), 6 dofs.
    Free,
    /// Ball joint: 4 qpos (quaternion), 3 dofs.
    Ball,
    /// Slide joint: 1 qpos, 1 dof.
    Slide,
    /// Hinge joint: 1 qpos, 1 dof.
    Hinge,
}

/// One compiled MuJoCo model with its simulation data. Owns both; freed on drop.
#[derive(Debug)]
pub struct Sim {
    m: NonNull<mj::mjModel>,
    d: NonNull<mj::mjData>,
    name: String,
    failed: Option<String>,
}

// SAFETY: the model and data are owned exclusively by this value and MuJoCo
// keeps no thread-affine state in them; `&mut self` serialises all mutation.
unsafe impl Send for Sim {}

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

unsafe fn slice_or_empty<'a, T>(p: *const T, len: usize) -> &'a [T] {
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

fn n(x: c_int) -> usize {
    usize::try_from(x).unwrap_or(0)
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Serialises `mj_loadXML`: MuJoCo 2.2.2's XML front end keeps process-wide
/// state (the last loaded model, kept for `mj_saveLastXML`).
static LOAD_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Sim {
    /// Compiles the MJCF file at `path` and allocates its data.
    pub fn load(path: &Path) -> Result<Sim, SimError> {
        ffi::install_hooks().map_err(SimError::Library)?;
        let display = path.display().to_string();
        let cpath =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| SimError::Load {
                path: display.clone(),
                message: "path contains a NUL byte".into(),
            })?;
        let mut err = [0 as c_char; 1000];
        let errors_before = ffi::thread_error_count();
        let guard = LOAD_LOCK.lock().unwrap_or_else(|p| p.into_inner());
        // SAFETY: valid NUL-terminated path, no VFS, error buffer of the given size.
        let m = unsafe {
            mj::mj_loadXML(
                cpath.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr(),
                err.len() as c_int,
            )
        };
        drop(guard);
        let message = || {
            // SAFETY: MuJoCo NUL-terminates the buffer (it was zeroed, too).
            let s = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
            s.to_string_lossy().into_owned()
        };
        let Some(m) = NonNull::new(m) else {
            let mut msg = message();
            if ffi::thread_error_count() != errors_before {
                msg = format!("{msg} {}", ffi::last_error());
            }
            return Err(SimError::Load {
                path: display,
                message: msg,
            });
        };
        // SAFETY: `m` is a valid compiled model.
        let d = unsafe { mj::mj_makeData(m.as_ptr()) };
        let Some(d) = NonNull::new(d).filter(|_| ffi::thread_error_count() == errors_before) else {
            // SAFETY: `m` came from mj_loadXML and is not used afterwards.
            unsafe { mj::mj_deleteModel(m.as_ptr()) };
            if !d.is_null() {
                // SAFETY: `d` came from mj_makeData and is not used afterwards.
                unsafe { mj::mj_deleteData(d) };
            }
            return Err(SimError::Load {
                path: display,
                message: format!("mj_makeData failed: {}", ffi::last_error()),
            });
        };
        let name = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or(display);
        Ok(Sim {
            m,
            d,
            name,
            failed: None,
        })
    }

    /// Compiles MJCF text as if it were a file in folder `dir` (so relative
    /// includes and asset paths resolve there). The text is written to a
    /// uniquely named temporary file in `dir`, loaded and removed.
    pub fn load_xml_str(xml: &str, dir: &Path, stem: &str) -> Result<Sim, SimError> {
        let unique = format!(
            ".dac-env-{stem}-{}-{}.xml",
            std::process::id(),
            TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        );
        let path = dir.join(unique);
        std::fs::write(&path, xml).map_err(|e| {
            SimError::Io(format!(
                "cannot write the edited model {} (the model folder must be writable): {e}",
                path.display()
            ))
        })?;
        let result = Sim::load(&path);
        let _ = std::fs::remove_file(&path);
        result.map(|mut s| {
            s.name = format!("{stem} (edited)");
            s
        })
    }

    fn model(&self) -> &mj::mjModel {
        // SAFETY: `m` is valid for the life of `self`.
        unsafe { self.m.as_ref() }
    }

    fn model_mut(&mut self) -> &mut mj::mjModel {
        // SAFETY: `m` is valid and exclusively owned.
        unsafe { self.m.as_mut() }
    }

    fn data(&self) -> &mj::mjData {
        // SAFETY: `d` is valid for the life of `self`.
        unsafe { self.d.as_ref() }
    }

    fn data_mut(&mut self) -> &mut mj::mjData {
        // SAFETY: `d` is valid and exclusively owned.
        unsafe { self.d.as_mut() }
    }

    /// The compiled model, for the renderer's MuJoCo calls.
    pub(crate) fn raw_model(&self) -> *const mj::mjModel {
        self.m.as_ptr()
    }

    /// The simulation data, for the renderer's MuJoCo calls.
    pub(crate) fn raw_data(&mut self) -> *mut mj::mjData {
        self.d.as_ptr()
    }

    /// Number of cameras defined in the model (`ncam`).
    pub fn ncam(&self) -> usize {
        n(self.model().ncam)
    }

    /// The names of the model's cameras, by id (an unnamed camera is `""`).
    pub fn camera_names(&self) -> Vec<String> {
        let m = self.model();
        // SAFETY: MuJoCo allocated `ncam` name addresses and `nnames` bytes
        // of NUL-separated names when compiling.
        let adr = unsafe { slice_or_empty(m.name_camadr, n(m.ncam)) };
        let names = unsafe { slice_or_empty(m.names, n(m.nnames)) };
        adr.iter()
            .map(|&a| {
                let start = n(a).min(names.len());
                let bytes: Vec<u8> = names[start..]
                    .iter()
                    .take_while(|&&c| c != 0)
                    .map(|&c| c as u8)
                    .collect();
                String::from_utf8_lossy(&bytes).into_owned()
            })
            .collect()
    }

    /// The model's name (its file name).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Looks a named object up; the error names the model, kind and name.
    pub fn id(&self, kind: ObjKind, name: &str) -> Result<usize, SimError> {
        let unknown = || SimError::UnknownName {
            model: self.name.clone(),
            kind: kind.label(),
            name: name.to_string(),
        };
        let cname = CString::new(name).map_err(|_| unknown())?;
        // SAFETY: valid model and NUL-terminated name; mj_name2id never errors.
        let id = unsafe { mj::mj_name2id(self.m.as_ptr(), kind.raw(), cname.as_ptr()) };
        usize::try_from(id).map_err(|_| unknown())
    }

    /// Resolves a sensor name to its slot in `sensordata`.
    pub fn sensor_slot(&self, name: &str) -> Result<SensorSlot, SimError> {
        let id = self.id(ObjKind::Sensor, name)?;
        Ok(SensorSlot {
            adr: n(self.sensor_adr()[id]),
            dim: n(self.sensor_dim()[id]),
        })
    }

    /// Resolves a joint name to its first `qpos` index.
    pub fn joint_qpos_adr(&self, name: &str) -> Result<usize, SimError> {
        let id = self.id(ObjKind::Joint, name)?;
        Ok(n(self.jnt_qposadr()[id]))
    }

    /// Resolves a joint name to its first `qvel` (dof) index.
    pub fn joint_dof_adr(&self, name: &str) -> Result<usize, SimError> {
        let id = self.id(ObjKind::Joint, name)?;
        Ok(n(self.jnt_dofadr()[id]))
    }

    /// Number of generalised coordinates.
    pub fn nq(&self) -> usize {
        n(self.model().nq)
    }
    /// Number of degrees of freedom.
    pub fn nv(&self) -> usize {
        n(self.model().nv)
    }
    /// Number of actuators (controls).
    pub fn nu(&self) -> usize {
        n(self.model().nu)
    }
    /// Number of actuator activations.
    pub fn na(&self) -> usize {
        n(self.model().na)
    }
    /// Number of bodies (including the world body).
    pub fn nbody(&self) -> usize {
        n(self.model().nbody)
    }
    /// Number of joints.
    pub fn njnt(&self) -> usize {
        n(self.model().njnt)
    }
    /// Number of geoms.
    pub fn ngeom(&self) -> usize {
        n(self.model().ngeom)
    }
    /// Number of sites.
    pub fn nsite(&self) -> usize {
        n(self.model().nsite)
    }
    /// Number of sensors.
    pub fn nsensor(&self) -> usize {
        n(self.model().nsensor)
    }
    /// Total number of sensor values.
    pub fn nsensordata(&self) -> usize {
        n(self.model().nsensordata)
    }
    /// Number of lights.
    pub fn nlight(&self) -> usize {
        n(self.model().nlight)
    }
    /// Physics timestep (`opt.timestep`).
    pub fn timestep(&self) -> f64 {
        self.model().opt.timestep
    }
    /// Whether the model integrates with RK4.
    pub fn is_rk4(&self) -> bool {
        self.model().opt.integrator == mj::mjINT_RK4 as c_int
    }
    /// Gravity vector (`opt.gravity`).
    pub fn gravity(&self) -> [f64; 3] {
        self.model().opt.gravity
    }
    /// Number of active contacts.
    pub fn ncon(&self) -> usize {
        n(self.data().ncon)
    }
    /// Simulation time.
    pub fn time(&self) -> f64 {
        self.data().time
    }
    /// Sets the simulation time.
    pub fn set_time(&mut self, t: f64) {
        self.data_mut().time = t;
    }
    /// `data.warning[i].number` for every warning kind.
    pub fn warning_counts(&self) -> [i32; N_WARNINGS] {
        let mut out = [0; N_WARNINGS];
        for (o, w) in out.iter_mut().zip(self.data().warning.iter()) {
            *o = w.number;
        }
        out
    }

    /// Sum of `mjData.warning[i].number` changes against `before`, as a
    /// reason string if any counter changed.
    pub fn new_warning(&self, before: &[i32; N_WARNINGS]) -> Option<String> {
        let now = self.warning_counts();
        let i = (0..N_WARNINGS).find(|&i| now[i] != before[i])?;
        let info = self.data().warning[i].lastinfo;
        let text = ffi::last_warning();
        Some(format!(
            "MuJoCo warning {} (info {info}){}{}",
            ffi::warning_name(i),
            if text.is_empty() { "" } else { ": " },
            text.trim()
        ))
    }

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

    /// Whether qpos, qvel, qacc and act are all finite.
    pub fn state_is_finite(&self) -> Option<&'static str> {
        if !self.qpos().iter().all(|x| x.is_finite()) {
            return Some("non-finite qpos");
        }
        if !self.qvel().iter().all(|x| x.is_finite()) {
            return Some("non-finite qvel");
        }
        if !self.qacc().iter().all(|x| x.is_finite()) {
            return Some("non-finite qacc");
        }
        if !self.act().iter().all(|x| x.is_finite()) {
            return Some("non-finite act");
        }
        None
    }

    /// The error that made this simulation unusable, if any.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    #[inline]
    fn call(
        &mut self,
        f: unsafe extern "C" fn(*const mj::mjModel, *mut mj::mjData),
    ) -> Result<(), SimError> {
        if let Some(e) = &self.failed {
            return Err(SimError::Mujoco(e.clone()));
        }
        let before = ffi::thread_error_count();
        // SAFETY: valid model/data owned by self; all MuJoCo entry points
        // used here take exactly (const mjModel*, mjData*).
        unsafe { f(self.m.as_ptr(), self.d.as_ptr()) };
        if ffi::thread_error_count() != before {
            let msg = ffi::last_error();
            self.failed = Some(msg.clone());
            return Err(SimError::Mujoco(msg));
        }
        Ok(())
    }

    /// `mj_resetData`: qpos = qpos0, everything else zero (warnings too).
    pub fn reset_data(&mut self) -> Result<(), SimError> {
        self.call(mj::mj_resetData)
    }
    /// `mj_forward`.
    pub fn forward(&mut self) -> Result<(), SimError> {
        self.call(mj::mj_forward)
    }
    /// `mj_forward` with `mjDSBL_ACTUATION` set for the call (dm_control's
    /// reset-time forward).
    pub fn forward_without_actuation(&mut self) -> Result<(), SimError> {
        let flags = self.model().opt.disableflags;
        self.model_mut().opt.disableflags = flags | mj::mjDSBL_ACTUATION as c_int;
        let r = self.call(mj::mj_forward);
        self.model_mut().opt.disableflags = flags;
        r
    }
    /// `mj_step`.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.call(mj::mj_step)
    }
    /// `mj_step1` (position and velocity stages).
    pub fn step1(&mut self) -> Result<(), SimError> {
        self.call(mj::mj_step1)
    }
    /// `mj_step2` (acceleration stage and integration).
    pub fn step2(&mut self) -> Result<(), SimError> {
        self.call(mj::mj_step2)
    }

    /// dm_control's `Physics.step(n)` ("legacy step"): for non-RK4 models
    /// `mj_step2`, then `mj_step` × (n−1), then `mj_step1`; for RK4 models
    /// `mj_step` × n, then `mj_step1`. `n` must be at least 1.
    pub fn legacy_step(&mut self, n: usize) -> Result<(), SimError> {
        if self.is_rk4() {
            for _ in 0..n {
                self.step()?;
            }
        } else {
            self.step2()?;
            for _ in 1..n {
                self.step()?;
            }
        }
        self.step1()
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        // SAFETY: both were allocated by MuJoCo for this value and are freed once.
        unsafe {
            mj::mj_deleteData(self.d.as_ptr());
            mj::mj_deleteModel(self.m.as_ptr());
        }
    }
}

/// Column `c` of row `r` of body/geom rotation `i` in an `xmat`-like array.
#[inline]
pub fn mat(xmat: &[f64], i: usize, r: usize, c: usize) -> f64 {
    xmat[9 * i + 3 * r + c]
}

/// Entry `i` of a packed array of 3-vectors.
#[inline]
pub fn vec3(a: &[f64], i: usize) -> [f64; 3] {
    [a[3 * i], a[3 * i + 1], a[3 * i + 2]]
}

/// `Rᵀ v` for the row-major rotation `i` of an `xmat`-like array (`v` in the
/// frame of body `i`; dm_control's `v.dot(R)`).
#[inline]
pub fn to_local(xmat: &[f64], i: usize, v: [f64; 3]) -> [f64; 3] {
    let r = &xmat[9 * i..9 * i + 9];
    [
        v[0] * r[0] + v[1] * r[3] + v[2] * r[6],
        v[0] * r[1] + v[1] * r[4] + v[2] * r[7],
        v[0] * r[2] + v[1] * r[5] + v[2] * r[8],
    ]
}
