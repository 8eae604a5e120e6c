//! A safe owner of one MuJoCo `mjModel` + `mjData` pair.
//!
//! [`Sim`] frees both on drop, exposes the arrays the tasks read as typed
//! slices (lengths from the compiled model), resolves names to ids (done once
//! at task construction, never per step), and runs MuJoCo's stepping calls
//! with the error hook checked after each (see [`crate::ffi`]).
//!
//! The modules: `types` (the error, object kinds, sensor slots, joint
//! types), `arrays` (the typed slices), `stepping` (MuJoCo's stepping calls
//! and health checks), `frames` (helpers over the frame arrays).

use std::ffi::{CString, c_char, c_int};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::ffi::{self, bindings as mj};

mod arrays;
mod frames;
mod stepping;
mod types;

use arrays::{n, slice_or_empty};
pub use frames::{mat, to_local, vec3};
pub use types::{JointType, ObjKind, SensorSlot, SimError};

/// Number of MuJoCo warning kinds (`mjNWARNING`).
pub(crate) const N_WARNINGS: usize = mj::mjNWARNING as usize;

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
    pub(crate) fn load_xml_str(xml: &str, dir: &Path, stem: &str) -> Result<Sim, SimError> {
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
