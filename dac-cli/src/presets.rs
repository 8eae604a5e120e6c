//! Named presets: the paper's experimental settings as config fragments
//! (TOML, the same keys as a config file), applied on top of an algorithm's
//! defaults and below the user's file and flags (`dac train --preset sr-dac`).
//!
//! Each preset belongs to one algorithm; `--algo` may be omitted and must
//! agree when given. docs/cli.md lists them with the paper's names.

use anyhow::{Result, anyhow};
use toml::Table;

use crate::config::Algo;

/// One named preset.
#[derive(Clone, Copy, Debug)]
pub struct Preset {
    /// The name `--preset` takes.
    pub name: &'static str,
    /// The algorithm it configures.
    pub algo: Algo,
    /// The paper's name and where the setting comes from.
    pub paper: &'static str,
    /// The config fragment.
    pub toml: &'static str,
}

/// The high replay regime of App. E: 15 gradient steps per agent step and
/// full-parameter resets at 50k and every 250k agent steps after, restoring
/// the initial parameters.
macro_rules! high_replay {
    () => {
        "[trainer]\nreplay_ratio = 15\nreset_steps = [50000, 250000, 500000, 750000]\n\
         reset_init = \"initial\"\n"
    };
}

/// How BRO's released script runs: action repeat 1 (1M env steps = 1M
/// agent steps), 2,500 uniform-random steps, evaluation every 25,000 steps
/// (5 episodes), resets drawing fresh parameters (`reset_init = "initial"`
/// restores the released code's re-run of the initialisation; docs/
/// algorithm.md, BRO's A2) and falling before the step's updates, as
/// `bro_learner.py` re-initialises inside `update(batches, i)`. Ends inside
/// `[trainer]`.
macro_rules! bro_run {
    () => {
        "action_repeat = 1\n[trainer]\ninitial_steps = 2500\neval_every = 25000\n\
         reset_init = \"fresh\"\nreset_timing = \"before_updates\"\n"
    };
}

