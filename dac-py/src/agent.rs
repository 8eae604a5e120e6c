//! Every algorithm and preset of the CLI as a Python object on numpy
//! arrays: the agent is built by dac-run's `build::make_agent` from a
//! config resolved as `dac train` resolves it, so the same seed and batch
//! give the same update, bit for bit, as in Rust; it saves and loads the
//! CLI's agent file (`agent.safetensors`).

use std::path::PathBuf;

use dac_core::replay::Batch;
use dac_core::{Agent as _, Metric, UpdateMetrics};
use dac_run::RunConfig;
use dac_run::run::checkpoint::{self, RunInfo};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::f32_array;
use crate::config::{agent_overrides, resolve, string};
use crate::errors::{guard, runtime_error, value_error};

/// An agent of any registered algorithm.
#[pyclass(module = "dac_rs._core", unsendable)]
pub struct Agent {
    agent: Box<dyn dac_core::Agent>,
    config: RunConfig,
    batch: Batch,
    updates: u64,
}

/// The algorithms of the registry, with one line each.
#[pyfunction]
pub fn algorithms() -> Vec<(&'static str, &'static str)> {
    dac_run::Algo::all()
        .iter()
        .map(|a| (a.name(), a.about()))
        .collect()
}

/// The presets of the registry: `[(name, algorithm, paper), ...]`.
#[pyfunction]
pub fn presets() -> Vec<(&'static str, &'static str, &'static str)> {
    dac_run::registry::current()
        .presets()
        .map(|(a, p)| (p.name, a.name(), p.paper))
        .collect()
}

/// One gradient step's metrics as a dict: exactly the quantities the
/// algorithm measured (`UpdateMetrics::visit`, the keys of metrics.jsonl);
/// NaN stays NaN.
fn metrics_dict<'py>(py: Python<'py>, m: &UpdateMetrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mut result = Ok(());
    m.visit(|name, value| {
        if result.is_ok() {
            result = match value {
                Metric::Scalar(x) => d.set_item(name, x),
                Metric::PerDim(xs) => PyList::new(py, xs).and_then(|l| d.set_item(name, l)),
            };
        }
    });
    result.map(|()| d)
}

impl Agent {
    fn build(config: RunConfig, obs_dim: usize, action_dim: usize) -> PyResult<Self> {
        if obs_dim == 0 || action_dim == 0 {
            return Err(PyValueError::new_err(format!(
                "obs_dim and action_dim: must be at least 1, got {obs_dim} and {action_dim}"
            )));
        }
        let agent =
            dac_run::build::make_agent(&config, obs_dim, action_dim).map_err(value_error)?;
        let batch = Batch::new(agent.batch_size(), obs_dim, action_dim);
        Ok(Agent {
            agent,
            config,
            batch,
            updates: 0,
        })
    }

    /// `explore` or `act` on one observation `(obs_dim,)` or a batch
    /// `(n, obs_dim)`, float32.
    fn policy<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        explore: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (o, a) = (self.agent.obs_dim(), self.agent.action_dim());
        let view = f32_array("obs", obs, &[&[o], &[0, o]])?;
        let rows = view.as_slice()?;
        let n = rows.len() / o;
        let mut out = vec![0.0f32; n * a];
        for (x, y) in rows.chunks(o).zip(out.chunks_mut(a)) {
            if explore {
                self.agent.explore(x, y);
            } else {
                self.agent.act(x, y);
            }
        }
        if view.ndim() == 1 {
            Ok(PyArray1::from_vec(py, out).into_any())
        } else {
            Ok(PyArray1::from_vec(py, out).reshape([n, a])?.into_any())
        }
    }
}

#[pymethods]
impl Agent {
    /// A new agent of algorithm `algo` for observations of `obs_dim` and
    /// actions of `action_dim` (in [-1, 1]). `config`: a dict nested like a
    /// run config file (`{"dac": {"init_optimism": 1.0}, "trainer":
    /// {"batch_size": 128}}`) or the path of one; `preset`: a preset name
    /// of `dac_rs.presets()`; `seed` seeds its parameters and noise.
    #[new]
    #[pyo3(signature = (algo, obs_dim, action_dim, config=None, seed=0, backend="faer", threads=1, preset=None, task=None))]
    // One Rust parameter per Python keyword argument: pyo3 maps them one to one.
    #[allow(clippy::too_many_arguments)]
    fn new(
        algo: &str,
        obs_dim: usize,
        action_dim: usize,
        config: Option<&Bound<'_, PyAny>>,
        seed: u64,
        backend: &str,
        threads: usize,
        preset: Option<&str>,
        task: Option<&str>,
    ) -> PyResult<Self> {
        guard(|| {
            let mut overrides = agent_overrides(algo, backend, threads, seed)?;
            if let Some(p) = preset {
                overrides.push(string("preset", p));
            }
            if let Some(t) = task {
                overrides.push(string("task", t));
            }
            let config = resolve(config, overrides)?;
            Agent::build(config, obs_dim, action_dim)
        })
    }

    /// Loads an agent file (`agent.safetensors` of a run, a checkpoint,
    /// or one `save` wrote) or a run directory's agent, with the config
    /// recorded in it (also of a run on the user's own environment, which
    /// it does not need); `backend` and `threads` may differ from the run's.
    #[staticmethod]
    #[pyo3(signature = (path, backend=None, threads=None))]
    fn load(path: PathBuf, backend: Option<&str>, threads: Option<usize>) -> PyResult<Self> {
        guard(|| {
            // A run on the user's own environment loads without it.
            let _stand_in = crate::user_env::stand_in_for_saved(&path);
            let (mut config, state, file) =
                dac_run::run::evaluate::saved_agent(&path, None).map_err(runtime_error)?;
            let (_, info) = checkpoint::load_agent(&file).map_err(runtime_error)?;
            if let Some(b) = backend {
                config.backend =
                    dac_run::backend::BackendKind::parse(b).map_err(PyValueError::new_err)?;
            }
            if let Some(t) = threads {
                config.threads = dac_run::config::Threads::Count(t);
                config.check().map_err(|e| value_error(e.into()))?;
            }
            let mut agent = Agent::build(config, info.obs_dim, info.action_dim)?;
            dac_run::run::evaluate::import_agent(
                &mut *agent.agent,
                &state,
                &file,
                &agent.config.task,
            )
            .map_err(runtime_error)?;
            agent.updates = info.updates;
            Ok(agent)
        })
    }

