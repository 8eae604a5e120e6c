//! One environment for Python: a task of the registry (DMC tasks with
//! their variants, `pendulum`) behind dac-core's `ActionRepeat`, the state
//! API of the DMC tasks, and MuJoCo's headless renderer. The Gymnasium
//! class `dac_rs.DmcEnv` (python/dac_rs/envs.py) wraps [`RawEnv`].

use dac_core::ActionRepeat;
use dac_core::env::{ActionSpec, Env, EnvError, EnvSnapshot, ObservationSpec, StepOutcome};
use dac_env::render::{Camera, Renderer};
use dac_env::{DmcEnv, ModelValues, PhysicsState, RewardVariant};
use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::Mutex;

use crate::arrays::f32_array;
use crate::errors::{env_error, guard, runtime_error, unknown_task};

/// A task as built by `dac_env::make` (or the registry, for `pendulum`),
/// keeping the concrete DMC type so the state API and the renderer reach
/// its simulation.
pub enum TaskEnv {
    /// A DMC task.
    Dmc(DmcEnv),
    /// A DMC task with a reward variant (`TASK@reward_scale=10`).
    Variant(RewardVariant<DmcEnv>),
    /// Any other task of the registry.
    Other(Box<dyn Env + Send>),
}

impl TaskEnv {
    /// Builds `task` exactly as `dac_env::make` / the registry would, with
    /// the same seed.
    pub fn make(task: &str, seed: u64) -> PyResult<Self> {
        let registry = dac_run::registry::current();
        if let Err(allowed) = registry.check_task(task) {
            if task.contains('@')
                && registry
                    .check_task(task.split('@').next().unwrap_or(""))
                    .is_ok()
            {
                return Err(PyValueError::new_err(format!("task {task:?}: {allowed}")));
            }
            return Err(unknown_task(format!(
                "unknown task {task:?}; allowed: {allowed}"
            )));
        }
        if !registry.is_dmc(task) {
            return registry
                .make_env(task, seed)
                .map(TaskEnv::Other)
                .map_err(runtime_error);
        }
        let mujoco = |e: EnvError| match dac_run::registry::missing_common() {
            Some(why) => PyRuntimeError::new_err(why),
            None => env_error(e),
        };
        let spec = dac_env::parse_task(task).map_err(env_error)?;
        let env = dac_env::make_dmc(spec.base, seed).map_err(mujoco)?;
        Ok(if spec.variant.is_identity() {
            TaskEnv::Dmc(env)
        } else {
            TaskEnv::Variant(RewardVariant::new(env, spec.variant, seed))
        })
    }

    /// The DMC task, if this is one.
    pub fn dmc(&self) -> Option<&DmcEnv> {
        match self {
            TaskEnv::Dmc(e) => Some(e),
            TaskEnv::Variant(v) => Some(v.inner()),
            TaskEnv::Other(_) => None,
        }
    }

    /// The DMC task, mutably.
    pub fn dmc_mut(&mut self) -> Option<&mut DmcEnv> {
        match self {
            TaskEnv::Dmc(e) => Some(e),
            TaskEnv::Variant(v) => Some(v.inner_mut()),
            TaskEnv::Other(_) => None,
        }
    }

    fn env(&self) -> &dyn Env {
        match self {
            TaskEnv::Dmc(e) => e,
            TaskEnv::Variant(v) => v,
            TaskEnv::Other(o) => o,
        }
    }

    fn env_mut(&mut self) -> &mut dyn Env {
        match self {
            TaskEnv::Dmc(e) => e,
            TaskEnv::Variant(v) => v,
            TaskEnv::Other(o) => o,
        }
    }
}

impl Env for TaskEnv {
    fn observation_spec(&self) -> ObservationSpec {
        self.env().observation_spec()
    }
    fn action_spec(&self) -> ActionSpec {
        self.env().action_spec()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.env_mut().reset(seed, obs)
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        self.env_mut().step(action, obs)
    }
    fn snapshot(&self) -> Option<EnvSnapshot> {
        self.env().snapshot()
    }
    fn restore(&mut self, snapshot: &EnvSnapshot) -> Result<(), EnvError> {
        self.env_mut().restore(snapshot)
    }
}

/// A task with its action repeat, as the trainer runs it.
pub type RepeatedEnv = ActionRepeat<TaskEnv>;

