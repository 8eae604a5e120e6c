//! `dac train --algo` and `--preset`: the docs/cli.md commands in a tiny
//! version. Every algorithm trains from the CLI; a preset's settings reach
//! the run's `config.toml` (and so the run), flags override them, and a
//! wrong name or a conflicting `--algo` is refused with the allowed values.

use std::fs;
use std::path::PathBuf;
use std::process::{Command, Output};

fn dac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dac"))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-cli-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

/// The docs' `dac train --preset sr-sac ...` and `--preset sr-dac`, on the
/// pendulum with tiny networks and a reset inside the run (at step 300, an
/// evaluation step), next to the same run without the reset: the reset
/// step's evaluation is the pre-reset agent's (the released loop resets
/// after the step's updates and evaluation), so it equals the run without
/// the reset, and the next evaluation differs.
#[test]
fn high_replay_presets_train_with_resets() {
    for (preset, algo) in [("sr-sac", "sac"), ("sr-dac", "dac")] {
        let run = |resets: &str| {
            let dir = scratch(&format!("{preset}-{}", resets.len()));
            let d = dir.display().to_string();
            let set = format!("trainer.reset_steps={resets}");
            let out = dac(&[
                "train",
                "--task",
                "pendulum",
                "--preset",
                preset,
                "--steps",
                "500",
                "--initial-steps",
                "100",
                "--eval-every",
                "100",
                "--eval-episodes",
                "1",
                "--hidden",
                "16,16",
                "--batch-size",
                "32",
                "--set",
                &set,
                "--plain",
                "--run-dir",
                &d,
            ]);
            assert!(out.status.success(), "{}", text(&out));
            assert!(
                text(&out).contains(&format!("training {algo}")),
                "{}",
                text(&out)
            );
            let config = fs::read_to_string(dir.join("config.toml")).unwrap();
            assert!(
                config.contains(&format!("preset = \"{preset}\"")),
                "{config}"
            );
            assert!(config.contains("replay_ratio = 15"), "{config}");
            assert!(
                config.contains(&format!("reset_steps = {resets}")),
                "{config}"
            );
            let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
            // 400 learning steps at replay ratio 15, with or without a reset.
            assert!(summary.contains("\"updates\": 6000"), "{summary}");
            let evals = fs::read_to_string(dir.join("eval.csv")).unwrap();
            let _ = fs::remove_dir_all(&dir);
            evals
                .lines()
                .skip(1)
                .map(|l| {
                    let (step, rest) = l.split_once(',').unwrap();
                    (step.parse::<u64>().unwrap(), rest.to_string())
                })
                .collect::<Vec<_>>()
        };
        let with = run("[300]");
        let without = run("[]");
        let at = |evals: &[(u64, String)], step: u64| {
            evals.iter().find(|e| e.0 == step).unwrap().1.clone()
        };
        assert_eq!(at(&with, 300), at(&without, 300), "{preset}: step 300");
        assert_ne!(at(&with, 400), at(&without, 400), "{preset}: step 400");
    }
}

#[test]
fn bad_presets_are_refused_with_the_allowed_values() {
    let out = dac(&["train", "--task", "pendulum", "--preset", "sr-foo"]);
    assert!(!out.status.success());
    let t = text(&out);
    assert!(
        t.contains("`preset` = \"sr-foo\"") && t.contains("\"sr-dac\""),
        "{t}"
    );
    let out = dac(&[
        "train", "--task", "pendulum", "--algo", "sac", "--preset", "sr-dac",
    ]);
    assert!(!out.status.success());
    let t = text(&out);
    assert!(t.contains("\"sr-dac\" is for `algo` = \"dac\""), "{t}");
}

