//! `examples/custom_algorithm.rs` end to end: an algorithm defined outside
//! the workspace's crates (SAC with a Huber critic loss), registered in the
//! runner's registry, gets the whole run machinery. Its runner knows it and
//! the plain `dac` binary does not; its config table and preset resolve and
//! a bad value is named; its threshold reaches the update (at a threshold
//! no TD error reaches, the Huber loss is half of SAC's squared error on
//! the same first batch, and a tight threshold changes it); it trains, is
//! killed with SIGKILL and resumes to the same bytes as an uninterrupted
//! run; and a sweep file sweeps it beside SAC, with `aggregate` over both.

mod example_bin;
mod runner_bin;

use std::fs;
use std::path::Path;
use std::process::Command;

use example_bin::example;
use runner_bin::{kill_resume_matches, ok, scratch};

fn runner() -> Command {
    let bin = example("custom_algorithm");
    assert!(bin.exists(), "{} not built", bin.display());
    Command::new(bin)
}

/// A tiny pendulum run of `algo` (the run directory follows).
fn train_args(algo: &str, steps: &str, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "train",
        "--algo",
        algo,
        "--task",
        "pendulum",
        "--steps",
        steps,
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
        "10",
        "--threads",
        "1",
        "--seed",
        "3",
        "--plain",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    args.push("--run-dir".into());
    args
}

/// The critic loss of the first record of `run`'s metrics.jsonl.
fn first_critic_loss(run: &Path) -> f64 {
    let text = fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let line = text.lines().next().expect("a metrics record");
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    v["critic_loss"]
        .as_f64()
        .unwrap_or_else(|| panic!("{line}"))
}

#[test]
fn a_registered_algorithm_is_known_to_its_runner_only() {
    let dry = [
        "train",
        "--algo",
        "huber-sac",
        "--task",
        "pendulum",
        "--dry-run",
    ];
    let text = ok(runner().args(dry).output().unwrap());
    assert!(text.contains("would train huber-sac on pendulum"), "{text}");
    // The stock binary does not know it, and lists what it knows.
    let out = Command::new(example("../dac")).args(dry).output().unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("huber-sac") && e.contains("possible values: dac, sac"),
        "{e}"
    );
    // Its own field's bad value is named, with what is allowed.
    let out = runner()
        .args(dry)
        .args(["--set", "agent.huber_delta=-1.0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("huber_delta") && e.contains("a finite number > 0"),
        "{e}"
    );
}

#[test]
fn its_threshold_and_preset_reach_the_update() {
    let root = scratch("algo-loss");
    let run = |name: &str, algo: &str, extra: &[&str]| {
        let dir = root.join(name);
        ok(runner()
            .args(train_args(algo, "300", extra))
            .arg(&dir)
            .output()
            .unwrap());
        dir
    };
    let sac = first_critic_loss(&run("sac", "sac", &[]));
    let wide = run("wide", "huber-sac", &["--set", "agent.huber_delta=1e9"]);
    let huber = first_critic_loss(&wide);
    // Same seed, same initial networks and noise: a threshold no error
    // reaches leaves d^2 / 2, half of SAC's d^2.
    assert!(
        (huber - 0.5 * sac).abs() <= 1e-5 * sac.abs(),
        "huber {huber}, sac {sac}"
    );
    let tight = run("tight", "huber-sac", &["--preset", "huber-sac-tight"]);
    let config = fs::read_to_string(tight.join("config.toml")).unwrap();
    assert!(config.contains("huber_delta = 0.1"), "{config}");
    let clipped = first_critic_loss(&tight);
    assert!(clipped < huber, "delta 0.1: {clipped}, delta 1e9: {huber}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_registered_algorithm_trains_is_killed_resumes_exactly() {
    let root = scratch("algo-resume");
    let text = kill_resume_matches(runner, &train_args("huber-sac", "2500", &[]), &root);
    assert!(
        text.contains("resuming huber-sac on pendulum at step"),
        "{text}"
    );
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_registered_algorithm_is_swept_and_aggregated() {
    let root = scratch("algo-sweep");
    let file = root.join("huber.toml");
    fs::write(
        &file,
        format!(
            "out = {:?}\n[base]\ntrainer.total_steps = 300\n\
             trainer.initial_steps = 100\ntrainer.eval_every = 100\n\
             trainer.eval_episodes = 1\nthreads = 1\n\
             agent.common.actor_hidden = [16, 16]\nagent.common.critic_hidden = [16, 16]\n\
             agent.common.batch_size = 16\n[axes]\nalgo = [\"huber-sac\", \"sac\"]\n\
             task = [\"pendulum\"]\nseed = 2\n",
            root.join("runs").display().to_string()
        ),
    )
    .unwrap();
    let f = file.to_str().unwrap();
    let plan = ok(runner().args(["sweep", "plan", f]).output().unwrap());
    assert!(plan.contains("4 cells"), "{plan}");
    ok(runner().args(["sweep", "run", f]).output().unwrap());
    let status = ok(runner().args(["sweep", "status", f]).output().unwrap());
    let complete = status.lines().find(|l| l.starts_with("complete"));
    assert_eq!(
        complete.map(|l| l.split_whitespace().collect::<Vec<_>>()),
        Some(vec!["complete", "4:", "0-3"]),
        "{status}"
    );
    let out = root.join("agg");
    let agg = ok(runner()
        .args(["aggregate", f, "--normalizer", "1000", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    for arm in ["huber-sac", "sac"] {
        assert!(
            agg.contains(&format!("{arm}: max average performance")),
            "{agg}"
        );
    }
    fs::remove_dir_all(&root).unwrap();
}
