//! The tensor backend a run chooses.

use serde::{Deserialize, Serialize};

/// The tensor backend of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// `dac_nn::Faer<f32>`: hand-derived gradients on the CPU.
    Faer,
    /// `dac_nn::Candle`: candle's autograd.
    Candle,
}

impl BackendKind {
    /// `faer` or `candle`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Faer => "faer",
            BackendKind::Candle => "candle",
        }
    }
}
