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

/// A backend of either kind, built and configured: what a
/// [`crate::algorithm::Recipe`] builds its agent on.
pub enum AnyBackend {
    /// faer, with its threads.
    Faer(dac_nn::Faer<f32>),
    /// candle (its VJP and update variants included).
    Candle(dac_nn::Candle<f32>),
}

impl BackendKind {
    /// The backend of this kind; `threads` applies to faer (candle chooses
    /// its own CPU threads). An error if the system refuses a worker thread.
    pub fn build(self, threads: usize) -> anyhow::Result<AnyBackend> {
        Ok(match self {
            BackendKind::Faer => AnyBackend::Faer(dac_nn::Faer::try_new(threads).map_err(|e| {
                anyhow::anyhow!(
                    "{e}; allowed: fewer threads (the system refused {threads}; see ulimit -u)"
                )
            })?),
            BackendKind::Candle => AnyBackend::Candle(dac_nn::Candle::cpu()),
        })
    }

    /// `faer` or `candle`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Faer => "faer",
            BackendKind::Candle => "candle",
        }
    }
}