/// `dac train --task pendulum --algo td3 ...` and the other algorithms.
#[test]
fn every_algorithm_trains_from_the_cli() {
    for algo in ["dac", "sac", "td3", "redq", "oac", "top", "crossq"] {
        // BRO (BroNets, not --hidden): bro_and_its_presets_train_on_a_dmc_task.
        let dir = scratch(&format!("algo-{algo}"));
        let d = dir.display().to_string();
        let out = dac(&[
            "train",
            "--task",
            "pendulum",
            "--algo",
            algo,
            "--steps",
            "400",
            "--initial-steps",
            "100",
            "--eval-every",
            "200",
            "--eval-episodes",
            "1",
            "--hidden",
            "16,16",
            "--batch-size",
            "32",
            "--plain",
            "--run-dir",
            &d,
        ]);
        assert!(out.status.success(), "{}", text(&out));
        let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
        assert!(
            summary.contains(&format!("\"algo\": \"{algo}\"")),
            "{summary}"
        );
        assert!(summary.contains("\"complete\": true"), "{summary}");
        let _ = fs::remove_dir_all(&dir);
    }
    let out = dac(&["train", "--task", "pendulum", "--algo", "ddpg"]);
    assert!(!out.status.success());
    assert!(text(&out).contains("td3"), "{}", text(&out));
}

/// `dac train --algo bro` and the presets `bro`, `bro-fast` and
/// `dac-bronet` (docs/cli.md) on a DMC task, with tiny BroNets and a reset
/// inside the run: the preset's replay ratio and action repeat reach the
/// run (its update count), and `--hidden` on a BroNet is refused.
// One table of (flags, algorithm, updates), each trained and checked alike, then one refusal.
#[test]
fn bro_and_its_presets_train_on_a_dmc_task() {
    let shape = "{ width = 16, blocks = 1 }";
    let critic = format!("agent.common.critic_bronet={shape}");
    let actor = format!("agent.common.actor_bronet={shape}");
    let shift = format!("agent.optimistic_bronet={shape}");
    // (flags, algo, updates: 300 learning steps times the replay ratio)
    let cases: [(&[&str], &str, u64); 4] = [
        (&["--algo", "bro"], "bro", 3 * 300),
        (&["--preset", "bro"], "bro", 10 * 300),
        (&["--preset", "bro-fast"], "bro", 2 * 300),
        (&["--preset", "dac-bronet"], "dac", 3 * 300),
    ];
    for (flags, algo, updates) in cases {
        let dir = scratch(&format!("bro-{}", flags[1]));
        let d = dir.display().to_string();
        let mut args = vec![
            "train",
            "--task",
            "cartpole-swingup",
            "--steps",
            "400",
            "--initial-steps",
            "100",
            "--eval-every",
            "400",
            "--eval-episodes",
            "1",
            "--batch-size",
            "16",
            "--set",
            &critic,
            "--set",
            "trainer.reset_steps=[300]",
            "--plain",
            "--run-dir",
            &d,
        ];
        args.extend_from_slice(flags);
        if algo == "bro" {
            args.extend([
                "--set",
                &actor,
                "--set",
                &shift,
                "--set",
                "agent.quantiles=5",
            ]);
        }
        let out = dac(&args);
        assert!(out.status.success(), "{flags:?}: {}", text(&out));
        let config = fs::read_to_string(dir.join("config.toml")).unwrap();
        if flags[1] != "dac-bronet" {
            assert!(config.contains("action_repeat = 1"), "{config}");
            assert!(config.contains("weight_decay = 0.0001"), "{config}");
        }
        let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
        assert!(
            summary.contains(&format!("\"algo\": \"{algo}\"")),
            "{summary}"
        );
        assert!(
            summary.contains(&format!("\"updates\": {updates}")),
            "{flags:?}: {summary}"
        );
        let _ = fs::remove_dir_all(&dir);
    }
    let out = dac(&[
        "train",
        "--task",
        "pendulum",
        "--preset",
        "bro",
        "--hidden",
        "16,16",
        "--dry-run",
    ]);
    assert!(!out.status.success());
    let t = text(&out);
    assert!(
        t.contains("`bro.common.critic_hidden` has no effect") && t.contains("critic_bronet"),
        "{t}"
    );
}

