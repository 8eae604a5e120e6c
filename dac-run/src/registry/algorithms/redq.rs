//! RedQ.

use dac_core::RedqConfig;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::Preset;

/// The registry entry.
pub const REDQ: Algo = Algo::new(&Entry {
    name: "redq",
    about: "RedQ (Chen et al., 2021): an ensemble of critics, TD targets over a random subset",
    defaults: RedqConfig::default,
    presets: PRESETS,
    action_repeat: None,
});

/// The presets of REDQ.
const PRESETS: &[Preset] = &[Preset {
    name: "redq",
    paper: "RedQ (Table 1; docs/references.md A15-A16): 10 critics, replay ratio 15, one actor \
                step per agent step, no resets",
    toml: &["[trainer]\nreplay_ratio = 15\n[redq]\nactor_every = 15\n"],
}];
