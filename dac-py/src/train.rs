//! `dac_rs.train`, `dac_rs.resume` and `dac_rs.sweep`: dac-run's training
//! sessions (run directory, lock, logs, checkpoints, evaluations, final
//! agent), run with the GIL released, on a built-in task or on the user's
//! own environment (`env=`, [`crate::user_env`]). Python sees each
//! evaluation through a callback, and a Ctrl-C (seen by the interpreter
//! between agent steps) writes the checkpoint and raises
//! `KeyboardInterrupt`; `dac resume` or `dac_rs.resume` then continues the
//! run bit for bit.

use std::path::PathBuf;
use std::sync::Arc;

use dac_run::Console;
use dac_run::run::training::{EvalHook, Hooks, StopHook};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyUserWarning, PyValueError};
use pyo3::prelude::*;

use crate::config::{config_text, json_to_py, resolve};
use crate::errors::{guard, message};
use crate::user_env::{Caught, GYMNASIUM_PREFIX, UserEnv};

/// The hooks of a run driven from Python: `callback(record)` after each
/// evaluation, and the interpreter's pending signals (Ctrl-C) between
/// agent steps.
fn hooks(callback: Option<Py<PyAny>>, caught: &Caught) -> Hooks {
    let on_eval = callback.map(|cb| {
        let caught = Arc::clone(caught);
        Box::new(move |record: &dac_core::EvalRecord| {
            Python::attach(|py| {
                let value = serde_json::to_value(record)?;
                let r = json_to_py(py, &value).and_then(|d| cb.call1(py, (d,)));
                match r {
                    Ok(_) => Ok(()),
                    Err(e) => {
                        let text = e.to_string();
                        caught.lock().expect("not poisoned").get_or_insert(e);
                        Err(anyhow::anyhow!("the callback raised {text}"))
                    }
                }
            })
        }) as EvalHook
    });
    let caught = Arc::clone(caught);
    let stop = Box::new(move || {
        Python::attach(|py| match py.check_signals() {
            Ok(()) => false,
            Err(e) => {
                caught.lock().expect("not poisoned").get_or_insert(e);
                true
            }
        })
    }) as StopHook;
    Hooks {
        on_eval,
        stop: Some(stop),
    }
}

/// The summary as a dict, or the exception that ended the run.
fn finish(
    py: Python<'_>,
    result: anyhow::Result<dac_run::Summary>,
    caught: &Caught,
) -> PyResult<Py<PyAny>> {
    match result {
        Ok(summary) => {
            let value = serde_json::to_value(&summary)
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            Ok(json_to_py(py, &value)?.unbind())
        }
        Err(e) => {
            let stopped = dac_run::run::stop::is_interrupted(&e);
            if let Some(err) = caught.lock().expect("not poisoned").take() {
                // Ctrl-C: say where the checkpoint stands (Python's own
                // KeyboardInterrupt carries no message).
                if stopped && err.is_instance_of::<PyKeyboardInterrupt>(py) {
                    return Err(PyKeyboardInterrupt::new_err(message(&e)));
                }
                return Err(err);
            }
            if stopped {
                return Err(PyKeyboardInterrupt::new_err(message(&e)));
            }
            Err(PyRuntimeError::new_err(message(&e)))
        }
    }
}

fn console(progress: bool) -> Console {
    if progress {
        Console::Interactive
    } else {
        Console::Quiet
    }
}

/// The user's environment a run trains on, if any: `env` (a Gymnasium id
/// or a factory), named by `task` when given; or, without `env`, a `task`
/// of the form `gymnasium:ID`. A `task` naming a built-in task beside
/// `env` is refused: the run would not train what it says.
fn user_env(task: Option<String>, env: Option<&Bound<'_, PyAny>>) -> PyResult<Option<UserEnv>> {
    let builtin = |t: &str| {
        dac_run::registry::current().check_task(t).is_ok()
            && dac_run::registry::current().user_env(t).is_none()
    };
    match (env, task) {
        (Some(_), Some(t)) if builtin(&t) => Err(PyValueError::new_err(format!(
            "config: `task` = {t:?} is a built-in task, but env= gives an environment; \
             allowed: a name of its own for the environment, or no `task`"
        ))),
        (Some(env), task) => UserEnv::from_arg(env, task).map(Some),
        (None, Some(t)) => Ok(t.strip_prefix(GYMNASIUM_PREFIX).map(UserEnv::gymnasium)),
        (None, None) => Ok(None),
    }
}

/// The `task` a config gives (`None` where it gives none).
fn config_task(config: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
    let Some(text) = config_text(config)? else {
        return Ok(None);
    };
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    Ok(table
        .get("task")
        .and_then(|t| t.as_str())
        .map(str::to_string))
}

/// `config` resolved, with the user's environment (if any) provided to the
/// registry for as long as the returned guard lives.
fn resolve_with_env(
    config: Option<&Bound<'_, PyAny>>,
    env: Option<&Bound<'_, PyAny>>,
    caught: &Caught,
) -> PyResult<(dac_run::RunConfig, Option<dac_run::registry::Provided>)> {
    let user = user_env(config_task(config)?, env)?;
    let provided = user.as_ref().map(|u| u.provide(caught)).transpose()?;
    let overrides = user
        .iter()
        .map(|u| crate::config::string("task", &u.name))
        .collect();
    Ok((resolve(config, overrides)?, provided))
}

