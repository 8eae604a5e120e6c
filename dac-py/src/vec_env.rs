//! N environments stepped together in Rust threads with the GIL released,
//! writing into arrays allocated once (the native half of
//! `dac_rs.DmcVectorEnv`). Environment `i` is the task built with seed
//! `seed + i`, as `dac_rs.make(task, seed + i)` builds it; each is stepped
//! by one thread at a time and depends on nothing else, so the results do
//! not depend on the thread count.
//!
//! Handing a step to the thread pool and waiting for it costs tens of
//! microseconds, more than a whole step of a cheap task. With automatic
//! threads the first 2 x [`PROBE_STEPS`] steps alternate between the
//! calling thread and the pool, timed, and the faster way steps from then
//! on, timed again every [`REPROBE_EVERY`] steps: a vector env is never
//! slower than stepping its environments one after another, and on an
//! expensive task it uses the cores.

use dac_core::env::{Env, EnvError};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::Instant;

use crate::arrays::f32_array;
use crate::env::{RepeatedEnv, make_repeated};
use crate::errors::guard;

/// Gymnasium's autoreset modes (`gymnasium.vector.AutoresetMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Autoreset {
    /// The step after an episode's last resets that environment and
    /// returns its first observation, reward 0, not terminated or truncated.
    NextStep,
    /// The last step resets at once: the returned observation is the new
    /// episode's first, the last one is in `final_obs`.
    SameStep,
    /// No automatic reset: `reset(mask)` resets the chosen environments.
    Disabled,
}

impl Autoreset {
    fn parse(s: &str) -> PyResult<Self> {
        match s {
            "next_step" | "NextStep" => Ok(Autoreset::NextStep),
            "same_step" | "SameStep" => Ok(Autoreset::SameStep),
            "disabled" | "Disabled" => Ok(Autoreset::Disabled),
            _ => Err(PyValueError::new_err(format!(
                "autoreset_mode: {s:?}; allowed: next_step, same_step, disabled"
            ))),
        }
    }
}

/// One environment and what its last step returned.
struct Slot {
    env: RepeatedEnv,
    needs_reset: bool,
    reward: f64,
    terminated: bool,
    truncated: bool,
    ended: bool,
    final_obs: Vec<f32>,
    error: Option<EnvError>,
}

impl Slot {
    fn step(&mut self, mode: Autoreset, action: &[f32], obs: &mut [f32]) {
        self.error = None;
        self.ended = false;
        if mode == Autoreset::NextStep && self.needs_reset {
            self.needs_reset = false;
            (self.reward, self.terminated, self.truncated) = (0.0, false, false);
            if let Err(e) = self.env.reset(None, obs) {
                self.error = Some(e);
            }
            return;
        }
        match self.env.step(action, obs) {
            Ok(out) => {
                (self.reward, self.terminated, self.truncated) =
                    (out.reward, out.terminated, out.truncated);
                self.ended = out.done();
            }
            Err(e) => {
                self.error = Some(e);
                return;
            }
        }
        match mode {
            Autoreset::NextStep => self.needs_reset = self.ended,
            Autoreset::SameStep if self.ended => {
                self.final_obs.copy_from_slice(obs);
                if let Err(e) = self.env.reset(None, obs) {
                    self.error = Some(e);
                }
            }
            _ => {}
        }
    }
}

/// Steps of each way (serial, pooled) timed before automatic threads
/// choose one.
pub const PROBE_STEPS: usize = 16;

/// The pool is chosen only where its median step takes at most this
/// fraction of the serial one: where the two are close, the calling
/// thread, which other work on the machine cannot delay.
pub const PARALLEL_MARGIN: f64 = 0.9;

/// Steps after which automatic threads time both ways again: the other
/// work on the machine, which decides what the pool gains, changes.
pub const REPROBE_EVERY: usize = 4096;

