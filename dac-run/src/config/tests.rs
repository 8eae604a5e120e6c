//! The config's unit tests: resolution, round trips, keys and errors.

use super::*;

fn ov(s: &str) -> (String, Value) {
    parse_override(s).unwrap()
}

#[test]
fn threads_take_a_count_or_auto_and_refuse_the_rest() {
    let c = RunConfig::resolve(None, &[]).unwrap();
    assert_eq!(c.threads, Threads::Auto, "auto is the default");
    assert!(c.to_toml().contains("threads = \"auto\""));
    let ov = |v: &str| vec![parse_override(&format!("threads={v}")).unwrap()];
    let c = RunConfig::resolve(None, &ov("3")).unwrap();
    assert_eq!(c.threads, Threads::Count(3));
    assert_eq!(c.threads.resolve(), 3.min(available_cores()));
    let c = RunConfig::resolve(None, &ov("\"auto\"")).unwrap();
    assert_eq!(c.threads, Threads::Auto);
    let e = format!(
        "{:#}",
        RunConfig::resolve(None, &ov("\"many\"")).unwrap_err()
    );
    assert!(e.contains("threads") && e.contains("\"auto\""), "{e}");
    let e = format!("{:#}", RunConfig::resolve(None, &ov("0")).unwrap_err());
    assert!(e.contains("threads") && e.contains(">= 1"), "{e}");
}

#[test]
fn auto_threads_divide_the_cores_among_concurrent_runs() {
    let cores = available_cores();
    assert_eq!(Threads::Auto.resolve(), cores);
    share_cores(cores * 2);
    assert_eq!(Threads::Auto.resolve(), 1, "never below one thread");
    share_cores(2);
    assert_eq!(Threads::Auto.resolve(), (cores / 2).max(1));
    assert_eq!(Threads::Count(cores).resolve(), cores, "a count is kept");
    assert_eq!(
        Threads::Count(cores + 5).resolve(),
        cores,
        "capped to the cores"
    );
    share_cores(1);
}

#[test]
fn the_key_ignores_threads_only() {
    let a = RunConfig::resolve(None, &[]).unwrap();
    let mut b = a.clone();
    b.threads = Threads::Count(4);
    assert_eq!(a.key(), b.key());
    b.trainer.seed += 1;
    assert_ne!(a.key(), b.key());
    assert_eq!(a.key().len(), 12);
}

#[test]
fn defaults_follow_dac_core() {
    let c = RunConfig::resolve(None, &[]).unwrap();
    assert_eq!(c.task, "cheetah-run");
    assert_eq!(c.algo, crate::registry::algorithms::DAC);
    assert_eq!(c.action_repeat, 2);
    assert_eq!(
        c.agent_config::<dac_core::DacConfig>().unwrap(),
        dac_core::DacConfig::default()
    );
    assert_eq!(c.trainer, TrainerConfig::default());
    // Only the algorithm's own table is written.
    assert!(!c.to_toml().contains("[sac"));
}

#[test]
fn sac_partial_common_keeps_sac_defaults() {
    let text = "algo = \"sac\"\ntask = \"pendulum\"\n[sac.common]\nbatch_size = 64\n";
    let c = RunConfig::resolve(Some(text), &[]).unwrap();
    let common = c.common();
    assert_eq!(common.batch_size, 64);
    assert!(!common.critic_layer_norm, "SAC's default has no LayerNorm");
    assert_eq!(c.action_repeat, 1);
}

#[test]
fn overrides_apply_on_top_and_round_trip() {
    let text = "task = \"pendulum\"\n[trainer]\nreplay_ratio = 15\n";
    let c = RunConfig::resolve(
        Some(text),
        &[
            ov("trainer.replay_ratio=2"),
            ov("agent.common.learning_rate=1e-4"),
            ov("dac.copy_schedule={ kind = \"every\", every = 20000 }"),
        ],
    )
    .unwrap();
    assert_eq!(c.trainer.replay_ratio, 2);
    assert_eq!(c.common().learning_rate, 1e-4);
    let again = RunConfig::resolve(Some(&c.to_toml()), &[]).unwrap();
    assert_eq!(again, c);
}

#[test]
fn changed_keys_names_each_difference() {
    let a = RunConfig::resolve(None, &[ov("task=pendulum")]).unwrap();
    let b = RunConfig::resolve(
        None,
        &[
            ov("task=pendulum"),
            ov("trainer.replay_ratio=15"),
            ov("agent.common.actor_hidden=[64, 64]"),
            ov("dac.copy_schedule={ kind = \"every\", every = 20000 }"),
        ],
    )
    .unwrap();
    assert!(changed_keys(&a, &a).is_empty());
    let keys: Vec<String> = changed_keys(&a, &b).into_iter().map(|c| c.key).collect();
    assert_eq!(
        keys,
        [
            "dac.common.actor_hidden",
            "dac.copy_schedule",
            "trainer.replay_ratio"
        ]
    );
    let c = &changed_keys(&a, &b)[2];
    assert_eq!(c.to_string(), "`trainer.replay_ratio` 3 -> 15");
}

