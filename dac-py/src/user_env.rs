//! A Python user's environment as a dac-core [`Env`], so that
//! `dac_rs.train(..., env=...)`, `dac_rs.resume` and `dac_rs.sweep` run it
//! through dac-run's runner (run directory, logs, evaluations, checkpoints,
//! resume) like a built-in task.
//!
//! The environment is any object with Gymnasium's interface: `reset(seed=)`
//! returning `(obs, info)`, `step(action)` returning `(obs, reward,
//! terminated, truncated, info)`, and `gymnasium.spaces.Box` observation
//! and action spaces (finite action bounds). It comes from a factory
//! (`factory(seed)`) or a registered Gymnasium id (`gymnasium.make(id)`,
//! under the task name `gymnasium:ID`). The runner seeds every episode's
//! `reset`, so a run that resumes at an episode boundary continues exactly
//! where a deterministic environment would have been; an environment that
//! offers `get_state()`/`set_state(state)` (a picklable state) is also
//! checkpointed mid-episode.
//!
//! What the environment gets wrong is a Python exception raised from the
//! run call, naming the method and the value: spaces it cannot train on,
//! an observation of the wrong size or with a NaN, a non-finite reward,
//! and whatever `reset` or `step` raises (raised as it was).

use std::sync::{Arc, Mutex};

use dac_core::env::{ActionSpec, Env, EnvError, ObservationSpec, StepOutcome};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// The prefix of the task name of a registered Gymnasium id.
pub const GYMNASIUM_PREFIX: &str = "gymnasium:";

/// The first Python exception a run's environments, hooks or callback
/// raised; the run call raises it.
pub type Caught = Arc<Mutex<Option<PyErr>>>;

/// Keeps `err` (unless an earlier one is kept) and returns the
/// environment error that ends the run.
fn fail(caught: &Caught, err: PyErr) -> EnvError {
    EnvError::Other(keep(caught, err))
}

/// Keeps `err` in `caught` (unless an earlier one is kept); its message.
fn keep(caught: &Caught, err: PyErr) -> String {
    let text = err.to_string();
    caught.lock().expect("not poisoned").get_or_insert(err);
    text
}

/// A user's environment: where it comes from and the name runs know it by.
#[derive(Clone)]
pub struct UserEnv {
    /// The task name in the run's config.
    pub name: String,
    /// `factory(seed)`, or `gymnasium.make(id)`.
    source: Source,
}

#[derive(Clone)]
enum Source {
    Factory(Arc<Py<PyAny>>),
    Gymnasium(String),
}

impl UserEnv {
    /// The environment of a registered Gymnasium id, named `gymnasium:ID`.
    pub fn gymnasium(id: &str) -> Self {
        Self {
            name: format!("{GYMNASIUM_PREFIX}{id}"),
            source: Source::Gymnasium(id.to_string()),
        }
    }

    /// What `env=` gives: a Gymnasium id (a str), or a factory taking a
    /// seed, named `name` (the config's `task`) or after the factory
    /// (its `__name__`, `python-env` for a lambda).
    pub fn from_arg(env: &Bound<'_, PyAny>, name: Option<String>) -> PyResult<Self> {
        // A `gymnasium:ID` name is rebuilt from ID by resume: it must be
        // the environment given.
        let refuse = |n: &str, given: &str| {
            PyValueError::new_err(format!(
                "config: `task` = {n:?} names a Gymnasium id, but env= gives {given}; \
                 allowed: the same id, a name without {GYMNASIUM_PREFIX:?}, or no `task`"
            ))
        };
        if let Ok(id) = env.extract::<String>() {
            let mut e = Self::gymnasium(&id);
            if let Some(n) = name {
                if n.starts_with(GYMNASIUM_PREFIX) && n != e.name {
                    return Err(refuse(&n, &format!("{id:?}")));
                }
                e.name = n;
            }
            return Ok(e);
        }
        if let Some(n) = name.as_deref().filter(|n| n.starts_with(GYMNASIUM_PREFIX)) {
            return Err(refuse(n, "a factory"));
        }
        if !env.is_callable() {
            return Err(PyTypeError::new_err(format!(
                "env: expected a registered Gymnasium id (str) or a factory taking a seed \
                 (callable), got {}",
                env.get_type().name()?
            )));
        }
        let name = match name {
            Some(n) => n,
            None => env
                .getattr("__name__")
                .and_then(|n| n.extract::<String>())
                .ok()
                .filter(|n| {
                    !n.is_empty() && n.chars().all(|c| c.is_alphanumeric() || "_-.".contains(c))
                })
                .unwrap_or_else(|| "python-env".to_string()),
        };
        Ok(Self {
            name,
            source: Source::Factory(Arc::new(env.clone().unbind())),
        })
    }

