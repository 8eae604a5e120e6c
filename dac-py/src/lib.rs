//! dac-rs from Python: the native module `dac_rs._core` under the `dac_rs`
//! package (dac-py/python/dac_rs). It only wraps the libraries: the
//! environments are dac-env's (through dac-run's registry), the agents and
//! their configs dac-run's (the same resolution and checks as `dac train`),
//! the training loop dac-run's `train`. The Gymnasium classes are thin
//! Python over [`env::RawEnv`] and [`vec_env::RawVecEnv`].
//!
//! docs/python.md is the user's guide.
#![warn(missing_docs)]

pub mod agent;
pub mod arrays;
#[cfg(feature = "test-hooks")]
pub mod bench;
pub mod config;
pub mod env;
pub mod errors;
pub mod replay;
pub mod train;
pub mod user_env;
pub mod vec_env;

use pyo3::prelude::*;

/// The native module.
#[pymodule]
#[pyo3(name = "_core")]
fn dac_rs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::RawEnv>()?;
    m.add_class::<env::RawRenderer>()?;
    m.add_class::<vec_env::RawVecEnv>()?;
    m.add_class::<agent::Agent>()?;
    m.add_function(wrap_pyfunction!(env::tasks, m)?)?;
    m.add_function(wrap_pyfunction!(env::episode_steps, m)?)?;
    m.add_function(wrap_pyfunction!(agent::algorithms, m)?)?;
    m.add_function(wrap_pyfunction!(agent::presets, m)?)?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    m.add_function(wrap_pyfunction!(train::resume, m)?)?;
    m.add_function(wrap_pyfunction!(train::sweep, m)?)?;
    m.add_class::<replay::ReplayBuffer>()?;
    #[cfg(feature = "test-hooks")]
    {
        m.add_function(wrap_pyfunction!(errors::raise_panic, m)?)?;
        m.add_function(wrap_pyfunction!(bench::bench_env_seconds, m)?)?;
        m.add_function(wrap_pyfunction!(bench::bench_update_seconds, m)?)?;
    }
    Ok(())
}
