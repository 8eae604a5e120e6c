//! The error and the small value types the [`Sim`](super::Sim) API speaks.

use std::ffi::c_int;

use thiserror::Error;

use crate::ffi::bindings as mj;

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
    pub(super) fn raw(self) -> c_int {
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

    pub(super) fn label(self) -> &'static str {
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