    /// Builds one instance (seeded at each `reset` by the runner).
    fn build(&self, py: Python<'_>, seed: u64, caught: &Caught) -> anyhow::Result<PyEnv> {
        let obj = match &self.source {
            Source::Factory(f) => f.call1(py, (seed,)),
            Source::Gymnasium(id) => py
                .import("gymnasium")
                .and_then(|g| g.call_method1("make", (id.as_str(),)))
                .map(Bound::unbind),
        };
        let obj = obj.map_err(|e| {
            anyhow::anyhow!("building environment {:?}: {}", self.name, keep(caught, e))
        })?;
        PyEnv::new(obj.into_bound(py), Arc::clone(caught))
            .map_err(|e| anyhow::anyhow!("environment {:?}: {}", self.name, keep(caught, e)))
    }

    /// Provides this environment to dac-run's registry while the guard
    /// lives; its instances report exceptions into `caught`.
    pub fn provide(&self, caught: &Caught) -> PyResult<dac_run::registry::Provided> {
        let this = self.clone();
        let caught = Arc::clone(caught);
        dac_run::registry::provide_env(&self.name, move |seed| {
            Python::attach(|py| {
                this.build(py, seed, &caught)
                    .map(|e| Box::new(e) as Box<dyn Env + Send>)
            })
        })
        .map_err(|e| PyValueError::new_err(format!("env: {e:#}")))
    }
}

/// One instance of a user's environment.
struct PyEnv {
    env: Py<PyAny>,
    obs_dim: usize,
    action: ActionSpec,
    /// The action space's shape, which `step` receives.
    action_shape: Vec<usize>,
    caught: Caught,
}

/// A space's `shape`, refusing anything but a `gymnasium.spaces.Box`.
fn box_shape(space: &Bound<'_, PyAny>, which: &str) -> PyResult<Vec<usize>> {
    let gym_box = space.py().import("gymnasium.spaces")?.getattr("Box")?;
    if !space.is_instance(&gym_box)? {
        return Err(PyTypeError::new_err(format!(
            "{which} must be a gymnasium.spaces.Box, got {}{}",
            space.repr()?,
            if which == "observation_space" {
                " (flatten it, for example with gymnasium.wrappers.FlattenObservation)"
            } else {
                " (dac-rs trains continuous actions)"
            }
        )));
    }
    space.getattr("shape")?.extract()
}

/// `values` (array-like) flattened to float64, as a Vec.
fn flat_f64(values: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let np = values.py().import("numpy")?;
    let a = np
        .call_method1("asarray", (values, "float64"))?
        .call_method0("ravel")?;
    let a = a.cast::<PyArray1<f64>>()?;
    Ok(a.to_vec()?)
}

impl PyEnv {
    fn new(env: Bound<'_, PyAny>, caught: Caught) -> PyResult<Self> {
        let obs_shape = box_shape(&env.getattr("observation_space")?, "observation_space")?;
        let space = env.getattr("action_space")?;
        let action_shape = box_shape(&space, "action_space")?;
        let low = flat_f64(&space.getattr("low")?)?;
        let high = flat_f64(&space.getattr("high")?)?;
        if let Some(i) = (0..low.len())
            .find(|&i| !(low[i].is_finite() && high[i].is_finite() && low[i] < high[i]))
        {
            return Err(PyValueError::new_err(format!(
                "action_space: entry {i} has bounds [{}, {}]; allowed: finite bounds with low < high",
                low[i], high[i]
            )));
        }
        if low.is_empty() {
            return Err(PyValueError::new_err(
                "action_space: the Box has no entries; allowed: at least one action dimension",
            ));
        }
        Ok(Self {
            obs_dim: obs_shape.iter().product(),
            action: ActionSpec {
                low: low.iter().map(|&x| x as f32).collect(),
                high: high.iter().map(|&x| x as f32).collect(),
            },
            action_shape,
            env: env.unbind(),
            caught,
        })
    }