/// Builds `task` with `action_repeat`.
pub fn make_repeated(task: &str, seed: u64, action_repeat: usize) -> PyResult<RepeatedEnv> {
    if action_repeat == 0 {
        return Err(PyValueError::new_err(
            "action_repeat: must be at least 1, got 0",
        ));
    }
    ActionRepeat::new(TaskEnv::make(task, seed)?, action_repeat).map_err(env_error)
}

/// One environment (the native half of `dac_rs.DmcEnv`).
#[pyclass(module = "dac_rs._core")]
pub struct RawEnv {
    // Python may share the object between threads; every method that
    // touches the environment takes `&mut self`, so `get_mut` reaches it
    // without locking.
    env: Mutex<RepeatedEnv>,
    obs: Vec<f32>,
    task: String,
    action_spec: ActionSpec,
    is_mujoco: bool,
}

impl RawEnv {
    fn env(&mut self) -> &mut RepeatedEnv {
        self.env.get_mut().unwrap_or_else(|p| p.into_inner())
    }

    fn dmc(&mut self) -> PyResult<&mut DmcEnv> {
        let err = self.not_dmc();
        self.env().inner_mut().dmc_mut().ok_or(err)
    }

    fn not_dmc(&self) -> PyErr {
        PyTypeError::new_err(format!(
            "{} is not a MuJoCo (DMC) task: it has no physics state and no renderer",
            self.task
        ))
    }
}

#[pymethods]
impl RawEnv {
    /// Builds `task` (a name of `dac_rs.tasks()`, a variant allowed), its
    /// initial-state generator seeded by `seed`.
    #[new]
    fn new(task: &str, seed: u64, action_repeat: usize) -> PyResult<Self> {
        guard(|| {
            let env = make_repeated(task, seed, action_repeat)?;
            let obs = vec![0.0; env.observation_spec().dim];
            Ok(RawEnv {
                action_spec: env.action_spec(),
                is_mujoco: env.inner().dmc().is_some(),
                env: Mutex::new(env),
                obs,
                task: task.to_string(),
            })
        })
    }

