//! OAC.

use dac_core::OacConfig;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::{HIGH_REPLAY, Preset};

/// The registry entry.
pub const OAC: Algo = Algo::new(&Entry {
    name: "oac",
    about: "OAC (Ciosek et al., 2019): SAC exploring around a mean shifted along the upper bound's gradient",
    defaults: OacConfig::default,
    presets: PRESETS,
    action_repeat: None,
});

/// The presets of OAC.
const PRESETS: &[Preset] = &[Preset {
    name: "sr-oac",
    paper: "SR-OAC (App. E, G.1): replay ratio 15, resets at 50k, 250k, 500k, 750k",
    toml: &[HIGH_REPLAY],
}];
