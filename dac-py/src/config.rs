//! Run configs from Python: a dict (nested like the TOML file) or the path
//! of a TOML file, resolved by dac-run's `RunConfig::resolve`, the code
//! behind `dac train --config`, so the same defaults, presets, checks and
//! messages apply.

use std::path::PathBuf;

use dac_run::RunConfig;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use toml::{Table, Value};

use crate::errors::value_error;

/// A Python value as TOML, or a `TypeError` naming its key.
fn to_toml(key: &str, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return obj.extract::<i64>().map(Value::Integer).map_err(|_| {
            PyValueError::new_err(format!(
                "config: `{key}` = {obj}: out of TOML's integer range"
            ))
        });
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        return table(key, d).map(Value::Table);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, item) in obj.try_iter()?.enumerate() {
            items.push(to_toml(&format!("{key}[{i}]"), &item?)?);
        }
        return Ok(Value::Array(items));
    }
    Err(PyTypeError::new_err(format!(
        "config: `{key}` = {obj}: allowed types are bool, int, float, str, list and dict"
    )))
}

fn table(prefix: &str, d: &Bound<'_, PyDict>) -> PyResult<Table> {
    let mut t = Table::new();
    for (k, v) in d.iter() {
        let k: String = k.extract().map_err(|_| {
            PyTypeError::new_err(format!("config: key {k} of `{prefix}` is not a str"))
        })?;
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        t.insert(k, to_toml(&path, &v)?);
    }
    Ok(t)
}

/// The TOML text of `config`: `None`, a dict, or a path (str or
/// `os.PathLike`) of a TOML file.
pub fn config_text(config: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
    let Some(c) = config else { return Ok(None) };
    if c.is_none() {
        return Ok(None);
    }
    if let Ok(d) = c.cast::<PyDict>() {
        let t = table("", d)?;
        return toml::to_string(&t)
            .map(Some)
            .map_err(|e| PyValueError::new_err(format!("config: {e}")));
    }
    if let Ok(path) = c.extract::<PathBuf>() {
        return std::fs::read_to_string(&path).map(Some).map_err(|e| {
            pyo3::exceptions::PyOSError::new_err(format!("config: reading {}: {e}", path.display()))
        });
    }
    Err(PyTypeError::new_err(
        "config: expected a dict, a path of a TOML file, or None",
    ))
}

/// Resolves `config` with `overrides` (`key.path`, TOML value), as
/// `dac train --config FILE --set key=value` does; a bad key or value is a
/// `ValueError` naming it and the allowed values.
pub fn resolve(
    config: Option<&Bound<'_, PyAny>>,
    overrides: Vec<(String, Value)>,
) -> PyResult<RunConfig> {
    let text = config_text(config)?;
    if let Some(t) = &text {
        let user: Table =
            toml::from_str(t).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
        for (key, value) in &overrides {
            if !key.contains('.')
                && let Some(given) = user.get(key)
                && given != value
            {
                return Err(PyValueError::new_err(format!(
                    "config: `{key}` = {given} disagrees with the argument {key}={value}; give it once"
                )));
            }
        }
    }
    RunConfig::resolve(text.as_deref(), &overrides).map_err(value_error)
}

/// A `key=value` override with a string value.
pub fn string(key: &str, value: &str) -> (String, Value) {
    (key.to_string(), Value::String(value.to_string()))
}

/// A `key=value` override with an integer value, or a `ValueError` naming
/// `key` where TOML cannot hold it.
pub fn integer(key: &str, value: u64) -> PyResult<(String, Value)> {
    let v = i64::try_from(value)
        .map_err(|_| PyValueError::new_err(format!("{key}: {value} is above {}", i64::MAX)))?;
    Ok((key.to_string(), Value::Integer(v)))
}

/// The overrides `dac_rs.Agent` resolves its config with, in this order
/// (the Rust side of the tests and the benchmark build the same agent from
/// them).
pub fn agent_overrides(
    algo: &str,
    backend: &str,
    threads: usize,
    seed: u64,
) -> PyResult<Vec<(String, Value)>> {
    Ok(vec![
        string("algo", algo),
        string("backend", backend),
        integer("threads", threads as u64)?,
        integer("trainer.seed", seed)?,
    ])
}

/// A JSON value (serde's view of a Rust struct) as a Python object.
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::IntoPyObjectExt;
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => b.into_bound_py_any(py)?,
        serde_json::Value::Number(n) => match (n.as_u64(), n.as_i64()) {
            (Some(u), _) => u.into_bound_py_any(py)?,
            (None, Some(i)) => i.into_bound_py_any(py)?,
            _ => n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?,
        },
        serde_json::Value::String(s) => s.into_bound_py_any(py)?,
        serde_json::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        serde_json::Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}
