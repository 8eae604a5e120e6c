//! Fixtures shared by the root integration tests: the seeded replay batch,
//! kept once, in dac-core's test helpers.

#[path = "../../dac-core/tests/common/batch.rs"]
mod batch;

pub use batch::random_batch;
