//! `examples/custom_runner.rs` end to end: a user's environment registered
//! in the runner's registry gets the whole run machinery. It is listed by
//! `tasks`, trained into a run directory, killed with SIGKILL and resumed to
//! the same bytes as an uninterrupted run, and swept through a sweep file,
//! with `sweep status` and `aggregate` over the result; the plain `dac`
//! binary does not know the task.

mod example_bin;
mod runner_bin;

use std::fs;
use std::process::Command;

use example_bin::example;
use runner_bin::{kill_resume_matches, ok, scratch};

fn runner() -> Command {
    let bin = example("custom_runner");
    assert!(bin.exists(), "{} not built", bin.display());
    Command::new(bin)
}

/// A small run on the user's task, long enough to be killed mid-run
/// (the run directory follows).
fn train_args() -> Vec<String> {
    [
        "train",
        "--task",
        "point-mass",
        "--steps",
        "2500",
        "--initial-steps",
        "200",
        "--eval-every",
        "500",
        "--eval-episodes",
        "1",
        "--hidden",
        "16,16",
        "--batch-size",
        "16",
        "--checkpoint-every",
        "150",
        "--metrics-every",
        "20",
        "--threads",
        "1",
        "--plain",
        "--run-dir",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn a_registered_env_is_listed_and_unknown_to_plain_dac() {
    let text = ok(runner().arg("tasks").output().unwrap());
    let line = text
        .lines()
        .find(|l| l.starts_with("point-mass"))
        .unwrap_or_else(|| panic!("point-mass not listed:\n{text}"));
    let cols: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(&cols[1..3], ["2", "1"], "{line}");
    // The same config in the stock binary: the task is not known there.
    let dac = example("../dac");
    let out = Command::new(dac)
        .args(["train", "--task", "point-mass", "--dry-run"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("`task` = \"point-mass\""), "{e}");
}

#[test]
fn a_registered_env_trains_is_killed_resumes_exactly() {
    let root = scratch("resume");
    // Checkpoints every 150 steps, episodes of 100: the kill lands
    // mid-episode and the resume needs the env's snapshot.
    let text = kill_resume_matches(runner, &train_args(), &root);
    assert!(
        text.contains("resuming dac on point-mass at step"),
        "{text}"
    );
    let config = fs::read_to_string(root.join("whole/config.toml")).unwrap();
    assert!(config.contains("task = \"point-mass\""), "{config}");
    // Not a DMC task: no action repeat by default.
    assert!(config.contains("action_repeat = 1"), "{config}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_registered_env_is_swept_and_aggregated() {
    let root = scratch("sweep");
    let file = root.join("point-mass.toml");
    let out = root.join("runs");
    fs::write(
        &file,
        format!(
            "out = {:?}\n[base]\ntrainer.total_steps = 300\ntrainer.initial_steps = 100\n\
             trainer.eval_every = 100\ntrainer.eval_episodes = 1\nthreads = 1\n\
             agent.common.actor_hidden = [16, 16]\nagent.common.critic_hidden = [16, 16]\n\
             agent.common.batch_size = 16\n[axes]\nalgo = [\"dac\", \"sac\"]\n\
             task = [\"point-mass\"]\nseed = 2\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    let plan = ok(runner()
        .args(["sweep", "plan", file.to_str().unwrap()])
        .output()
        .unwrap());
    assert!(plan.contains("4 cells"), "{plan}");
    ok(runner()
        .args(["sweep", "run", file.to_str().unwrap()])
        .output()
        .unwrap());
    let status = ok(runner()
        .args(["sweep", "status", file.to_str().unwrap()])
        .output()
        .unwrap());
    let complete = status.lines().find(|l| l.starts_with("complete"));
    assert_eq!(
        complete.map(|l| l.split_whitespace().collect::<Vec<_>>()),
        Some(vec!["complete", "4:", "0-3"]),
        "{status}"
    );
    let agg = ok(runner()
        .args([
            "aggregate",
            file.to_str().unwrap(),
            "--normalizer",
            "100",
            "--out",
            root.join("agg").to_str().unwrap(),
        ])
        .output()
        .unwrap());
    for arm in ["dac", "sac"] {
        assert!(
            agg.contains(&format!("{arm}: max average performance")),
            "{agg}"
        );
    }
    assert!(agg.contains("(2 runs, 1 tasks"), "{agg}");
    fs::remove_dir_all(&root).unwrap();
}
