//! The built-in algorithms, one file each: its registry entry (name,
//! defaults, presets) and nothing else; the agents are dac-core's.
//! Adding one: a new file here with its [`Entry`](crate::registry::algorithm::Entry)
//! and its line in the `builtin!` list below (docs/architecture.md).

use crate::registry::algorithm::Algo;

/// Declares each algorithm's module, re-exports its entry, and lists the
/// entries in [`BUILTIN`]: one line per algorithm.
macro_rules! builtin {
    ($($module:ident :: $entry:ident),* $(,)?) => {
        $(
            mod $module;
            pub use $module::$entry;
        )*
        /// Every built-in algorithm, in the order `dac --help` and errors
        /// list them.
        pub const BUILTIN: &[Algo] = &[$($entry),*];
    };
}

builtin! {
    dac::DAC,
    sac::SAC,
    td3::TD3,
    redq::REDQ,
    oac::OAC,
    top::TOP,
    bro::BRO,
    crossq::CROSSQ,
    simbav2::SIMBAV2,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RunConfig;
    use crate::registry;
    use dac_core::config::{
        HIGH_REPLAY_COPY_STEPS, PAPER_RESET_STEPS, RELEASED_RESET_STEPS, ResetInit,
    };
    use dac_core::{CopySchedule, OptimisticInit};

    fn preset(name: &str) -> RunConfig {
        let o = [("preset".to_string(), toml::Value::String(name.into()))];
        RunConfig::resolve(None, &o).unwrap()
    }

    #[test]
    fn every_preset_resolves_to_a_valid_config_of_its_algorithm() {
        for (algo, p) in registry::current().presets() {
            let c = preset(p.name);
            assert_eq!(c.algo, algo, "{}", p.name);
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
            assert_eq!(c.trainer.reset_init, ResetInit::Rerun);
            assert_eq!(c.trainer.initial_steps, 10_000);
        }
        let d = preset("sr-dac")
            .agent_config::<dac_core::DacConfig>()
            .unwrap();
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
            plus.agent_config::<dac_core::DacConfig>()
                .unwrap()
                .copy_schedule,
            CopySchedule::Every { every: 20_000 }
        );
    }

    #[test]
    fn redq_preset_takes_one_actor_step_per_agent_step() {
        let c = preset("redq");
        let r = c.agent_config::<dac_core::RedqConfig>().unwrap();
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
            assert_eq!(
                c.agent_config::<dac_core::DacConfig>().unwrap(),
                want,
                "{name}"
            );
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
        let d = c.agent_config::<dac_core::DacConfig>().unwrap();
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
            assert_eq!(c.algo, BRO);
            assert_eq!(c.action_repeat, 1, "{name}");
            let t = &c.trainer;
            assert_eq!((t.replay_ratio, t.initial_steps), (rr, 2500), "{name}");
            assert_eq!((t.eval_every, t.eval_episodes), (25_000, 5), "{name}");
            assert_eq!(t.reset_steps, resets, "{name}");
            assert_eq!(t.reset_init, ResetInit::Rerun);
            let b = c.agent_config::<dac_core::BroConfig>().unwrap();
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
        assert_eq!(d.agent_config::<dac_core::DacConfig>().unwrap(), want);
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
