//! Driving the simulation: MuJoCo's stepping calls with the error hook
//! checked after each, and the health checks (warnings, finiteness).

use std::ffi::c_int;

use super::{N_WARNINGS, Sim, SimError};
use crate::ffi::{self, bindings as mj};

impl Sim {
    /// `data.warning[i].number` for every warning kind.
    pub(crate) fn warning_counts(&self) -> [i32; N_WARNINGS] {
        let mut out = [0; N_WARNINGS];
        for (o, w) in out.iter_mut().zip(self.data().warning.iter()) {
            *o = w.number;
        }
        out
    }

    /// Sum of `mjData.warning[i].number` changes against `before`, as a
    /// reason string if any counter changed.
    pub(crate) fn new_warning(&self, before: &[i32; N_WARNINGS]) -> Option<String> {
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

    /// Whether qpos, qvel, qacc and act are all finite.
    pub(crate) fn state_is_finite(&self) -> Option<&'static str> {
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
    pub(crate) fn forward_without_actuation(&mut self) -> Result<(), SimError> {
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
