//! The sizes, configuration and helpers of the baselines' mechanism tests
//! (`baselines.rs`, `baselines_targets.rs`).

use dac_core::config::CommonConfig;
use dac_core::replay::Batch;
use dac_core::state::{TensorData, TensorMap};
use dac_core::{Td3, Td3Config};
use dac_nn::Faer;

/// Observation width of the test agents.
pub const OBS: usize = 4;
/// Action width of the test agents.
pub const ACT: usize = 2;
/// Minibatch rows.
pub const BATCH: usize = 16;

/// The backend: faer in f64.
pub type F = Faer<f64>;

/// A random minibatch at these sizes.
pub fn random_batch(seed: u64) -> Batch {
    super::random_batch(seed, BATCH, OBS, ACT)
}

/// Two hidden layers of 16 for actor and critic, no LayerNorm, [`BATCH`] rows.
pub fn small() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![16, 16],
        critic_hidden: vec![16, 16],
        critic_layer_norm: false,
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

/// A TD3 agent (or ND-TOP, by its objective) at these sizes.
pub fn td3(config: Td3Config, seed: u64) -> Td3<F> {
    Td3::new(F::new(1), config.check().unwrap(), OBS, ACT, seed)
}

/// The parameters (no Adam moments) of the tensors named `prefix.*`.
pub fn params(tensors: &TensorMap, prefix: &str) -> Vec<(String, Vec<f64>)> {
    let out: Vec<_> = tensors
        .iter()
        .filter(|(k, _)| k.starts_with(&format!("{prefix}.")) && !k.contains(".adam_"))
        .map(|(k, t)| {
            let TensorData::F64(v) = &t.data else {
                panic!("{k} is not f64")
            };
            (k.clone(), v.clone())
        })
        .collect();
    assert!(!out.is_empty(), "no tensor named {prefix}.*");
    out
}
