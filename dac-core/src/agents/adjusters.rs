//! The two adjusted scalars of an optimistic actor, written once for DAC
//! and BRO: the optimism beta (how far the exploration policy leans on the
//! critics' disagreement) and the KL weight tau (how hard it is pulled back
//! to the conservative policy), each a raw parameter with its own Adam,
//! stepped towards a target KL per action dimension (DAC's eqs. 9-10).
//!
//! The two algorithms differ only in how a raw parameter maps to its value
//! ([`Scale`]): DAC's `beta = exp(p) - 1`, `tau = exp(p)` (unbounded above),
//! BRO's a sigmoid between log bounds (docs/algorithm.md, BRO).

use rand_xoshiro::Xoshiro256PlusPlus;

use super::soft_core::SoftCore;
use crate::backend::Backend;
use crate::bounded;
use crate::losses;
use crate::nets::Model;
use crate::optim::{AdamHyper, ScalarAdam};
use crate::state::{AgentMeta, AgentState, StateError};

/// How a raw adjuster parameter maps to its value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    /// DAC: `beta = exp(p) - 1` (so beta > -1), `tau = exp(p)`.
    Log,
    /// BRO: both `exp` of a value squashed into `[lo, hi]` (`crate::bounded`).
    Bounded {
        /// Lower log bound.
        lo: f64,
        /// Upper log bound.
        hi: f64,
    },
}

/// Which of the two scalars are adjusted (the Fig. 4 ablations fix one or
/// both at their initial values).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adjust {
    /// Step the optimism beta.
    pub optimism: bool,
    /// Step the KL weight tau.
    pub kl_weight: bool,
}

/// The optimism and KL weight of an optimistic actor, with their Adam
/// states and what they are reset to.
#[derive(Clone, Debug)]
pub struct Adjusters {
    /// Raw parameter of the optimism beta, with its Adam.
    pub optimism: ScalarAdam,
    /// Raw parameter of the KL weight tau, with its Adam.
    pub kl_weight: ScalarAdam,
    scale: Scale,
    adjust: Adjust,
    target_kl: f64,
    init: (f64, f64),
    hyper: AdamHyper,
}

impl Adjusters {
    /// beta at `init_optimism` and tau at `init_kl_weight`, fresh Adam
    /// states with `hyper`, stepped towards `target_kl`.
    pub fn new(
        scale: Scale,
        adjust: Adjust,
        (init_optimism, init_kl_weight): (f64, f64),
        target_kl: f64,
        hyper: AdamHyper,
    ) -> Self {
        let mut a = Self {
            optimism: ScalarAdam::new(0.0, hyper),
            kl_weight: ScalarAdam::new(0.0, hyper),
            scale,
            adjust,
            target_kl,
            init: (init_optimism, init_kl_weight),
            hyper,
        };
        a.reset();
        a
    }

    /// Both scalars back at their initial values with fresh Adam states
    /// (Algorithm 1, line 7; a full reset).
    pub fn reset(&mut self) {
        let (beta0, tau0) = self.init;
        let (p_beta, p_tau) = match self.scale {
            Scale::Log => ((beta0 + 1.0).ln(), tau0.ln()),
            Scale::Bounded { lo, hi } => (bounded::raw(beta0, lo, hi), bounded::raw(tau0, lo, hi)),
        };
        self.optimism = ScalarAdam::new(p_beta, self.hyper);
        self.kl_weight = ScalarAdam::new(p_tau, self.hyper);
    }

    /// The optimism beta.
    pub fn beta(&self) -> f64 {
        match self.scale {
            Scale::Log => self.optimism.value.exp() - 1.0,
            Scale::Bounded { lo, hi } => bounded::value(self.optimism.value, lo, hi),
        }
    }

    /// The KL weight tau.
    pub fn tau(&self) -> f64 {
        match self.scale {
            Scale::Log => self.kl_weight.value.exp(),
            Scale::Bounded { lo, hi } => bounded::value(self.kl_weight.value, lo, hi),
        }
    }

    /// One Adam step of each adjusted scalar given the batch's KL per
    /// action dimension (eqs. 9-10): beta grows while the KL is below its
    /// target, tau grows while it is above.
    pub fn step(&mut self, kl_per_dim: f64) {
        let target = self.target_kl;
        let (g_beta, g_tau) = match self.scale {
            Scale::Log => (
                losses::optimism_loss(self.optimism.value, kl_per_dim, target).1,
                losses::kl_weight_loss(self.kl_weight.value, kl_per_dim, target).1,
            ),
            Scale::Bounded { lo, hi } => (
                bounded::optimism_grad(self.optimism.value, lo, hi, kl_per_dim, target),
                bounded::kl_weight_grad(self.kl_weight.value, lo, hi, kl_per_dim, target),
            ),
        };
        if self.adjust.optimism {
            self.optimism.step(g_beta);
        }
        if self.adjust.kl_weight {
            self.kl_weight.step(g_tau);
        }
    }

    /// The names of the two raw parameters in a checkpoint.
    fn names(&self) -> [&'static str; 2] {
        match self.scale {
            Scale::Log => ["log_optimism_plus_one", "log_kl_weight"],
            Scale::Bounded { .. } => ["raw_optimism", "raw_kl_weight"],
        }
    }

    /// Writes both raw parameters and their Adam states into `meta`.
    pub fn export(&self, meta: &mut AgentMeta) {
        let [beta, tau] = self.names();
        meta.scalars.insert(beta.into(), self.optimism);
        meta.scalars.insert(tau.into(), self.kl_weight);
    }

    /// Reads both back from `meta`.
    pub fn import(&mut self, meta: &AgentMeta) -> Result<(), StateError> {
        let [beta, tau] = self.names();
        self.optimism = meta.scalar(beta)?;
        self.kl_weight = meta.scalar(tau)?;
        Ok(())
    }
}

/// The snapshot DAC's and BRO's agents share, written once: the soft core,
/// the optimistic actor's model (`optimistic.*`), the adjusters and the
/// noise stream, under the algorithm `name`.
pub(crate) fn export_optimistic<B: Backend>(
    name: &str,
    core: &SoftCore<B>,
    optimistic: &Model<B>,
    adjusters: &Adjusters,
    noise: &Xoshiro256PlusPlus,
) -> AgentState {
    let mut state = AgentState::default();
    state.meta.algo = name.to_string();
    core.export(&mut state);
    let b = &core.backend;
    optimistic.export(b, "optimistic", &mut state.tensors, &mut state.meta);
    adjusters.export(&mut state.meta);
    state.meta.rngs.insert("noise".into(), noise.clone());
    state
}

/// Restores what [`export_optimistic`] wrote; refuses a snapshot of another
/// algorithm or network layout.
pub(crate) fn import_optimistic<B: Backend>(
    state: &AgentState,
    name: &str,
    core: &mut SoftCore<B>,
    optimistic: &mut Model<B>,
    adjusters: &mut Adjusters,
    noise: &mut Xoshiro256PlusPlus,
) -> Result<(), StateError> {
    let m = &state.meta;
    m.expect_algo(name)?;
    core.import(state)?;
    optimistic.import(&core.backend, "optimistic", &state.tensors, m)?;
    adjusters.import(m)?;
    *noise = m.rng("noise")?;
    Ok(())
}