    /// The task name.
    #[getter]
    fn task(&self) -> &str {
        &self.task
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    /// Action bounds (low), float32.
    #[getter]
    fn action_low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.action_spec.low)
    }

    /// Action bounds (high), float32.
    #[getter]
    fn action_high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.action_spec.high)
    }

    /// Whether this is a MuJoCo task (state API, renderer).
    #[getter]
    fn is_mujoco(&self) -> bool {
        self.is_mujoco
    }

    /// Seconds of one control step (before action repeat): the physics
    /// timestep times the task's substeps (dm_control's
    /// `control_timestep`), or the pendulum's `dt`.
    #[getter]
    fn control_timestep(&mut self) -> f64 {
        match self.env().inner().dmc() {
            Some(d) => d.sim().timestep() * d.info().n_sub_steps as f64,
            None => dac_core::envs::pendulum::DT,
        }
    }

    /// dm_control's observation keys with their index ranges in the flat
    /// observation: `[(name, start, stop), ...]`.
    fn observation_keys(&mut self) -> PyResult<Vec<(String, usize, usize)>> {
        Ok(self
            .dmc()?
            .observation_keys()
            .into_iter()
            .map(|k| (k.name.to_string(), k.range.start, k.range.end))
            .collect())
    }

    /// Starts an episode (reseeding the initial-state generator with
    /// `seed` if given); returns the first observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let env = self.env.get_mut().unwrap_or_else(|p| p.into_inner());
            env.reset(seed, &mut self.obs).map_err(env_error)?;
            Ok(PyArray1::from_slice(py, &self.obs))
        })
    }

    /// One agent step (action-repeated): `(obs, reward, terminated,
    /// truncated)`. `action` is a float32 array of shape `(action_dim,)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        guard(|| {
            let action = f32_array("action", action, &[&[self.action_spec.dim()]])?;
            let env = self.env.get_mut().unwrap_or_else(|p| p.into_inner());
            let out = env
                .step(action.as_slice()?, &mut self.obs)
                .map_err(env_error)?;
            Ok((
                PyArray1::from_slice(py, &self.obs),
                out.reward,
                out.terminated,
                out.truncated,
            ))
        })
    }

    /// Control steps taken in the current episode (of the underlying task,
    /// before action repeat).
    fn step_count(&mut self) -> PyResult<usize> {
        Ok(self.dmc()?.step_count())
    }

    /// Sets the control steps of the current episode (with
    /// `set_physics_state`, to continue a recorded episode).
    fn set_step_count(&mut self, steps: usize) -> PyResult<()> {
        self.dmc()?.set_step_count(steps).map_err(env_error)
    }

    /// The physics state: `time`, `qpos`, `qvel`, `act`, `ctrl`,
    /// `qacc_warmstart` (float64 arrays) and `model`, the task's
    /// per-episode model edits as `{field: {name: values}}` (e.g.
    /// `{"site_pos": {"target": [x, y, z]}}`, dm_control's
    /// `physics.named.model.site_pos["target"]`).
    fn physics_state<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.dmc()?.physics_state();
        let d = PyDict::new(py);
        d.set_item("time", s.time)?;
        for (k, v) in [
            ("qpos", &s.qpos),
            ("qvel", &s.qvel),
            ("act", &s.act),
            ("ctrl", &s.ctrl),
            ("qacc_warmstart", &s.qacc_warmstart),
        ] {
            d.set_item(k, PyArray1::from_slice(py, v))?;
        }
        let model = PyDict::new(py);
        for m in &s.model {
            let field = m.edit.field.name();
            let inner = match model.get_item(field)? {
                Some(x) => x.cast_into::<PyDict>()?,
                None => {
                    let x = PyDict::new(py);
                    model.set_item(field, &x)?;
                    x
                }
            };
            inner.set_item(m.edit.name, PyArray1::from_slice(py, &m.values))?;
        }
        d.set_item("model", model)?;
        Ok(d)
    }

    /// Puts the task into `state` (a dict as `physics_state` returns, e.g.
    /// built from dm_control's physics); checks every length and value and
    /// names the bad field.
    fn set_physics_state(&mut self, state: &Bound<'_, PyDict>) -> PyResult<()> {
        let task = self.task.clone();
        let template = self.dmc()?.physics_state();
        let get = |key: &str| -> PyResult<Bound<'_, PyAny>> {
            state
                .get_item(key)?
                .ok_or_else(|| PyKeyError::new_err(format!("physics state: missing key {key:?}")))
        };
        let vector = |key: &str| -> PyResult<Vec<f64>> {
            get(key)?.extract::<Vec<f64>>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "physics state: {key:?} must be a sequence of floats"
                ))
            })
        };
        check_physics_keys(state)?;
        let model = physics_model(state, &template, &task)?;
        let time = get("time")?
            .extract::<f64>()
            .map_err(|_| PyTypeError::new_err("physics state: \"time\" must be a float"))?;
        let new = PhysicsState {
            time,
            qpos: vector("qpos")?,
            qvel: vector("qvel")?,
            act: vector("act")?,
            ctrl: vector("ctrl")?,
            qacc_warmstart: vector("qacc_warmstart")?,
            model,
        };
        let err = |e: EnvError| match e {
            EnvError::Other(m) => PyValueError::new_err(m),
            e => env_error(e),
        };
        self.dmc()?.set_physics_state(&new).map_err(err)
    }

    /// The task's observation of the current state, exactly (float64).
    fn observe_f64<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let env = self.dmc()?;
        let mut out = vec![0.0; env.info().obs_dim];
        env.observe_f64(&mut out).map_err(env_error)?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// The reward of the current state (the task's reward function, before
    /// a variant's scale or noise).
    fn reward(&mut self) -> PyResult<f64> {
        Ok(self.dmc()?.reward())
    }

    /// The model's camera names, in id order.
    fn camera_names(&mut self) -> PyResult<Vec<String>> {
        Ok(self.dmc()?.sim().camera_names())
    }
}

/// `set_physics_state`'s keys: an error names the first unknown one and
/// the allowed ones.
fn check_physics_keys(state: &Bound<'_, PyDict>) -> PyResult<()> {
    let allowed = [
        "time",
        "qpos",
        "qvel",
        "act",
        "ctrl",
        "qacc_warmstart",
        "model",
    ];
    for key in state.keys() {
        let key: String = key.extract()?;
        if !allowed.contains(&key.as_str()) {
            return Err(PyValueError::new_err(format!(
                "physics state: unknown key {key:?}; allowed: {}",
                allowed.join(", ")
            )));
        }
    }
    Ok(())
}