#[test]
fn td3_config_round_trips_with_and_without_the_optional_clip() {
    for extra in [vec![], vec![ov("td3.exploration_noise_clip=0.3")]] {
        let mut o = vec![ov("algo=td3"), ov("task=pendulum")];
        o.extend(extra.clone());
        let c = RunConfig::resolve(None, &o).unwrap();
        let td3 = c.agent_config::<dac_core::Td3Config>().unwrap();
        assert_eq!(td3.exploration_noise_clip, extra.first().map(|_| 0.3));
        assert!(!c.common().critic_layer_norm);
        assert_eq!(RunConfig::resolve(Some(&c.to_toml()), &[]).unwrap(), c);
    }
    let e = RunConfig::resolve(None, &[ov("algo=td3"), ov("td3.policy_delay=0")]);
    assert!(format!("{:#}", e.unwrap_err()).contains("td3.policy_delay"));
}

#[test]
fn unknown_keys_and_bad_values_are_named() {
    let e = RunConfig::resolve(Some("[trainer]\nreplay_rato = 3\n"), &[]).unwrap_err();
    assert!(format!("{e:#}").contains("replay_rato"), "{e:#}");
    let e = RunConfig::resolve(None, &[ov("dac.common.learnin_rate=1")]).unwrap_err();
    assert!(format!("{e:#}").contains("learnin_rate"), "{e:#}");
    let e = RunConfig::resolve(None, &[ov("dac.common.discount=1.5")]).unwrap_err();
    let msg = format!("{e:#}");
    assert!(
        msg.contains("dac.common.discount") && msg.contains("(0, 1]"),
        "{msg}"
    );
    let e = RunConfig::resolve(None, &[ov("trainer.eval_every=0")]).unwrap_err();
    assert!(format!("{e:#}").contains("trainer.eval_every"), "{e:#}");
    let e = RunConfig::resolve(None, &[ov("task=cheetah-walk")]).unwrap_err();
    assert!(format!("{e:#}").contains("cheetah-run"), "{e:#}");
    let e = RunConfig::resolve(Some("algo = \"sac\"\n[dac]\ntarget_kl = 1.0\n"), &[]).unwrap_err();
    assert!(format!("{e:#}").contains("[dac]"), "{e:#}");
    let e = RunConfig::resolve(None, &[ov("dac.common.batch_size=abc")]).unwrap_err();
    let msg = format!("{e:#}");
    assert!(msg.contains("`dac.common.batch_size` = \"abc\""), "{msg}");
    let e = RunConfig::resolve(None, &[ov("agent.common.actor_hidden=64")]).unwrap_err();
    assert!(
        format!("{e:#}").contains("dac.common.actor_hidden"),
        "{e:#}"
    );
    let e = RunConfig::resolve(None, &[ov("backend=tpu")]).unwrap_err();
    assert!(format!("{e:#}").contains("tpu"), "{e:#}");
}

#[test]
fn tensorboard_is_on_by_default_and_a_boolean() {
    let c = RunConfig::resolve(None, &[]).unwrap();
    assert!(c.tensorboard);
    // The default is left out of config.toml: a run keeping it has the
    // config (and the sweep key) it had before the key existed.
    assert!(!c.to_toml().contains("tensorboard"), "{}", c.to_toml());
    let off = RunConfig::resolve(None, &[ov("tensorboard=false")]).unwrap();
    assert!(!off.tensorboard);
    assert!(off.to_toml().contains("tensorboard = false"));
    assert_eq!(RunConfig::resolve(Some(&off.to_toml()), &[]).unwrap(), off);
    let file = "tensorboard = false\n[trainer]\nseed = 3\n";
    let c = RunConfig::resolve(Some(file), &[]).unwrap();
    assert!(!c.tensorboard && c.trainer.seed == 3);
    let c = RunConfig::resolve(Some(file), &[ov("tensorboard=true")]).unwrap();
    assert!(c.tensorboard);
    let e = format!(
        "{:#}",
        RunConfig::resolve(Some("tensorboard = 1\n"), &[]).unwrap_err()
    );
    assert!(
        e.contains("`tensorboard` = 1; allowed: true or false"),
        "{e}"
    );
    let e = format!(
        "{:#}",
        RunConfig::resolve(None, &[ov("tensorboard=yes")]).unwrap_err()
    );
    assert!(
        e.contains("`tensorboard` = \"yes\"") && e.contains("boolean"),
        "{e}"
    );
    // The file's other keys are still checked.
    let e = format!(
        "{:#}",
        RunConfig::resolve(Some("tensorboard = true\nbogus = 1\n"), &[]).unwrap_err()
    );
    assert!(e.contains("unknown field `bogus`"), "{e}");
}
