//! Pure-Rust environments that need no simulator: for tests, examples and
//! the README's quick start.

pub mod pendulum;

pub use pendulum::Pendulum;
