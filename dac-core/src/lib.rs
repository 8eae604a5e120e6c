//! dac-core: Decoupled Actor-Critic, written once, generic over tensor backends.
#![warn(missing_docs)]

pub mod backend;
pub mod env;
pub mod optim;
pub mod real;
pub mod tanh_normal;

pub use backend::{Backend, MlpSpec};
pub use real::Real;