    /// Writes `value` (the observation `method` returned) into `obs`,
    /// refusing a wrong size and a non-finite entry.
    fn write_obs(&self, method: &str, value: &Bound<'_, PyAny>, obs: &mut [f32]) -> PyResult<()> {
        let np = value.py().import("numpy")?;
        let a = np
            .call_method1("asarray", (value, "float32"))
            .map_err(|e| {
                PyTypeError::new_err(format!(
                    "the environment's {method} returned an observation that is not numeric: {e}"
                ))
            })?;
        let shape: Vec<usize> = a.cast::<numpy::PyUntypedArray>()?.shape().to_vec();
        let a = a.call_method0("ravel")?;
        let a = a.cast::<PyArray1<f32>>()?.readonly();
        let values = a.as_slice()?;
        if values.len() != self.obs_dim {
            return Err(PyValueError::new_err(format!(
                "the environment's {method} returned an observation of shape {}; \
                 its observation_space holds {} values",
                crate::arrays::shape_text(&shape),
                self.obs_dim
            )));
        }
        if let Some(i) = values.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "the environment's {method} returned an observation with {} at entry {i}; \
                 allowed: finite values",
                values[i]
            )));
        }
        obs.copy_from_slice(values);
        Ok(())
    }

    fn try_step(&self, py: Python<'_>, action: &[f32], obs: &mut [f32]) -> PyResult<StepOutcome> {
        let a = PyArray1::from_slice(py, action).reshape(self.action_shape.clone())?;
        let out = self.env.bind(py).call_method1("step", (a,))?;
        let out = out.cast::<PyTuple>().map_err(|_| {
            PyTypeError::new_err(
                "the environment's step must return (obs, reward, terminated, truncated, info)",
            )
        })?;
        if out.len() != 5 {
            return Err(PyTypeError::new_err(format!(
                "the environment's step returned {} values; allowed: 5 (obs, reward, terminated, \
                 truncated, info), Gymnasium's API",
                out.len()
            )));
        }
        self.write_obs("step", &out.get_item(0)?, obs)?;
        let reward: f64 = out.get_item(1)?.extract().map_err(|e| {
            PyTypeError::new_err(format!(
                "the environment's step returned a reward that is not a number: {e}"
            ))
        })?;
        if !reward.is_finite() {
            return Err(PyValueError::new_err(format!(
                "the environment's step returned the reward {reward}; allowed: a finite number"
            )));
        }
        Ok(StepOutcome {
            reward,
            terminated: out.get_item(2)?.is_truthy()?,
            truncated: out.get_item(3)?.is_truthy()?,
        })
    }

    fn try_reset(&self, py: Python<'_>, seed: Option<u64>, obs: &mut [f32]) -> PyResult<()> {
        let kwargs = pyo3::types::PyDict::new(py);
        kwargs.set_item("seed", seed)?;
        let out = self.env.bind(py).call_method("reset", (), Some(&kwargs))?;
        let first = match out.cast::<PyTuple>() {
            Ok(t) if t.len() == 2 => t.get_item(0)?,
            _ => {
                return Err(PyTypeError::new_err(
                    "the environment's reset must return (obs, info), Gymnasium's API",
                ));
            }
        };
        self.write_obs("reset", &first, obs)
    }
}

/// The snapshot keys of a Python environment's pickled state: its byte
/// count, and the bytes packed eight to a u64 (little-endian).
const STATE_LEN: &str = "python_state_len";
const STATE_BYTES: &str = "python_state";

