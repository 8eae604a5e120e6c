//! The Rust side of examples/python/benchmark.py: the same work as the
//! Python calls it is compared with, timed inside Rust, so one process
//! measures both (interleaved) and the difference is the cost of the
//! Python boundary.

use std::time::Instant;

use dac_core::env::Env;
use dac_core::replay::Batch;
use pyo3::prelude::*;

use crate::env::make_repeated;
use crate::errors::{guard, value_error};

/// Seconds for `steps` agent steps of `task` stepped in Rust with the
/// action pattern `actions` (rows of `action_dim`, cycled), resetting at
/// each episode end.
#[pyfunction]
#[pyo3(name = "_bench_env_seconds")]
pub fn bench_env_seconds(task: &str, steps: usize, actions: Vec<f32>, seed: u64) -> PyResult<f64> {
    guard(|| {
        let mut env = make_repeated(task, seed, 1)?;
        let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
        let mut obs = vec![0.0f32; o];
        let rows = actions.len() / a.max(1);
        env.reset(None, &mut obs)
            .map_err(crate::errors::env_error)?;
        let start = Instant::now();
        for t in 0..steps {
            let i = t % rows.max(1);
            let out = env
                .step(&actions[i * a..(i + 1) * a], &mut obs)
                .map_err(crate::errors::env_error)?;
            if out.done() {
                env.reset(None, &mut obs)
                    .map_err(crate::errors::env_error)?;
            }
        }
        Ok(start.elapsed().as_secs_f64())
    })
}

/// Seconds for `updates` gradient steps of `algo` built as `dac_rs.Agent`
/// builds it (seed 0, faer, one thread), on one batch of zeros and ones.
#[pyfunction]
#[pyo3(name = "_bench_update_seconds")]
pub fn bench_update_seconds(
    algo: &str,
    obs_dim: usize,
    action_dim: usize,
    updates: usize,
) -> PyResult<f64> {
    guard(|| {
        let overrides = crate::config::agent_overrides(algo, "faer", 1, 0)?;
        let config = crate::config::resolve(None, overrides)?;
        let mut agent =
            dac_run::build::make_agent(&config, obs_dim, action_dim).map_err(value_error)?;
        let mut batch = Batch::new(agent.batch_size(), obs_dim, action_dim);
        batch.reward.fill(1.0);
        batch.mask.fill(1.0);
        agent.update(&batch);
        let start = Instant::now();
        for _ in 0..updates {
            agent.update(&batch);
        }
        Ok(start.elapsed().as_secs_f64())
    })
}