/// How the steps are run.
#[derive(Clone, Debug, PartialEq)]
enum Stepping {
    /// On the calling thread (`threads=1`, or chosen as faster).
    Serial,
    /// On the pool (`threads>1`, or chosen as faster).
    Parallel,
    /// Automatic threads, still timing both ways: seconds per step of
    /// each so far.
    Probing {
        serial: Vec<f64>,
        parallel: Vec<f64>,
    },
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// The native vector environment.
#[pyclass(module = "dac_rs._core")]
pub struct RawVecEnv {
    // Reached through `get_mut` by `&mut self` methods (no locking); the
    // mutex only makes the object shareable between Python threads.
    slots: Mutex<Vec<Slot>>,
    pool: Option<rayon::ThreadPool>,
    stepping: Stepping,
    /// Automatic threads: steps since the last choice.
    auto: Option<usize>,
    mode: Autoreset,
    num_envs: usize,
    obs_dim: usize,
    action_dim: usize,
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    final_obs: Py<PyArray2<f32>>,
    final_mask: Py<PyArray1<bool>>,
}

impl RawVecEnv {
    /// Runs `f` on every slot with its observation row, on the pool (GIL
    /// released) or on this thread; then raises the first error, naming
    /// the environment.
    fn each(
        &mut self,
        py: Python<'_>,
        parallel: bool,
        f: impl Fn(usize, &mut Slot, &mut [f32]) + Sync,
    ) -> PyResult<()> {
        let obs = self.obs.bind(py).clone();
        let mut obs = obs.try_readwrite()?;
        let rows = obs.as_slice_mut()?;
        let d = self.obs_dim;
        let slots = self.slots.get_mut().unwrap_or_else(|p| p.into_inner());
        match self.pool.as_ref().filter(|_| parallel) {
            Some(pool) => py.detach(|| {
                pool.install(|| {
                    slots
                        .par_iter_mut()
                        .zip(rows.par_chunks_mut(d))
                        .enumerate()
                        .for_each(|(i, (s, o))| f(i, s, o))
                })
            }),
            None => {
                // The GIL stays held: releasing it costs more than a cheap step.
                for (i, (s, o)) in slots.iter_mut().zip(rows.chunks_mut(d)).enumerate() {
                    f(i, s, o);
                }
            }
        }
        for (i, s) in slots.iter_mut().enumerate() {
            if let Some(e) = s.error.take() {
                return Err(match e {
                    EnvError::InvalidAction(m) => {
                        PyValueError::new_err(format!("environment {i}: invalid action: {m}"))
                    }
                    e => PyRuntimeError::new_err(format!("environment {i}: {e}")),
                });
            }
        }
        Ok(())
    }

    fn publish(&mut self, py: Python<'_>) -> PyResult<()> {
        let mode = self.mode;
        let d = self.obs_dim;
        let mut r = self.rewards.bind(py).try_readwrite()?;
        let mut te = self.terminated.bind(py).try_readwrite()?;
        let mut tr = self.truncated.bind(py).try_readwrite()?;
        let mut fm = self.final_mask.bind(py).try_readwrite()?;
        let fo = self.final_obs.bind(py).clone();
        let mut fo = fo.try_readwrite()?;
        let fo = fo.as_slice_mut()?;
        let slots = self.slots.get_mut().unwrap_or_else(|p| p.into_inner());
        for (i, s) in slots.iter().enumerate() {
            r.as_slice_mut()?[i] = s.reward;
            te.as_slice_mut()?[i] = s.terminated;
            tr.as_slice_mut()?[i] = s.truncated;
            let ended = mode == Autoreset::SameStep && s.ended;
            fm.as_slice_mut()?[i] = ended;
            if ended {
                fo[i * d..(i + 1) * d].copy_from_slice(&s.final_obs);
            }
        }
        Ok(())
    }
}

#[pymethods]
impl RawVecEnv {
    /// `num_envs` copies of `task`, environment `i` seeded `seed + i`,
    /// stepped by `threads` threads (1: on the calling thread); with
    /// `auto_threads`, by the pool of `threads` or on the calling thread,
    /// whichever the first steps measure faster.
    #[new]
    #[pyo3(signature = (task, num_envs, seed, action_repeat, threads, autoreset_mode, auto_threads=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &str,
        num_envs: usize,
        seed: u64,
        action_repeat: usize,
        threads: usize,
        autoreset_mode: &str,
        auto_threads: bool,
    ) -> PyResult<Self> {
        guard(|| {
            if num_envs == 0 {
                return Err(PyValueError::new_err("num_envs: must be at least 1, got 0"));
            }
            let cores = dac_run::config::available_cores();
            if threads == 0 || threads > cores {
                return Err(PyValueError::new_err(format!(
                    "threads: {threads}; allowed: 1 to {} (this process may use {cores} cores)",
                    cores.max(1)
                )));
            }
            let mode = Autoreset::parse(autoreset_mode)?;
            let mut slots = Vec::with_capacity(num_envs);
            for i in 0..num_envs {
                let env = make_repeated(task, seed.wrapping_add(i as u64), action_repeat)?;
                let d = env.observation_spec().dim;
                slots.push(Slot {
                    env,
                    needs_reset: false,
                    reward: 0.0,
                    terminated: false,
                    truncated: false,
                    ended: false,
                    final_obs: vec![0.0; d],
                    error: None,
                });
            }
            let obs_dim = slots[0].env.observation_spec().dim;
            let action_dim = slots[0].env.action_spec().dim();
            let pool = if threads > 1 {
                Some(
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .thread_name(|i| format!("dac-py-env-{i}"))
                        .build()
                        .map_err(|e| PyRuntimeError::new_err(format!("threads: {e}")))?,
                )
            } else {
                None
            };
            let auto = (pool.is_some() && auto_threads).then_some(0);
            let stepping = match (&pool, auto_threads) {
                (None, _) => Stepping::Serial,
                (Some(_), false) => Stepping::Parallel,
                (Some(_), true) => Stepping::Probing {
                    serial: Vec::new(),
                    parallel: Vec::new(),
                },
            };
            Ok(RawVecEnv {
                slots: Mutex::new(slots),
                pool,
                stepping,
                auto,
                mode,
                num_envs,
                obs_dim,
                action_dim,
                obs: PyArray2::zeros(py, [num_envs, obs_dim], false).unbind(),
                rewards: PyArray1::zeros(py, num_envs, false).unbind(),
                terminated: PyArray1::zeros(py, num_envs, false).unbind(),
                truncated: PyArray1::zeros(py, num_envs, false).unbind(),
                final_obs: PyArray2::zeros(py, [num_envs, obs_dim], false).unbind(),
                final_mask: PyArray1::zeros(py, num_envs, false).unbind(),
            })
        })
    }