/// Every preset.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "plus-kl",
        algo: Algo::Dac,
        paper: "+KL (Fig. 4, App. G.3): the KL penalty in pi_c's loss as well as pi_o's",
        toml: "[dac]\nkl_on_conservative = true\n",
    },
    Preset {
        name: "minus-pi",
        algo: Algo::Dac,
        paper: "-pi (Fig. 4): one actor explores (f_sigma std), serves TD and evaluation, \
                learning Q_mu + beta_ub Q_sigma at a fixed beta_ub_0",
        toml: "[dac]\nsingle_actor = true\n",
    },
    Preset {
        name: "plus-det",
        algo: Algo::Dac,
        paper: "+Det (Fig. 4): deterministic conservative TD targets, a' = tanh(mu_c(s')), \
                no entropy term",
        toml: "[dac]\ndeterministic_conservative = true\n",
    },
    Preset {
        name: "minus-kl",
        algo: Algo::Dac,
        paper: "-KL (Fig. 4, App. G.3): no KL penalty in pi_o's loss",
        toml: "[dac]\nkl_penalty = false\n",
    },
    Preset {
        name: "minus-tau",
        algo: Algo::Dac,
        paper: "-tau (Fig. 4): the KL weight tau fixed at tau_0, beta_ub adjusted",
        toml: "[dac]\nadjust_kl_weight = false\n",
    },
    Preset {
        name: "minus-beta",
        algo: Algo::Dac,
        paper: "-beta (Fig. 4): the optimism beta_ub fixed at beta_ub_0, tau adjusted",
        toml: "[dac]\nadjust_optimism = false\n",
    },
    Preset {
        name: "minus-tau-beta",
        algo: Algo::Dac,
        paper: "-tau&beta (Fig. 4): both fixed",
        toml: "[dac]\nadjust_optimism = false\nadjust_kl_weight = false\n",
    },
    Preset {
        name: "minus-sigma",
        algo: Algo::Dac,
        paper: "-sigma (Fig. 4): no std multiplier, f_sigma = 1",
        toml: "[dac]\nstd_multiplier = 1.0\n",
    },
    Preset {
        name: "minus-copy",
        algo: Algo::Dac,
        paper: "-Copy (Fig. 4): pi_o never copied, beta_ub and tau never re-initialised",
        toml: "[dac]\ncopy_schedule = { kind = \"never\" }\n",
    },
    Preset {
        name: "minus-ln",
        algo: Algo::Dac,
        paper: "-LN (Fig. 4): no LayerNorm in the critic",
        toml: "[dac.common]\ncritic_layer_norm = false\n",
    },
    Preset {
        name: "sr-sac",
        algo: Algo::Sac,
        paper: "SR-SAC (App. E, G.1): replay ratio 15, resets at 50k, 250k, 500k, 750k",
        toml: high_replay!(),
    },
    Preset {
        name: "sr-dac",
        algo: Algo::Dac,
        paper: "SR-DAC (App. E): replay ratio 15, resets, pi_o copied at 25k, 125k, 375k, \
                625k, 875k",
        toml: concat!(
            high_replay!(),
            "[dac]\ncopy_schedule = { kind = \"at_steps\", \
             steps = [25000, 125000, 375000, 625000, 875000] }\n"
        ),
    },
    Preset {
        name: "sr-oac",
        algo: Algo::Oac,
        paper: "SR-OAC (App. E, G.1): replay ratio 15, resets at 50k, 250k, 500k, 750k",
        toml: high_replay!(),
    },
    Preset {
        name: "sr-top",
        algo: Algo::Top,
        paper: "SR-TOP (App. E, G.1): ND-TOP with replay ratio 15 and resets at 50k, 250k, \
                500k, 750k (the bandit is kept across resets, A11)",
        toml: high_replay!(),
    },
    Preset {
        name: "redq",
        algo: Algo::Redq,
        paper: "RedQ (Table 1; baselines A15-A16): 10 critics, replay ratio 15, one actor \
                step per agent step, no resets",
        toml: "[trainer]\nreplay_ratio = 15\n[redq]\nactor_every = 15\n",
    },
    Preset {
        name: "dac-plus",
        algo: Algo::Dac,
        paper: "SR-DAC+ (Table 1 DAC+ block, Sec. 4, App. G.2): SR-DAC with 25k initial \
                steps, (256, 256, 256) networks, pi_o copied every 20k, 3M steps; the \
                released train_parallel.py's 3M replay buffer and reset list (50k, 250k, \
                500k, 750k, 1M, 1.25M, 1.5M, 2M, 2.5M)",
        toml: "[trainer]\ntotal_steps = 3000000\ninitial_steps = 25000\nreplay_ratio = 15\n\
               replay_capacity = 3000000\n\
               reset_steps = [50000, 250000, 500000, 750000, 1000000, 1250000, 1500000, \
               2000000, 2500000]\nreset_init = \"initial\"\n\
               [dac]\ncopy_schedule = { kind = \"every\", every = 20000 }\n\
               [dac.common]\nactor_hidden = [256, 256, 256]\ncritic_hidden = [256, 256, 256]\n",
    },
    Preset {
        name: "released",
        algo: Algo::Dac,
        paper: "the authors' train_parallel.py as run: 3M steps, 25k warm-up, replay ratio \
                15, a 3M replay buffer (never evicts), 3 x 256 networks, pi_o re-drawn \
                every 25k (never copied), beta_ub_0 = -0.5, independent pi_o init, the \
                script's reset list",
        toml: "[trainer]\ntotal_steps = 3000000\ninitial_steps = 25000\nreplay_ratio = 15\n\
               replay_capacity = 3000000\n\
               reset_steps = [50000, 250000, 500000, 750000, 1000000, 1250000, 1500000, \
               2000000, 2500000]\nreset_init = \"initial\"\n\
               [dac]\ninit_optimism = -0.5\noptimistic_init = \"independent\"\n\
               copy_schedule = { kind = \"reinit_every\", every = 25000 }\n\
               [dac.common]\nactor_hidden = [256, 256, 256]\ncritic_hidden = [256, 256, 256]\n",
    },
    Preset {
        name: "bro",
        algo: Algo::Bro,
        paper: "BRO (Nauman et al., 2024; released train_parallel.py): replay ratio 10, \
                batch 128, 2,500 random steps, action repeat 1, resets before env steps \
                15,001, 50,001, 250,001, 500,001, 750,001, evaluation every 25k",
        toml: concat!(
            bro_run!(),
            "replay_ratio = 10\n",
            "reset_steps = [15001, 50001, 250001, 500001, 750001]\n"
        ),
    },
    Preset {
        name: "bro-fast",
        algo: Algo::Bro,
        paper: "BRO (Fast): BRO at replay ratio 2 with a single reset, before env step 15,001",
        toml: concat!(bro_run!(), "replay_ratio = 2\n", "reset_steps = [15001]\n"),
    },
    Preset {
        name: "dac-bronet",
        algo: Algo::Dac,
        paper: "DAC with BRO's critic: each member a BroNet of width 512 with 2 residual \
                blocks, and AdamW (weight decay 1e-4) on every network; the rest DAC's \
                Table 1",
        toml: "[dac.common]\ncritic_bronet = { width = 512, blocks = 2 }\nweight_decay = 1e-4\n",
    },
];

