//! dac-core: Decoupled Actor-Critic, written once, generic over tensor backends.
#![warn(missing_docs)]

pub mod agents;
pub mod backend;
pub mod config;
pub mod env;
pub mod envs;
pub mod init;
pub mod losses;
pub mod optim;
pub mod real;
pub mod replay;
pub mod state;
pub mod tanh_normal;
pub mod trainer;

pub use agents::{Agent, Dac, Sac, UpdateMetrics};
pub use backend::{Backend, MlpSpec};
pub use config::{Checked, ConfigError, DacConfig, SacConfig, TrainerConfig};
pub use env::{ActionRepeat, ActionSpec, Env, EnvError, ObservationSpec, StepOutcome};
pub use real::Real;
pub use state::{AgentState, StateError};
pub use trainer::{EvalRecord, Observer, TrainError, Trainer, TrainerState};
