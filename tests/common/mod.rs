//! Fixtures shared by the root integration tests: the seeded replay batch,
//! kept once, in dac-core's test helpers; the candle_autograd tests' losses'
//! pieces in candle ops (`candle_graph`).

#[path = "../../dac-core/tests/common/batch.rs"]
mod batch;

pub use batch::random_batch;

pub mod candle_graph;
