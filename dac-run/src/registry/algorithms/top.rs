//! ND-TOP: TD3's agent and config type with the bandit on (`Td3Config::nd_top`).

use dac_core::Td3Config;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::{HIGH_REPLAY, Preset};

/// The registry entry.
pub const TOP: Algo = Algo::new(&Entry {
    name: "top",
    about: "ND-TOP (Moskovitz et al., 2021): TD3 with a per-episode bandit over the optimism beta",
    defaults: Td3Config::nd_top,
    presets: PRESETS,
    action_repeat: None,
});

/// The presets of TOP.
const PRESETS: &[Preset] = &[Preset {
    name: "sr-top",
    paper: "SR-TOP (App. E, G.1): ND-TOP with replay ratio 15 and resets at 50k, 250k, \
                500k, 750k (the bandit is kept across resets; docs/references.md A11)",
    toml: &[HIGH_REPLAY],
}];
