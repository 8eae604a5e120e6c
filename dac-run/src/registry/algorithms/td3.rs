//! TD3.

use dac_core::Td3Config;

use crate::registry::algorithm::{Algo, Entry};

/// The registry entry.
pub const TD3: Algo = Algo::new(&Entry {
    name: "td3",
    about: "TD3 (Fujimoto et al., 2018): deterministic actor, clipped double Q, target smoothing, policy delay",
    defaults: Td3Config::default,
    presets: &[],
    action_repeat: None,
});
