//! Snapshots of agents and trainers for checkpoints: named tensors in the
//! backend-independent canonical layout (so a checkpoint written by one
//! backend loads in another), plus serde metadata (counters, scalar Adam
//! states, RNG states, the evaluation history). The file format is the
//! caller's (the CLI writes safetensors).

use std::collections::BTreeMap;

use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::optim::ScalarAdam;

/// Values of one tensor.
#[derive(Clone, Debug, PartialEq)]
pub enum TensorData {
    /// Single precision (replay buffer contents).
    F32(Vec<f32>),
    /// Double precision (parameters and optimiser moments: lossless for
    /// both f32 and f64 backends).
    F64(Vec<f64>),
}

impl TensorData {
    /// Number of scalars.
    pub fn len(&self) -> usize {
        match self {
            TensorData::F32(v) => v.len(),
            TensorData::F64(v) => v.len(),
        }
    }
    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One named tensor of a snapshot.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Shape (row-major).
    pub shape: Vec<usize>,
    /// Values.
    pub data: TensorData,
}

/// Why a snapshot cannot be loaded.
#[derive(Debug, Error, PartialEq)]
pub enum StateError {
    /// The snapshot is of another algorithm.
    #[error("checkpoint is for algorithm `{found}`, this run is `{expected}`")]
    Algorithm {
        /// This run's algorithm.
        expected: String,
        /// The snapshot's.
        found: String,
    },
    /// A tensor the agent needs is absent.
    #[error("checkpoint lacks tensor `{0}` (other algorithm or network layout?)")]
    Missing(String),
    /// A tensor has another shape than this agent's (other task sizes or
    /// hidden widths).
    #[error("checkpoint tensor `{name}` has shape {found:?}, this run needs {expected:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// This run's shape.
        expected: Vec<usize>,
        /// The snapshot's shape.
        found: Vec<usize>,
    },
    /// A tensor has the wrong element type.
    #[error("checkpoint tensor `{0}` has the wrong element type")]
    Dtype(String),
    /// Metadata is missing or inconsistent.
    #[error("checkpoint metadata: {0}")]
    Meta(String),
    /// The trainer can only be snapshotted between episodes.
    #[error("the trainer can only be checkpointed at an episode boundary")]
    NotAtBoundary,
}

/// Named tensors of a snapshot.
pub type TensorMap = BTreeMap<String, Tensor>;

/// Serde metadata of an agent snapshot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct AgentMeta {
    /// Algorithm name (`dac`, `sac`).
    pub algo: String,
    /// Scalar parameters with their Adam states (log alpha, ...).
    pub scalars: BTreeMap<String, ScalarAdam>,
    /// Adam step counts of each network.
    pub optimizer_steps: BTreeMap<String, u64>,
    /// RNG states.
    pub rngs: BTreeMap<String, Xoshiro256PlusPlus>,
}

/// A complete agent snapshot.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct AgentState {
    /// Counters, scalars, RNGs.
    pub meta: AgentMeta,
    /// Parameters, targets and Adam moments, canonical layout.
    pub tensors: TensorMap,
}

impl AgentMeta {
    /// The named scalar, or an error naming it.
    pub fn scalar(&self, name: &str) -> Result<ScalarAdam, StateError> {
        self.scalars
            .get(name)
            .copied()
            .ok_or_else(|| StateError::Meta(format!("missing scalar `{name}`")))
    }
    /// The named RNG, or an error naming it.
    pub fn rng(&self, name: &str) -> Result<Xoshiro256PlusPlus, StateError> {
        self.rngs
            .get(name)
            .cloned()
            .ok_or_else(|| StateError::Meta(format!("missing RNG `{name}`")))
    }
    /// The named step counter, or an error naming it.
    pub fn steps(&self, name: &str) -> Result<u64, StateError> {
        self.optimizer_steps
            .get(name)
            .copied()
            .ok_or_else(|| StateError::Meta(format!("missing optimizer step count `{name}`")))
    }
    /// Errors unless the snapshot is of `algo`.
    pub fn expect_algo(&self, algo: &str) -> Result<(), StateError> {
        if self.algo == algo {
            Ok(())
        } else {
            Err(StateError::Algorithm {
                expected: algo.to_string(),
                found: self.algo.clone(),
            })
        }
    }
}

/// Looks up `name` with exactly `shape`, or an error naming what differs.
fn lookup<'a>(
    tensors: &'a TensorMap,
    name: &str,
    shape: &[usize],
) -> Result<&'a TensorData, StateError> {
    let t = tensors
        .get(name)
        .ok_or_else(|| StateError::Missing(name.to_string()))?;
    if t.shape != shape {
        return Err(StateError::Shape {
            name: name.to_string(),
            expected: shape.to_vec(),
            found: t.shape.clone(),
        });
    }
    if t.data.len() != shape.iter().product::<usize>() {
        return Err(StateError::Meta(format!(
            "tensor `{name}` holds {} values for shape {shape:?}",
            t.data.len()
        )));
    }
    Ok(&t.data)
}

/// Looks up `name` as an f64 tensor of exactly `shape`.
pub(crate) fn get_f64<'a>(
    tensors: &'a TensorMap,
    name: &str,
    shape: &[usize],
) -> Result<&'a [f64], StateError> {
    match lookup(tensors, name, shape)? {
        TensorData::F64(v) => Ok(v),
        TensorData::F32(_) => Err(StateError::Dtype(name.to_string())),
    }
}

/// Looks up `name` as an f32 tensor of exactly `shape`.
pub(crate) fn get_f32<'a>(
    tensors: &'a TensorMap,
    name: &str,
    shape: &[usize],
) -> Result<&'a [f32], StateError> {
    match lookup(tensors, name, shape)? {
        TensorData::F32(v) => Ok(v),
        TensorData::F64(_) => Err(StateError::Dtype(name.to_string())),
    }
}