impl PyEnv {
    /// `pickle.dumps(env.get_state())`, where the environment has
    /// `get_state`; `Ok(None)` where it has not.
    fn try_snapshot(&self, py: Python<'_>) -> PyResult<Option<Vec<u8>>> {
        let env = self.env.bind(py);
        if !env.hasattr("get_state")? || !env.hasattr("set_state")? {
            return Ok(None);
        }
        let state = env.call_method0("get_state")?;
        let bytes = py.import("pickle")?.call_method1("dumps", (state,))?;
        Ok(Some(bytes.extract()?))
    }

    fn try_restore(&self, py: Python<'_>, bytes: &[u8]) -> PyResult<()> {
        let state = py
            .import("pickle")?
            .call_method1("loads", (pyo3::types::PyBytes::new(py, bytes),))?;
        self.env.bind(py).call_method1("set_state", (state,))?;
        Ok(())
    }
}

impl Env for PyEnv {
    /// The environment's own state where it offers one (`get_state()`
    /// returning a picklable value, and `set_state(state)`), so that a
    /// checkpoint may fall mid-episode; `None` otherwise (a failing
    /// `get_state` too: the checkpoint then waits for the episode's end).
    fn snapshot(&self) -> Option<dac_core::env::EnvSnapshot> {
        let bytes = Python::attach(|py| self.try_snapshot(py)).ok()??;
        let mut snap = dac_core::env::EnvSnapshot::default();
        snap.u64s.insert(STATE_LEN.into(), vec![bytes.len() as u64]);
        let words = bytes
            .chunks(8)
            .map(|c| {
                let mut w = [0u8; 8];
                w[..c.len()].copy_from_slice(c);
                u64::from_le_bytes(w)
            })
            .collect();
        snap.u64s.insert(STATE_BYTES.into(), words);
        Some(snap)
    }

    fn restore(&mut self, snapshot: &dac_core::env::EnvSnapshot) -> Result<(), EnvError> {
        let len = snapshot.u64(STATE_LEN)? as usize;
        let words = snapshot
            .u64s
            .get(STATE_BYTES)
            .ok_or_else(|| EnvError::Other(format!("env snapshot: no `{STATE_BYTES}`")))?;
        let mut bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        if bytes.len() < len {
            return Err(EnvError::Other(format!(
                "env snapshot: `{STATE_BYTES}` holds {} bytes, its length says {len}",
                bytes.len()
            )));
        }
        bytes.truncate(len);
        Python::attach(|py| self.try_restore(py, &bytes)).map_err(|e| fail(&self.caught, e))
    }

    fn observation_spec(&self) -> ObservationSpec {
        ObservationSpec { dim: self.obs_dim }
    }

    fn action_spec(&self) -> ActionSpec {
        self.action.clone()
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        Python::attach(|py| self.try_reset(py, seed, obs)).map_err(|e| fail(&self.caught, e))
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        Python::attach(|py| self.try_step(py, action, obs)).map_err(|e| fail(&self.caught, e))
    }
}

impl Drop for PyEnv {
    fn drop(&mut self) {
        // Gymnasium environments hold resources (renderers, simulators).
        Python::attach(|py| {
            let _ = self.env.bind(py).call_method0("close");
        });
    }
}

/// The task recorded with a saved agent (`path` an agent file or a run
/// directory), if it can be read.
fn saved_task(path: &std::path::Path) -> Option<String> {
    use dac_run::run::run_dir::{RunDir, task_in};
    if path.is_file() {
        task_in(&dac_run::run::checkpoint::load_agent(path).ok()?.1.config?)
    } else {
        RunDir::new(path).task()
    }
}

/// While the guard lives, the user's environment a saved agent was trained
/// on (a name the registry does not know) resolves to a stand-in that
/// refuses to be built: loading an agent needs its config, not its
/// environment. `None` where nothing needs standing in.
pub fn stand_in_for_saved(path: &std::path::Path) -> Option<dac_run::registry::Provided> {
    let task = saved_task(path)?;
    let registry = dac_run::registry::current();
    if registry.check_task(&task).is_ok() || task.contains('@') {
        return None;
    }
    let name = task.clone();
    dac_run::registry::provide_env(&task, move |_| {
        anyhow::bail!(
            "the environment {name:?} of this agent's run is not given; \
             allowed: dac_rs.train/resume with env="
        )
    })
    .ok()
}
