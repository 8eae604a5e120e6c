//! SimbaV2 (Lee et al., 2025), as the authors' code updates it
//! (github.com/dojeon-ai/SimbaV2, `scale_rl/agents/simbaV2`).

use dac_core::SimbaV2Config;

use crate::registry::algorithm::{Algo, Entry};
use crate::registry::preset::Preset;

/// The registry entry, at the released agent settings; the preset
/// `simbav2` adds the released run around them.
pub const SIMBAV2: Algo = Algo::new(&Entry {
    name: "simbav2",
    about: "SimbaV2 (Lee et al., 2025): hyperspherical networks, a categorical critic, decaying learning rates, observation and reward normalisers",
    defaults: SimbaV2Config::default,
    presets: PRESETS,
    action_repeat: None,
});

/// The released DMC run around SimbaV2 (`configs/online_rl.yaml` with
/// `env/dmc.yaml`). Ends inside `[trainer]`.
const SIMBAV2_RUN: &str = "action_repeat = 2\n[trainer]\nreplay_ratio = 2\ninitial_steps = 5000\n\
                           normalize_observations = true\nnormalize_rewards = true\nreward_g_max = 5.0\n\
                           eval_every = 50000\neval_episodes = 10\n";

/// The presets of SimbaV2.
const PRESETS: &[Preset] = &[
    Preset {
    name: "simbav2",
    paper: "SimbaV2 (Lee et al., 2025; released configs/online_rl.yaml with env/dmc.yaml): \
            action repeat 2, two updates per agent step, 5,000 uniform steps, the \
            observation and reward normalisers (g_max 5), 10 evaluation episodes every \
            50,000 agent steps",
    toml: &[SIMBAV2_RUN],
    },
    Preset {
        name: "dac-simbav2",
        paper: "DAC's decoupled optimistic actor (beta_ub, tau and their adjusters at DAC's \
                Table 1 values) on SimbaV2's critics, two of them (clipped double Q) for \
                the bound's spread, run as the simbav2 preset",
        toml: &[SIMBAV2_RUN, "[simbav2]\nclipped_double_q = true\n[simbav2.optimism]\n"],
    },
];
