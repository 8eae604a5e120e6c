//! SAC, the paper's main baseline.

use dac_core::SacConfig;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::{HIGH_REPLAY, Preset};

/// The registry entry.
pub const SAC: Algo = Algo::new(&Entry {
    name: "sac",
    about: "Soft Actor-Critic (Haarnoja et al., 2018), with DAC's critic ensemble and temperature",
    defaults: SacConfig::default,
    presets: PRESETS,
    action_repeat: None,
});

/// The presets of SAC.
const PRESETS: &[Preset] = &[Preset {
    name: "sr-sac",
    paper: "SR-SAC (App. E, G.1): replay ratio 15, resets at 50k, 250k, 500k, 750k",
    toml: &[HIGH_REPLAY],
}];
