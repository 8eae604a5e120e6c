//! Rust errors as Python exceptions, with the Rust message: `ValueError`
//! for bad configs and arguments, `KeyError` for an unknown task,
//! `RuntimeError` for MuJoCo, model files and a diverged simulation,
//! `KeyboardInterrupt` for a run stopped by Ctrl-C; and a panic caught at
//! the boundary, raised as `RuntimeError`, never an abort.

use std::panic::{AssertUnwindSafe, catch_unwind};

use dac_core::env::EnvError;
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// The full message of an error and its causes (`a: b: c`), as `dac`
/// prints it.
pub fn message(e: &anyhow::Error) -> String {
    format!("{e:#}")
}

/// A config or argument error.
pub fn value_error(e: anyhow::Error) -> PyErr {
    PyValueError::new_err(message(&e))
}

/// A failure of the run machinery, MuJoCo or the model files.
pub fn runtime_error(e: anyhow::Error) -> PyErr {
    PyRuntimeError::new_err(message(&e))
}

/// An environment error: a bad action is the caller's (`ValueError`), the
/// rest (divergence, MuJoCo, a step without reset) `RuntimeError`.
pub fn env_error(e: EnvError) -> PyErr {
    match e {
        EnvError::InvalidAction(_) => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// An unknown task: `KeyError` with the registry's list of tasks.
pub fn unknown_task(why: String) -> PyErr {
    PyKeyError::new_err(why)
}

/// Runs `f`, turning a panic into `RuntimeError` (PyO3 would raise its
/// `PanicException`, which derives from `BaseException` and escapes
/// `except Exception`).
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(PyRuntimeError::new_err(format!(
                "internal error in dac-rs (a Rust panic, caught): {what}"
            )))
        }
    }
}

/// Panics inside [`guard`]: the test of the boundary (tests/python; the
/// `test-hooks` feature).
#[cfg(feature = "test-hooks")]
#[pyfunction]
#[pyo3(name = "_raise_panic")]
pub fn raise_panic() -> PyResult<()> {
    guard(|| panic!("a panic raised on purpose by dac_rs._core._raise_panic"))
}
