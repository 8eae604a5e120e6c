//! dac-core: Decoupled Actor-Critic, written once, generic over tensor backends.
#![warn(missing_docs)]

pub mod env;
