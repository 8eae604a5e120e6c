//! dac-core: Decoupled Actor-Critic, written once, generic over tensor backends.
#![warn(missing_docs)]

pub mod agents;
pub mod backend;
pub mod config;
pub mod env;
pub mod init;
pub mod losses;
pub mod optim;
pub mod real;
pub mod replay;
pub mod tanh_normal;

pub use backend::{Backend, MlpSpec};
pub use real::Real;
