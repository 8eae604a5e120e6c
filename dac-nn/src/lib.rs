//! dac-nn: tensor backends for dac-core.
//!
//! - [`faer`]: [`Faer`], the fast CPU backend with hand-derived gradients
//!   (faer's GEMMs, its own thread pool, bitwise identical results for every
//!   thread count).
//! - [`candle`]: [`Candle`] on candle's ops (CPU; CUDA behind the `cuda`
//!   feature), the backend the hand-derived gradients are checked against.
//!
//! # Features
//!
//! * `candle` (default): the [`Candle`] backend on the CPU, candle's ops
//!   with a hand-written VJP, checked against candle's autograd.
//! * `cuda`: CUDA devices for the candle backend (`Candle::cuda(ordinal)`);
//!   building it needs the CUDA toolkit (`nvcc`).
//!
//! Without default features only [`Faer`] is built.
#![warn(missing_docs)]

pub mod faer;
pub use self::faer::{Faer, FaerParams, FaerScalar, FaerTape, MacCounter, probe};

/// The candle backend ([`Candle`]); see the module docs.
#[cfg(feature = "candle")]
pub mod candle;
#[cfg(feature = "candle")]
pub use candle::{Candle, CandleParams, CandleScalar, CandleTape, Vjp};
