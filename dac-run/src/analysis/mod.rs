//! Results of finished runs: RLiable statistics ([`stats`]) over the runs
//! of a directory tree ([`aggregate`]), training dynamics ([`dynamics`]),
//! PNG plots ([`plot`]).

pub mod aggregate;
pub mod dynamics;
pub mod plot;
pub mod stats;