/// Trains a fresh run into `run_dir` (which must not hold one), as `dac
/// train --config CONFIG --run-dir RUN_DIR` does; `config` a dict or a
/// TOML path; `env` the user's environment (a Gymnasium id or a factory
/// taking a seed). Returns the run's `summary.json` as a dict.
#[pyfunction]
#[pyo3(signature = (config, run_dir, callback=None, progress=true, env=None))]
pub fn train(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    run_dir: PathBuf,
    callback: Option<Py<PyAny>>,
    progress: bool,
    env: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    guard(|| {
        let caught = Caught::default();
        let (config, _provided) = resolve_with_env(config, env, &caught)?;
        warn_unreached(py, &config)?;
        let hooks = hooks(callback, &caught);
        let result = py.detach(|| {
            dac_run::run::training::train_with(&run_dir, config, console(progress), hooks)
        });
        finish(py, result, &caught)
    })
}

/// A `UserWarning` for each setting the run never acts on
/// (`RunConfig::unreached`), as `dac train` prints them.
fn warn_unreached(py: Python<'_>, config: &dac_run::RunConfig) -> PyResult<()> {
    let category = py.get_type::<PyUserWarning>();
    for w in config.unreached() {
        let text = std::ffi::CString::new(w).expect("no NUL in a warning");
        PyErr::warn(py, &category, &text, 1)?;
    }
    Ok(())
}

/// Continues the run in `run_dir` from its checkpoint, as `dac resume`
/// does (`steps` extends it); `env` gives again the user's environment the
/// run trained on (not needed for built-in tasks and Gymnasium ids).
#[pyfunction]
#[pyo3(signature = (run_dir, callback=None, steps=None, progress=true, env=None))]
pub fn resume(
    py: Python<'_>,
    run_dir: PathBuf,
    callback: Option<Py<PyAny>>,
    steps: Option<u64>,
    progress: bool,
    env: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    guard(|| {
        let caught = Caught::default();
        // Read as text: the registry does not know it before it is given.
        let task = dac_run::run::run_dir::RunDir::new(&run_dir).task();
        let _provided = match user_env(task.clone(), env)? {
            Some(u) => Some(u.provide(&caught)?),
            None => {
                if let Some(t) =
                    task.filter(|t| dac_run::registry::current().check_task(t).is_err())
                {
                    return Err(PyValueError::new_err(format!(
                        "{} trains the environment {t:?}, which is not a built-in task; \
                         pass its factory again: dac_rs.resume(run_dir, env=...)",
                        run_dir.display()
                    )));
                }
                None
            }
        };
        let hooks = hooks(callback, &caught);
        let result = py.detach(|| {
            dac_run::run::resume::resume_with(&run_dir, None, steps, console(progress), hooks)
        });
        finish(py, result, &caught)
    })
}

/// A sweep over `seeds` of one config, as `dac sweep` runs one arm on one
/// task: cell `s` is the run of `config` with `trainer.seed = s` in
/// `out/<label>/<task>/seed<s>` (complete cells are skipped, interrupted
/// ones resumed), on `workers` threads. Returns one dict per seed:
/// `{"seed", "dir", "status", "summary", "error"}`, `status` one of
/// `done`, `skipped`, `failed`, `interrupted`, `busy`.
#[pyfunction]
#[pyo3(signature = (config, out, seeds, env=None, workers=1, progress=true))]
pub fn sweep(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    out: PathBuf,
    seeds: Vec<u64>,
    env: Option<&Bound<'_, PyAny>>,
    workers: usize,
    progress: bool,
) -> PyResult<Py<PyAny>> {
    guard(|| {
        if seeds.is_empty() {
            return Err(PyValueError::new_err(
                "seeds: empty; allowed: a list of one or more seeds",
            ));
        }
        let caught = Caught::default();
        let (resolved, _provided) = resolve_with_env(config, env, &caught)?;
        warn_unreached(py, &resolved)?;
        let grid = dac_run::sweep::Sweep {
            arms: vec![dac_run::sweep::Arm {
                algo: resolved.algo,
                preset: resolved.preset.clone(),
            }],
            tasks: vec![resolved.task.clone()],
            seeds: seeds.clone(),
            base: config_text(config)?,
            overrides: Vec::new(),
            out,
        };
        let cells = grid.cells().map_err(crate::errors::value_error)?;
        let outcomes = py
            .detach(|| dac_run::sweep::run(&cells, workers, !progress))
            .map_err(crate::errors::value_error)?;
        let list = pyo3::types::PyList::empty(py);
        for ((cell, seed), outcome) in cells.iter().zip(&seeds).zip(outcomes) {
            use dac_run::sweep::Outcome;
            let d = pyo3::types::PyDict::new(py);
            d.set_item("seed", seed)?;
            d.set_item("dir", &cell.dir)?;
            let (status, summary, error) = match outcome {
                Outcome::Done(s) => ("done", Some(s), None),
                Outcome::Skipped => ("skipped", None, None),
                Outcome::Failed(e) => ("failed", None, Some(e)),
                Outcome::Interrupted => ("interrupted", None, None),
                Outcome::RunningElsewhere => ("busy", None, None),
            };
            d.set_item("status", status)?;
            let summary = match summary {
                Some(s) => {
                    let value = serde_json::to_value(&s)
                        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
                    Some(json_to_py(py, &value)?)
                }
                None => None,
            };
            d.set_item("summary", summary)?;
            d.set_item("error", error)?;
            list.append(d)?;
        }
        Ok(list.into_any().unbind())
    })
}