    /// Environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Threads that step the environments (with automatic threads: the
    /// pool's, used where it measured faster).
    #[getter]
    fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.current_num_threads())
    }

    /// How steps run: `"serial"` (the calling thread), `"parallel"` (the
    /// pool), or `"probing"` while automatic threads time both.
    #[getter]
    fn stepping(&self) -> &'static str {
        match self.stepping {
            Stepping::Serial => "serial",
            Stepping::Parallel => "parallel",
            Stepping::Probing { .. } => "probing",
        }
    }

    /// Resets every environment (those of `mask` only, where given),
    /// environment `i` reseeded with `seeds[i]` where that is given (not
    /// `None`); returns the observation array (the same array every call).
    #[pyo3(signature = (seeds=None, mask=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let n = self.num_envs;
            let seeds = seeds.unwrap_or_else(|| vec![None; n]);
            if seeds.len() != n {
                return Err(PyValueError::new_err(format!(
                    "seed: a list of {} seeds for {n} environments; allowed: one per environment",
                    seeds.len()
                )));
            }
            let mask: Option<Vec<bool>> = match &mask {
                Some(m) if m.len() != n => {
                    return Err(PyValueError::new_err(format!(
                        "reset_mask: expected shape ({n},), got ({},)",
                        m.len()
                    )));
                }
                Some(m) => Some(m.as_slice()?.to_vec()),
                None => None,
            };
            let parallel = self.stepping == Stepping::Parallel;
            self.each(py, parallel, |i, slot, obs| {
                if mask.as_ref().is_some_and(|m| !m[i]) {
                    return;
                }
                slot.needs_reset = false;
                slot.error = slot.env.reset(seeds[i], obs).err();
            })?;
            Ok(self.obs.bind(py).clone())
        })
    }

    /// Steps every environment with its row of `actions` (float32,
    /// `(num_envs, action_dim)`); returns `(obs, rewards, terminated,
    /// truncated, final_obs, final_mask)`, arrays reused every step
    /// (`final_obs` rows are set where `final_mask` is, in same_step mode).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        guard(|| {
            let (n, a) = (self.num_envs, self.action_dim);
            let actions = f32_array("actions", actions, &[&[n, a]])?;
            let actions = actions.as_slice()?;
            let mode = self.mode;
            let parallel = match &self.stepping {
                Stepping::Serial => false,
                Stepping::Parallel => true,
                // Alternate, so that both ways see the same stretch of
                // episodes (a humanoid's first steps, in the air, are
                // cheaper than those after it lands). A serial step right
                // after a pooled one shares the cores with the pool's
                // workers still spinning, which favours the pool: hence
                // PARALLEL_MARGIN.
                Stepping::Probing { serial, parallel } => parallel.len() < serial.len(),
            };
            let start = Instant::now();
            self.each(py, parallel, |i, slot, obs| {
                slot.step(mode, &actions[i * a..(i + 1) * a], obs)
            })?;
            let seconds = start.elapsed().as_secs_f64();
            if let Stepping::Probing {
                serial,
                parallel: pooled,
            } = &mut self.stepping
            {
                if parallel {
                    pooled.push(seconds);
                } else {
                    serial.push(seconds);
                }
                if pooled.len() == PROBE_STEPS && serial.len() == PROBE_STEPS {
                    let faster = median(std::mem::take(pooled))
                        < PARALLEL_MARGIN * median(std::mem::take(serial));
                    self.stepping = if faster {
                        Stepping::Parallel
                    } else {
                        Stepping::Serial
                    };
                    self.auto = Some(0);
                }
            } else if let Some(since) = &mut self.auto {
                *since += 1;
                if *since == REPROBE_EVERY {
                    self.stepping = Stepping::Probing {
                        serial: Vec::new(),
                        parallel: Vec::new(),
                    };
                }
            }
            self.publish(py)?;
            Ok((
                self.obs.bind(py).clone(),
                self.rewards.bind(py).clone(),
                self.terminated.bind(py).clone(),
                self.truncated.bind(py).clone(),
                self.final_obs.bind(py).clone(),
                self.final_mask.bind(py).clone(),
            ))
        })
    }
}