/// The values `state["model"]` gives for each of the `template`'s model
/// edits of `task`, in its order; an error names a missing or bad one.
fn physics_model(
    state: &Bound<'_, PyDict>,
    template: &PhysicsState,
    task: &str,
) -> PyResult<Vec<ModelValues>> {
    let model_given = match state.get_item("model")? {
        Some(m) => Some(m.cast_into::<PyDict>().map_err(|_| {
            PyTypeError::new_err("physics state: \"model\" must be a dict {field: {name: values}}")
        })?),
        None => None,
    };
    let mut model = Vec::with_capacity(template.model.len());
    for m in &template.model {
        let (field, name) = (m.edit.field.name(), m.edit.name);
        let values = model_given
            .as_ref()
            .and_then(|d| d.get_item(field).ok().flatten())
            .and_then(|f| f.get_item(name).ok());
        let values = match values {
            Some(v) => v.extract::<Vec<f64>>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "physics state: model[{field:?}][{name:?}] must be a sequence of floats"
                ))
            })?,
            None => {
                return Err(PyKeyError::new_err(format!(
                    "physics state: {} needs model[{field:?}][{name:?}] ({} values)",
                    task,
                    m.values.len()
                )));
            }
        };
        model.push(ModelValues {
            edit: m.edit,
            values,
        });
    }
    Ok(model)
}

/// MuJoCo's headless renderer for one environment's model (EGL or
/// OSMesa); bound to the thread that made it.
#[pyclass(module = "dac_rs._core", unsendable)]
pub struct RawRenderer {
    renderer: Renderer,
    rgb: Vec<u8>,
}

#[pymethods]
impl RawRenderer {
    /// A `width` x `height` renderer for `env`'s model; a clear error where
    /// the machine has no headless OpenGL (EGL or OSMesa).
    #[new]
    fn new(env: &mut RawEnv, width: usize, height: usize) -> PyResult<Self> {
        guard(|| {
            let sim = env.dmc()?.sim();
            let renderer = Renderer::new(sim, width, height)
                .map_err(|e| PyRuntimeError::new_err(format!("render: {e}")))?;
            Ok(RawRenderer {
                renderer,
                rgb: vec![0; width * height * 3],
            })
        })
    }

    /// Draws `env`'s current state from `camera` (a camera name or id,
    /// `"free"`; default the model's first camera) as an `(height, width,
    /// 3)` uint8 array.
    #[pyo3(signature = (env, camera=None))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        env: &mut RawEnv,
        camera: Option<&str>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        guard(|| {
            let sim = env.dmc()?.sim_mut();
            let camera = match camera {
                Some(c) => {
                    Camera::parse(sim, c).map_err(|e| PyValueError::new_err(e.to_string()))?
                }
                None => Camera::Fixed(0),
            };
            self.renderer
                .render(sim, camera, &mut self.rgb)
                .map_err(|e| PyRuntimeError::new_err(format!("render: {e}")))?;
            let (w, h) = (self.renderer.width(), self.renderer.height());
            let flat = PyArray1::from_slice(py, &self.rgb);
            flat.reshape([h, w, 3])
        })
    }
}

/// Every task: `[(name, obs_dim, action_dim, sets), ...]` (`sets`: the
/// paper's benchmark sets the task is in).
#[pyfunction]
pub fn tasks(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let list = PyList::empty(py);
    let pendulum = dac_core::envs::Pendulum::new();
    list.append((
        "pendulum",
        pendulum.observation_spec().dim,
        pendulum.action_spec().dim(),
        Vec::<String>::new(),
    ))?;
    for t in dac_env::TASKS {
        let sets: Vec<String> = t.sets.iter().map(|s| s.label().to_string()).collect();
        list.append((t.name, t.obs_dim, t.action_dim, sets))?;
    }
    Ok(list)
}

/// Control steps of an episode of `task` (a DMC task's time limit, 1000;
/// the pendulum's 200); without a task, the DMC one.
#[pyfunction]
#[pyo3(signature = (task=None))]
pub fn episode_steps(task: Option<&str>) -> usize {
    match task {
        Some("pendulum") => dac_core::envs::pendulum::EPISODE_STEPS,
        _ => dac_env::EPISODE_STEPS,
    }
}
