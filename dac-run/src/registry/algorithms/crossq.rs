//! CrossQ (Bhatt et al., ICLR 2024), as the authors' code runs it
//! (github.com/adityab/CrossQ, `train.py --algo crossq`).

use dac_core::CrossQConfig;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::Preset;

/// The registry entry. CrossQ's runs step the environment at its native
/// control step (Gymnasium and shimmy's dm_control without action repeat).
pub const CROSSQ: Algo = Algo::new(&Entry {
    name: "crossq",
    about: "CrossQ (Bhatt et al., 2024): batch-renormalised critics and actor, a joint (s, a)/(s', a') critic pass, no target network",
    defaults: CrossQConfig::default,
    presets: PRESETS,
    action_repeat: Some(1),
});

/// How the released `train.py` runs CrossQ: replay ratio 1, 5,000
/// uniform-random steps (SB3's `learning_starts`), action repeat 1.
const CROSSQ_RUN: &str = "action_repeat = 1\n[trainer]\nreplay_ratio = 1\ninitial_steps = 5000\n";

/// The presets of CrossQ.
const PRESETS: &[Preset] = &[
    Preset {
        name: "crossq",
        paper: "CrossQ (Bhatt et al., 2024; released train.py --algo crossq): replay ratio 1, \
                5,000 uniform-random steps (SB3's learning_starts), action repeat 1",
        toml: &[CROSSQ_RUN],
    },
    Preset {
        name: "dac-crossq",
        paper: "DAC's decoupled optimistic actor (beta_ub, tau and their adjusters at DAC's \
                Table 1 values) on CrossQ's critics, run as the crossq preset",
        toml: &[CROSSQ_RUN, "[crossq.optimism]\n"],
    },
];