    /// Writes the agent (parameters, optimiser states, adjusters, RNG
    /// states) atomically to `path` in the CLI's agent format: `dac eval
    /// PATH` evaluates it and `Agent.load` restores it exactly.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        guard(|| {
            let info = RunInfo {
                task: self.config.task.clone(),
                algo: self.config.algo.name().to_string(),
                backend: self.config.backend.name().to_string(),
                obs_dim: self.agent.obs_dim(),
                action_dim: self.agent.action_dim(),
                metrics_bytes: 0,
                eval_bytes: 0,
                episodes_bytes: 0,
                updates: self.updates,
                train_seconds: 0.0,
                config: Some(self.config.to_toml()),
            };
            checkpoint::save_agent(&path, &self.agent.export_state(), &info).map_err(runtime_error)
        })
    }

    /// An exploration action (the optimistic actor for DAC) for one
    /// observation or a batch of them.
    fn explore<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        guard(|| self.policy(py, obs, true))
    }

    /// The evaluation action (deterministic, conservative policy).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        guard(|| self.policy(py, obs, false))
    }

    /// One gradient step on `batch`, a dict of float32 arrays named as the
    /// Rust `Batch` fields: `obs` and `next_obs` `(batch_size, obs_dim)`,
    /// `action` `(batch_size, action_dim)` in [-1, 1], `reward` and `mask`
    /// `(batch_size,)` (mask 0 where the next state is terminal), every
    /// entry finite (a NaN or infinity is a `ValueError` naming the array
    /// and the entry, and the agent is left as it was). Returns the step's
    /// metrics.
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        batch: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let batch = batch
                .cast::<PyDict>()
                .map_err(|_| PyTypeError::new_err("batch: expected a dict of numpy arrays"))?;
            let (n, o, a) = (
                self.batch.size,
                self.agent.obs_dim(),
                self.agent.action_dim(),
            );
            let fields: [(&str, &[usize]); 5] = [
                ("obs", &[n, o]),
                ("action", &[n, a]),
                ("reward", &[n]),
                ("next_obs", &[n, o]),
                ("mask", &[n]),
            ];
            for key in batch.keys() {
                let key: String = key.extract()?;
                if !fields.iter().any(|(f, _)| *f == key) {
                    return Err(PyKeyError::new_err(format!(
                        "batch: unknown key {key:?}; allowed: obs, action, reward, next_obs, mask"
                    )));
                }
            }
            for (name, shape) in fields {
                let item = batch
                    .get_item(name)?
                    .ok_or_else(|| PyKeyError::new_err(format!("batch: missing {name:?}")))?;
                let view = f32_array(&format!("batch[{name:?}]"), &item, &[shape])?;
                let src = view.as_slice()?;
                // As `step` refuses a NaN action: one bad entry would spread
                // through every parameter it reaches.
                if let Some(i) = src.iter().position(|x| !x.is_finite()) {
                    return Err(PyValueError::new_err(format!(
                        "batch[{name:?}]: entry {i} is {}; allowed: finite numbers",
                        src[i]
                    )));
                }
                let dst = match name {
                    "obs" => &mut self.batch.obs,
                    "action" => &mut self.batch.action,
                    "reward" => &mut self.batch.reward,
                    "next_obs" => &mut self.batch.next_obs,
                    _ => &mut self.batch.mask,
                };
                dst.copy_from_slice(src);
            }
            let metrics = self.agent.update(&self.batch).clone();
            self.updates += 1;
            metrics_dict(py, &metrics)
        })
    }

    /// Tells the agent one more environment step was taken (`step`: agent
    /// steps so far, after storing the transition, before its updates):
    /// runs per-step schedules such as DAC's copy, as the trainer does.
    fn on_agent_step(&mut self, step: u64) {
        self.agent.on_agent_step(step);
    }

    /// Tells the agent a training episode ended with `episode_return`
    /// (ND-TOP's bandit learns from it).
    fn on_episode_end(&mut self, episode_return: f64) {
        self.agent.on_episode_end(episode_return);
    }

    /// The algorithm's name.
    #[getter]
    fn algo(&self) -> &'static str {
        self.agent.name()
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.agent.obs_dim()
    }

    /// Action width.
    #[getter]
    fn action_dim(&self) -> usize {
        self.agent.action_dim()
    }

    /// Rows of the batch `update` takes (`trainer.batch_size`).
    #[getter]
    fn batch_size(&self) -> usize {
        self.batch.size
    }

    /// Gradient steps taken (counting those before a save).
    #[getter]
    fn updates(&self) -> u64 {
        self.updates
    }

    /// The resolved run config as TOML text (what `config.toml` of a run
    /// holds).
    #[getter]
    fn config(&self) -> String {
        self.config.to_toml()
    }

    fn __repr__(&self) -> String {
        format!(
            "Agent(algo={:?}, obs_dim={}, action_dim={}, backend={:?}, updates={})",
            self.agent.name(),
            self.agent.obs_dim(),
            self.agent.action_dim(),
            self.config.backend.name(),
            self.updates
        )
    }
}
