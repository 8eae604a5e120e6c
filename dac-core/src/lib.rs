//! dac-core: Decoupled Actor-Critic, written once, generic over tensor backends.
//!
//! - [`agents`]: [`Dac`] (the paper's Algorithm 1), [`Sac`], [`Td3`] (and
//!   ND-TOP, TD3 with a [`bandit`]), [`Redq`] and [`Oac`] (its baselines),
//!   and [`Bro`], generic over a [`Backend`], each beside its config
//!   ([`DacConfig`], ...); the [`Agent`] trait the trainer drives and the
//!   [`AlgoConfig`] trait tying a config to its agent.
//! - [`nets`]: the networks agents are made of (actors, critic ensembles),
//!   each with its Adam state and tapes.
//! - [`backend`]: the [`Backend`] trait (MLP / ensemble / Tanh-Normal forward
//!   passes and VJPs, Adam, Polyak) and the canonical parameter layout.
//!   Implementations live in the `dac-nn` crate (`dac_nn::Faer`).
//! - [`losses`]: the paper's equations 1-10 on host slices.
//! - [`config`]: the hyperparameters every agent shares ([`CommonConfig`])
//!   and the trainer's ([`TrainerConfig`]), validated once by `check()`.
//! - [`env`](mod@env): the [`Env`] trait and [`ActionRepeat`]; [`envs`] a pure-Rust
//!   pendulum.
//! - [`replay`], [`trainer`], [`state`]: replay ring, training loop with
//!   evaluation and divergence handling, checkpoint snapshots.
//!
//! A complete program that trains DAC on a user-defined environment is
//! `examples/custom_env.rs` in the repository.
#![warn(missing_docs)]

pub mod agents;
pub mod backend;
pub mod bandit;
pub(crate) mod bounded;
pub mod config;
pub mod env;
pub mod envs;
mod fast_f32;
pub mod init;
pub mod losses;
pub mod nets;
pub mod optim;
pub mod quantile;
pub mod real;
pub mod replay;
pub mod state;
pub mod tanh_normal;
pub mod trainer;

// Every algorithm (agent and config), the traits they implement and their
// metrics: the names `agents` re-exports, one line per algorithm there.
pub use agents::*;
pub use backend::{Backend, MlpSpec};
pub use config::{Checked, CommonConfig, ConfigError, TrainerConfig};
pub use env::{ActionRepeat, ActionSpec, Env, EnvError, EnvSnapshot, ObservationSpec, StepOutcome};
pub use real::Real;
pub use replay::Batch;
pub use state::{AgentState, StateError};
pub use trainer::{EvalRecord, Observer, TrainError, Trainer, TrainerState};
