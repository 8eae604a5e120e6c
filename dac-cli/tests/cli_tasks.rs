//! Every DMC task trains through the CLI's run builder, `dac tasks` lists
//! them all with their paper sets, and a task variant given to `dac train`
//! is recorded in the run's config. Needs the DMC models
//! (`scripts/fetch-dmc-models.sh`).

use std::path::PathBuf;
use std::process::Command;

use dac_run::build::make_trainer;
use dac_run::config::RunConfig;
use toml::Value;

fn dac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dac"))
}

fn ov(key: &str, v: Value) -> (String, Value) {
    (key.to_string(), v)
}

#[test]
fn every_dmc_task_trains_a_few_steps() {
    for t in dac_env::TASKS {
        let config = RunConfig::resolve(
            None,
            &[
                ov("task", Value::String(t.name.into())),
                ov("trainer.total_steps", Value::Integer(24)),
                ov("trainer.initial_steps", Value::Integer(16)),
                ov("trainer.replay_ratio", Value::Integer(1)),
                ov("trainer.eval_every", Value::Integer(1_000_000)),
                ov("dac.common.batch_size", Value::Integer(8)),
                ov(
                    "dac.common.actor_hidden",
                    Value::Array(vec![Value::Integer(16)]),
                ),
                ov(
                    "dac.common.critic_hidden",
                    Value::Array(vec![Value::Integer(16)]),
                ),
            ],
        )
        .unwrap_or_else(|e| panic!("{}: {e:#}", t.name));
        let mut trainer = make_trainer(&config).unwrap_or_else(|e| panic!("{}: {e:#}", t.name));
        trainer
            .run(&mut ())
            .unwrap_or_else(|e| panic!("{}: {e}", t.name));
        assert_eq!(trainer.step_count(), 24, "{}", t.name);
    }
}

#[test]
fn dac_tasks_lists_every_task_with_its_paper_set() {
    let out = dac().arg("tasks").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for t in dac_env::TASKS {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(t.name))
            .unwrap_or_else(|| panic!("{} missing from {text}", t.name));
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cols[1], t.obs_dim.to_string(), "{line}");
        assert_eq!(cols[2], t.action_dim.to_string(), "{line}");
        assert!(line.ends_with(&t.sets_label()), "{line}");
    }
    assert!(text.contains("cartpole-swingup_sparse        5       1  Table 2, Table 3"));
    assert!(text.contains("dog-run                      223      38  dog"));
    assert!(text.contains("alias: cup-catch = ball_in_cup-catch"));
    assert!(text.contains("reward_scale, reward_noise"));
}

#[test]
fn a_variant_trains_and_is_recorded_in_the_config() {
    let dir: PathBuf = std::env::temp_dir().join(format!("dac-cli-variant-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let task = "cup-catch@reward_scale=10,reward_noise=0.5";
    let out = dac()
        .args([
            "train",
            "--task",
            task,
            "--steps",
            "40",
            "--initial-steps",
            "20",
            "--eval-every",
            "1000000",
            "--hidden",
            "16,16",
            "--batch-size",
            "8",
            "--plain",
            "--run-dir",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(config.contains(&format!("task = \"{task}\"")), "{config}");
    // A bad key is refused before training, naming the key and the allowed ones.
    let out = dac()
        .args(["train", "--task", "cheetah-run@reward_scal=10", "--run-dir"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("reward_scal") && err.contains("reward_scale, reward_noise"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sweep_task_sets_are_the_paper_sets() {
    use dac_env::{PaperSet, tasks_in};
    use dac_run::sweep::task_set;
    let sorted = |s: &[&'static str]| {
        let mut v = s.to_vec();
        v.sort();
        v
    };
    for (name, set) in [
        ("all-dmc", PaperSet::Table2),
        ("table3", PaperSet::Table3),
        ("dog", PaperSet::Dog),
    ] {
        assert_eq!(
            sorted(task_set(name).unwrap()),
            sorted(&tasks_in(set)),
            "{name}"
        );
    }
    assert!(task_set("cheetah-run").is_none());
}
