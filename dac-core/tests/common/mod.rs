//! Fixtures shared by dac-core's integration tests; each test uses a part
//! of them.
#![allow(dead_code, unused_imports)]

pub mod baselines;
pub mod batch;
pub mod configs;
pub mod dac_agent;
pub mod fixture;
pub mod gradcheck;
pub mod probe;

pub use batch::random_batch;
pub use configs::small_bro;
