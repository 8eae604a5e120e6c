//! SimbaV2 (Lee et al., 2025), as the authors' code updates it
//! (github.com/dojeon-ai/SimbaV2, `scale_rl/agents/simbaV2`).

use dac_core::SimbaV2Config;

use crate::registry::algorithm::{Algo, Entry};

/// The registry entry, at the released agent settings (its DMC runs use the
/// trainer's defaults of action repeat 2 and, with `--replay-ratio 2`, its
/// two updates per agent step). The released observation and reward
/// normalisers are not applied yet (docs/algorithm.md, "SimbaV2").
pub const SIMBAV2: Algo = Algo::new(&Entry {
    name: "simbav2",
    about: "SimbaV2 (Lee et al., 2025): hyperspherical networks, a categorical critic, decaying learning rates (without its observation and reward normalisers yet)",
    defaults: SimbaV2Config::default,
    presets: &[],
    action_repeat: None,
});