/// The preset called `name`, or an error listing the allowed names.
pub fn find(name: &str) -> Result<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name).ok_or_else(|| {
        let names: Vec<_> = PRESETS.iter().map(|p| format!("{:?}", p.name)).collect();
        anyhow!(
            "invalid config: `preset` = {name:?}; allowed: {}",
            names.join(", ")
        )
    })
}

impl Preset {
    /// The fragment as a table.
    pub fn table(&self) -> Table {
        toml::from_str(self.toml).expect("presets are valid TOML")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RunConfig;
    use dac_core::config::{
        CopySchedule, HIGH_REPLAY_COPY_STEPS, OptimisticInit, PAPER_RESET_STEPS,
        RELEASED_RESET_STEPS, ResetInit,
    };

    fn preset(name: &str) -> RunConfig {
        let o = [("preset".to_string(), toml::Value::String(name.into()))];
        RunConfig::resolve(None, &o).unwrap()
    }

    #[test]
    fn every_preset_resolves_to_a_valid_config_of_its_algorithm() {
        for p in PRESETS {
            let c = preset(p.name);
            assert_eq!(c.algo, p.algo, "{}", p.name);
            assert_eq!(c.preset.as_deref(), Some(p.name));
            // The resolved config round-trips through its own TOML.
            assert_eq!(RunConfig::resolve(Some(&c.to_toml()), &[]).unwrap(), c);
        }
    }

    #[test]
    fn high_replay_presets_hold_the_papers_lists() {
        for name in ["sr-sac", "sr-dac", "sr-oac", "sr-top"] {
            let c = preset(name);
            assert_eq!(c.trainer.replay_ratio, 15);
            assert_eq!(c.trainer.reset_steps, PAPER_RESET_STEPS.to_vec());
            assert_eq!(c.trainer.reset_init, ResetInit::Initial);
            assert_eq!(c.trainer.initial_steps, 10_000);
        }
        let d = preset("sr-dac").dac.unwrap();
        assert_eq!(
            d.copy_schedule,
            CopySchedule::AtSteps {
                steps: HIGH_REPLAY_COPY_STEPS.to_vec()
            }
        );
        let plus = preset("dac-plus");
        assert_eq!(plus.trainer.initial_steps, 25_000);
        assert_eq!(plus.common().actor_hidden, vec![256; 3]);
        assert_eq!(plus.common().critic_hidden, vec![256; 3]);
        assert_eq!(plus.trainer.reset_steps, RELEASED_RESET_STEPS.to_vec());
        assert_eq!(plus.trainer.replay_capacity, 3_000_000);
        assert_eq!(
            plus.dac.unwrap().copy_schedule,
            CopySchedule::Every { every: 20_000 }
        );
    }

    #[test]
    fn redq_preset_takes_one_actor_step_per_agent_step() {
        let c = preset("redq");
        let r = c.redq.unwrap();
        assert_eq!(r.actor_every, c.trainer.replay_ratio);
        assert_eq!((r.common.num_critics, r.target_subset), (10, 2));
        assert!(c.trainer.reset_steps.is_empty());
    }

    #[test]
    fn ablation_presets_change_their_component_only() {
        let base = dac_core::DacConfig::default();
        type Change = fn(&mut dac_core::DacConfig);
        let cases: [(&str, Change); 10] = [
            ("plus-kl", |d| d.kl_on_conservative = true),
            ("minus-pi", |d| d.single_actor = true),
            ("plus-det", |d| d.deterministic_conservative = true),
            ("minus-kl", |d| d.kl_penalty = false),
            ("minus-tau", |d| d.adjust_kl_weight = false),
            ("minus-beta", |d| d.adjust_optimism = false),
            ("minus-tau-beta", |d| {
                d.adjust_optimism = false;
                d.adjust_kl_weight = false;
            }),
            ("minus-sigma", |d| d.std_multiplier = 1.0),
            ("minus-copy", |d| d.copy_schedule = CopySchedule::Never),
            ("minus-ln", |d| d.common.critic_layer_norm = false),
        ];
        for (name, change) in cases {
            let mut want = base.clone();
            change(&mut want);
            let c = preset(name);
            assert_eq!(c.dac.unwrap(), want, "{name}");
            assert_eq!(c.trainer, dac_core::TrainerConfig::default(), "{name}");
        }
    }

    #[test]
    fn released_preset_is_the_released_code() {
        let c = preset("released");
        assert_eq!(c.trainer.reset_steps, RELEASED_RESET_STEPS.to_vec());
        assert_eq!(c.trainer.replay_capacity, 3_000_000);
        assert_eq!(
            (
                c.trainer.initial_steps,
                c.trainer.replay_ratio,
                c.trainer.total_steps
            ),
            (25_000, 15, 3_000_000)
        );
        let d = c.dac.unwrap();
        let released = dac_core::DacConfig::released_code();
        assert_eq!(d.init_optimism, released.init_optimism);
        assert_eq!(d.copy_schedule, released.copy_schedule);
        assert_eq!(d.optimistic_init, OptimisticInit::Independent);
        assert_eq!(d.common.actor_hidden, vec![256; 3]);
    }

    #[test]
    fn bro_presets_run_as_the_released_script() {
        use dac_core::config::{BRO_FAST_RESET_STEPS, BRO_RESET_STEPS, BroNetShape};
        for (name, rr, resets) in [
            ("bro", 10, BRO_RESET_STEPS.to_vec()),
            ("bro-fast", 2, BRO_FAST_RESET_STEPS.to_vec()),
        ] {
            let c = preset(name);
            assert_eq!(c.algo, Algo::Bro);
            assert_eq!(c.action_repeat, 1, "{name}");
            let t = &c.trainer;
            assert_eq!((t.replay_ratio, t.initial_steps), (rr, 2500), "{name}");
            assert_eq!((t.eval_every, t.eval_episodes), (25_000, 5), "{name}");
            assert_eq!(t.reset_steps, resets, "{name}");
            assert_eq!(t.reset_init, ResetInit::Fresh);
            let b = c.bro.unwrap();
            assert_eq!(
                b,
                dac_core::BroConfig::default(),
                "{name}: BRO's own defaults"
            );
            assert_eq!(b.common.batch_size, 128);
        }
        let d = preset("dac-bronet");
        let want = dac_core::DacConfig {
            common: dac_core::config::CommonConfig {
                critic_bronet: Some(BroNetShape::CRITIC),
                weight_decay: 1e-4,
                ..dac_core::config::CommonConfig::default()
            },
            ..dac_core::DacConfig::default()
        };
        assert_eq!(d.dac.unwrap(), want);
        assert_eq!(d.trainer, dac_core::TrainerConfig::default());
    }

    #[test]
    fn user_settings_override_a_preset_and_conflicts_are_named() {
        let o = [
            ("preset".to_string(), toml::Value::String("sr-dac".into())),
            ("trainer.replay_ratio".to_string(), toml::Value::Integer(5)),
        ];
        let c = RunConfig::resolve(None, &o).unwrap();
        assert_eq!(c.trainer.replay_ratio, 5);
        assert_eq!(c.trainer.reset_steps, PAPER_RESET_STEPS.to_vec());
        let o = [
            ("preset".to_string(), toml::Value::String("sr-dac".into())),
            ("algo".to_string(), toml::Value::String("sac".into())),
        ];
        let e = format!("{:#}", RunConfig::resolve(None, &o).unwrap_err());
        assert!(e.contains("sr-dac") && e.contains("dac"), "{e}");
        let o = [("preset".to_string(), toml::Value::String("sr-xyz".into()))];
        let e = format!("{:#}", RunConfig::resolve(None, &o).unwrap_err());
        assert!(e.contains("sr-xyz") && e.contains("\"sr-sac\""), "{e}");
    }
}
