//! `dac_rs.ReplayBuffer`: dac-core's replay buffer (the ring the Rust
//! trainer stores into and samples from) for a Python training loop,
//! numpy in and out. `sample` returns the dict `Agent.update` takes.

use dac_core::replay::{Batch, ReplayBuffer as Ring};
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::errors::guard;

/// A replay buffer of `capacity` transitions, sampled uniformly with
/// replacement from a generator seeded by `seed`.
#[pyclass(module = "dac_rs._core")]
pub struct ReplayBuffer {
    ring: Ring,
    rng: Xoshiro256PlusPlus,
}

/// `obj` as rows of `width` float32 values (a `(width,)` row or an
/// `(n, width)` array of any real dtype, cast), refusing other shapes and
/// non-finite entries by name.
fn rows(name: &str, obj: &Bound<'_, PyAny>, width: usize) -> PyResult<(usize, Vec<f32>)> {
    let np = obj.py().import("numpy")?;
    let a = np
        .call_method1("asarray", (obj, "float32"))
        .map_err(|e| PyTypeError::new_err(format!("{name}: expected a numeric array: {e}")))?;
    let shape = a.cast::<numpy::PyUntypedArray>()?.shape().to_vec();
    let n = match shape.as_slice() {
        [w] if *w == width => 1,
        [n, w] if *w == width => *n,
        [] if width == 1 => 1,
        [n] if width == 1 => *n,
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape ({width},) or (n, {width}), got {}",
                crate::arrays::shape_text(&shape)
            )));
        }
    };
    let flat = a.call_method0("ravel")?;
    let values = flat.cast::<PyArray1<f32>>()?.to_vec()?;
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: entry {i} is {}; allowed: finite numbers",
            values[i]
        )));
    }
    Ok((n, values))
}

#[pymethods]
impl ReplayBuffer {
    #[new]
    #[pyo3(signature = (obs_dim, action_dim, capacity, seed=0))]
    fn new(obs_dim: usize, action_dim: usize, capacity: usize, seed: u64) -> PyResult<Self> {
        if capacity == 0 || obs_dim == 0 || action_dim == 0 {
            return Err(PyValueError::new_err(format!(
                "ReplayBuffer(obs_dim={obs_dim}, action_dim={action_dim}, capacity={capacity}): \
                 allowed: each at least 1"
            )));
        }
        Ok(Self {
            ring: Ring::new(capacity, obs_dim, action_dim),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        })
    }

    /// Stores one transition, or `n` (rows of `(n, dim)` arrays, as a
    /// vector environment gives them): the observation, the agent's action
    /// in `[-1, 1]`, the reward, the next observation and `terminated`
    /// (a true terminal state; a time-limit end is not one). Float64 is
    /// cast; a NaN or infinite entry stores nothing and raises
    /// `ValueError`.
    fn add(
        &mut self,
        obs: &Bound<'_, PyAny>,
        action: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        next_obs: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        guard(|| {
            let (o, a) = (self.obs_dim(), self.action_dim());
            let (n, obs) = rows("obs", obs, o)?;
            let parts = [
                ("action", rows("action", action, a)?),
                ("reward", rows("reward", reward, 1)?),
                ("next_obs", rows("next_obs", next_obs, o)?),
            ];
            let done: Vec<bool> = terminated
                .py()
                .import("numpy")?
                .call_method1("asarray", (terminated, "bool"))
                .and_then(|t| t.call_method0("ravel"))
                .and_then(|t| t.call_method0("tolist"))
                .and_then(|t| t.extract())
                .map_err(|_| {
                    PyTypeError::new_err("terminated: expected a bool or an array of bools")
                })?;
            for (name, (m, _)) in &parts {
                if *m != n {
                    return Err(PyValueError::new_err(format!(
                        "{name}: {m} rows, but obs has {n}; allowed: one row per transition"
                    )));
                }
            }
            if done.len() != n {
                return Err(PyValueError::new_err(format!(
                    "terminated: {} values, but obs has {n} rows",
                    done.len()
                )));
            }
            let [(_, (_, action)), (_, (_, reward)), (_, (_, next_obs))] = parts;
            for i in 0..n {
                self.ring.push(
                    &obs[i * o..(i + 1) * o],
                    &action[i * a..(i + 1) * a],
                    reward[i],
                    done[i],
                    &next_obs[i * o..(i + 1) * o],
                );
            }
            Ok(())
        })
    }

    /// `batch_size` transitions drawn uniformly with replacement, as the
    /// dict `Agent.update` takes: `obs`, `action`, `reward`, `next_obs`,
    /// `mask` (0 where the next state is terminal), float32.
    fn sample<'py>(&mut self, py: Python<'py>, batch_size: usize) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            if self.ring.is_empty() {
                return Err(PyValueError::new_err(
                    "sample: the buffer is empty; add transitions first",
                ));
            }
            if batch_size == 0 {
                return Err(PyValueError::new_err(
                    "sample: batch_size 0; allowed: at least 1",
                ));
            }
            let (o, a) = (self.obs_dim(), self.action_dim());
            let mut b = Batch::new(batch_size, o, a);
            self.ring.sample(&mut self.rng, &mut b);
            let d = PyDict::new(py);
            let matrix = |v: Vec<f32>, w: usize| PyArray1::from_vec(py, v).reshape([batch_size, w]);
            d.set_item("obs", matrix(b.obs, o)?)?;
            d.set_item("action", matrix(b.action, a)?)?;
            d.set_item("reward", PyArray1::from_vec(py, b.reward))?;
            d.set_item("next_obs", matrix(b.next_obs, o)?)?;
            d.set_item("mask", PyArray1::from_vec(py, b.mask))?;
            Ok(d)
        })
    }

    fn __len__(&self) -> usize {
        self.ring.len()
    }

    /// The most transitions it keeps (then the oldest is overwritten).
    #[getter]
    fn capacity(&self) -> usize {
        self.ring.capacity()
    }

    /// Observation size.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.ring.columns()[0].2
    }

    /// Action size.
    #[getter]
    fn action_dim(&self) -> usize {
        self.ring.columns()[1].2
    }

    fn __repr__(&self) -> String {
        format!(
            "ReplayBuffer(obs_dim={}, action_dim={}, capacity={}, len={})",
            self.obs_dim(),
            self.action_dim(),
            self.capacity(),
            self.ring.len()
        )
    }
}
