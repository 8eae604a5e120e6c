//! dac-nn: tensor backends for dac-core.
//!
//! - [`faer`]: [`Faer`], the fast CPU backend with hand-derived gradients
//!   (faer's GEMMs, its own thread pool, bitwise identical results for every
//!   thread count).
//! - [`candle`]: [`Candle`], candle's autograd on the CPU (CUDA behind the
//!   `cuda` feature), the reference the hand-derived gradients are checked
//!   against (feature `candle`, on by default).
#![warn(missing_docs)]

pub mod faer;
pub use self::faer::{Faer, FaerParams, FaerScalar, FaerTape, probe};

/// The candle backend ([`Candle`]); see the module docs.
#[cfg(feature = "candle")]
pub mod candle;
#[cfg(feature = "candle")]
pub use candle::{Candle, CandleParams, CandleScalar, CandleTape, Vjp};
