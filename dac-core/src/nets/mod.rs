//! The networks the agents are made of: a model with its Adam state, the
//! Tanh-Normal actor, and the critic ensemble with its target copy. Each owns
//! its tapes and host buffers, sized on first use, so an update allocates
//! nothing after warm-up. One file each: [`Model`] (`model.rs`), [`Actor`]
//! (`actor.rs`), [`Critic`] (`critic.rs`), [`DetActor`] (`det_actor.rs`),
//! the checkpoint helpers (`params.rs`), the memory check's [`Footprint`]
//! (`footprint.rs`); BRO's mean-shift actor is [`ShiftActor`]
//! (`shift_actor.rs`); CrossQ's batch-renormalised MLP is [`BrnNet`]
//! (`brn_net.rs`, its norm [`BatchRenorm`] in `batch_renorm.rs`); SimbaV2's
//! hyperspherical network is [`HyperNet`] (`hyper.rs`).

mod actor;
pub mod batch_renorm;
mod brn_net;
mod critic;
mod det_actor;
mod footprint;
pub mod hyper;
mod model;
mod params;
pub(crate) mod rows;
pub(crate) mod shift_actor;

pub use actor::Actor;
pub use batch_renorm::{BatchRenorm, RenormHyper, RenormTape, Stats};
pub use brn_net::{BrnNet, BrnPass, dense_specs};
pub use critic::Critic;
pub use det_actor::DetActor;
pub use footprint::{Footprint, NetworkFootprint};
pub use hyper::{HyperNet, HyperPass, HyperShape};
pub use model::Model;
pub(crate) use params::to_scalar;
pub use shift_actor::{BaseNormal, ShiftActor};
