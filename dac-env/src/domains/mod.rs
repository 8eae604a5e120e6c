//! One module per DMC domain: each resolves its names once at construction
//! and implements the task's initial state, observation and reward.

pub(crate) mod acrobot;
pub(crate) mod ball_in_cup;
pub(crate) mod cartpole;
pub(crate) mod cheetah;
pub(crate) mod dog;
pub(crate) mod finger;
pub(crate) mod fish;
pub(crate) mod hopper;
pub(crate) mod humanoid;
pub(crate) mod pendulum;
pub(crate) mod quadruped;
pub(crate) mod reacher;
pub(crate) mod swimmer;
pub(crate) mod walker;

use dac_core::env::EnvError;

use crate::assets;
use crate::dmc::sim_err;
use crate::sim::Sim;

/// Loads a suite XML as shipped.
pub(crate) fn load_suite(file: &str) -> Result<Sim, EnvError> {
    let path = assets::suite_file(file).map_err(EnvError::Other)?;
    Sim::load(&path).map_err(sim_err)
}

/// Loads an edited suite XML from the suite folder (so includes resolve).
pub(crate) fn load_edited(file: &str, xml: &str) -> Result<Sim, EnvError> {
    let path = assets::suite_file(file).map_err(EnvError::Other)?;
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let stem = file.trim_end_matches(".xml");
    Sim::load_xml_str(xml, dir, stem).map_err(sim_err)
}

/// Reads a suite XML's text.
pub(crate) fn read_suite(file: &str) -> Result<String, EnvError> {
    let path = assets::suite_file(file).map_err(EnvError::Other)?;
    std::fs::read_to_string(&path)
        .map_err(|e| EnvError::Other(format!("cannot read {}: {e}", path.display())))
}

/// `(1 - c²) if |c| < 1 else 0`, averaged over the controls, as
/// `(4 + mean) / 5` (dm_control's `small_control` term).
pub(crate) fn small_control(ctrl: &[f64]) -> f64 {
    use crate::tolerance::{Sigmoid, tolerance};
    let n = ctrl.len().max(1) as f64;
    let mean = ctrl
        .iter()
        .map(|&c| tolerance(c, 0.0, 0.0, 1.0, Sigmoid::Quadratic, 0.0))
        .sum::<f64>()
        / n;
    (4.0 + mean) / 5.0
}
