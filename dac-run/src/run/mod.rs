//! One run directory and its life: its files ([`run_dir`]), trained
//! ([`training`]), logged ([`logger`]), checkpointed atomically
//! ([`checkpoint`]) under a one-writer lock ([`lock`]), resumed exactly
//! ([`resume`]), stopped on a scheduler's signal ([`stop`]); its saved
//! agent loaded and evaluated ([`evaluate`]); TensorBoard's event files
//! written ([`tensorboard`]).

pub mod checkpoint;
pub mod evaluate;
pub mod lock;
pub mod logger;
pub mod resume;
pub mod run_dir;
pub mod stop;
pub mod tensorboard;
pub mod training;
