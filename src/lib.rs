//! dac-rs: Decoupled Actor-Critic in Rust.
//!
//! This umbrella crate re-exports the workspace's libraries and hosts the
//! top-level examples and benchmarks. Depend on [`dac_core`] directly for the
//! algorithm and on [`dac_nn`] for the backends.
pub use dac_core;
pub use dac_nn;

/// The README's Rust snippet, compiled by `cargo test --doc` so that it
/// cannot drift from the API.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