/// The presets `crossq` and `dac-crossq` (docs/cli.md) on a DMC task with
/// small networks: replay ratio 1 (the update count), action repeat 1, and
/// DAC's optimistic actor only in `dac-crossq` (its metrics).
#[test]
fn crossq_and_dac_crossq_train_on_a_dmc_task() {
    for (preset, optimistic) in [("crossq", false), ("dac-crossq", true)] {
        let dir = scratch(&format!("crossq-{preset}"));
        let d = dir.display().to_string();
        let out = dac(&[
            "train",
            "--task",
            "cartpole-swingup",
            "--preset",
            preset,
            "--steps",
            "400",
            "--initial-steps",
            "100",
            "--eval-every",
            "400",
            "--eval-episodes",
            "1",
            "--hidden",
            "16,16",
            "--batch-size",
            "16",
            "--set",
            "metrics_every=100",
            "--plain",
            "--run-dir",
            &d,
        ]);
        assert!(out.status.success(), "{preset}: {}", text(&out));
        let config = fs::read_to_string(dir.join("config.toml")).unwrap();
        assert!(config.contains("action_repeat = 1"), "{config}");
        let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
        assert!(summary.contains("\"algo\": \"crossq\""), "{summary}");
        assert!(summary.contains("\"updates\": 300"), "{preset}: {summary}");
        let metrics = fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        assert_eq!(
            metrics.contains("beta_ub"),
            optimistic,
            "{preset}: {metrics}"
        );
        let _ = fs::remove_dir_all(&dir);
    }
}

/// `dac train --algo simbav2` on a DMC task with small networks at two
/// updates per agent step, then `--preset simbav2` (its normalisers in the
/// agent file); `--hidden`, which SimbaV2's own sizes replace, is refused
/// by name.
#[test]
fn simbav2_trains_on_a_dmc_task() {
    let dir = scratch("simbav2");
    let d = dir.display().to_string();
    let args = [
        "train",
        "--task",
        "cartpole-swingup",
        "--algo",
        "simbav2",
        "--steps",
        "400",
        "--initial-steps",
        "100",
        "--eval-every",
        "400",
        "--eval-episodes",
        "1",
        "--replay-ratio",
        "2",
        "--batch-size",
        "16",
        "--set",
        "agent.actor.hidden=8",
        "--set",
        "agent.critic.hidden=16",
        "--set",
        "agent.bins=11",
        "--plain",
        "--run-dir",
        &d,
    ];
    let out = dac(&args);
    assert!(out.status.success(), "{}", text(&out));
    let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(summary.contains("\"algo\": \"simbav2\""), "{summary}");
    assert!(summary.contains("\"updates\": 600"), "{summary}");
    let _ = fs::remove_dir_all(&dir);
    let out = dac(&[
        "train", "--task", "pendulum", "--algo", "simbav2", "--hidden", "16,16",
    ]);
    assert!(!out.status.success());
    assert!(text(&out).contains("common.actor_hidden"), "{}", text(&out));
}

/// The preset `dac-simbav2` trains with DAC's optimistic actor (its
/// metrics) on two critics.
#[test]
fn dac_simbav2_trains_on_a_dmc_task() {
    let dir = scratch("dac-simbav2");
    let d = dir.display().to_string();
    let out = dac(&[
        "train",
        "--task",
        "cartpole-swingup",
        "--preset",
        "dac-simbav2",
        "--steps",
        "300",
        "--initial-steps",
        "100",
        "--eval-every",
        "300",
        "--eval-episodes",
        "1",
        "--batch-size",
        "16",
        "--set",
        "agent.actor.hidden=8",
        "--set",
        "agent.critic.hidden=16",
        "--set",
        "agent.bins=11",
        "--set",
        "metrics_every=100",
        "--plain",
        "--run-dir",
        &d,
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let metrics = fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    assert!(metrics.contains("beta_ub"), "{metrics}");
    let config = fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(config.contains("clipped_double_q = true"), "{config}");
    let _ = fs::remove_dir_all(&dir);
}
