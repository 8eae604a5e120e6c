//! What a run does is what it says: no silent no-op runs (a warm-up that
//! fills the run is refused, every run ends with an evaluation), resumes
//! check the config, `dac resume --steps` extends a run exactly.

mod common;

use std::fs;
use std::path::Path;

use common::*;

fn train(dir: &Path, extra: &[&str]) -> String {
    ok(dac()
        .arg("train")
        .args(TINY)
        .args(["--plain", "--run-dir"])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap())
}

#[test]
fn a_run_ends_with_an_evaluation_and_a_warm_up_filling_it_is_refused() {
    let root = scratch("noop");
    let dir = root.join("r");
    // eval_every beyond the run: still one evaluation, at the last step.
    let text = train(&dir, &["--steps", "500", "--eval-every", "10000"]);
    let eval = fs::read_to_string(dir.join("eval.csv")).unwrap();
    let rows: Vec<&str> = eval.lines().skip(1).collect();
    assert_eq!(rows.len(), 1, "{eval}");
    assert!(rows[0].starts_with("500,"), "{eval}");
    assert!(!text.contains("NaN"), "{text}");

    let none = root.join("none");
    let e = fails(
        dac()
            .arg("train")
            .args(TINY)
            .args(["--steps", "5000", "--initial-steps", "10000", "--run-dir"])
            .arg(&none)
            .output()
            .unwrap(),
    );
    assert!(
        e.contains("trainer.initial_steps") && e.contains("10000") && e.contains("5000"),
        "{e}"
    );
    assert!(!none.exists(), "a refused run left a directory");
    fs::remove_dir_all(&root).unwrap();
}

const FILES: [&str; 4] = [
    "agent.safetensors",
    "eval.csv",
    "metrics.jsonl",
    "episodes.csv",
];

#[test]
fn resume_steps_extends_a_finished_run_exactly_and_refuses_changed_configs() {
    let root = scratch("extend");
    let keep = ["--set", "keep_checkpoint=true", "--replay-ratio", "2"];
    // Extended 1000 -> 1400 steps equals a 1400-step run: the replay ring
    // has the configured capacity, not the first total_steps.
    let whole = root.join("whole");
    train(&whole, &[&["--steps", "1400"][..], &keep].concat());
    let ext = root.join("ext");
    train(&ext, &[&["--steps", "1000"][..], &keep].concat());
    // A changed hyperparameter is refused, naming it.
    let cfg = fs::read_to_string(ext.join("config.toml")).unwrap();
    assert!(cfg.contains("replay_ratio = 2"), "{cfg}");
    assert!(cfg.contains("threads = \"auto\""), "{cfg}");
    fs::write(
        ext.join("config.toml"),
        cfg.replace("replay_ratio = 2", "replay_ratio = 3")
            .replace("threads = \"auto\"", "threads = 2"),
    )
    .unwrap();
    let e = fails(
        dac()
            .arg("resume")
            .arg(&ext)
            .args(["--steps", "1400"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("`trainer.replay_ratio` 2 -> 3"), "{e}");
    assert!(!e.contains("`threads`"), "threads may change: {e}");
    fs::write(ext.join("config.toml"), &cfg).unwrap();
    let e = fails(dac().arg("resume").arg(&ext).output().unwrap());
    assert!(
        e.contains("already complete") && e.contains("--steps"),
        "{e}"
    );
    let e = fails(
        dac()
            .arg("resume")
            .arg(&ext)
            .args(["--steps", "900"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("can only be extended"), "{e}");
    ok(dac()
        .arg("resume")
        .arg(&ext)
        .args(["--steps", "1400", "--plain"])
        .output()
        .unwrap());
    for f in FILES {
        assert!(
            fs::read(whole.join(f)).unwrap() == fs::read(ext.join(f)).unwrap(),
            "{f} differs between the extended and the straight run"
        );
    }
    let cfg = fs::read_to_string(ext.join("config.toml")).unwrap();
    assert!(cfg.contains("total_steps = 1400"), "{cfg}");

    // Without its checkpoint a finished run cannot be extended; it says why.
    let gone = root.join("gone");
    train(&gone, &["--steps", "400"]);
    let e = fails(
        dac()
            .arg("resume")
            .arg(&gone)
            .args(["--steps", "800"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("without keeping its checkpoint"), "{e}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn logs_have_headers_and_each_algorithm_its_own_metrics() {
    let root = scratch("logs");
    for algo in ["sac", "dac"] {
        let dir = root.join(algo);
        train(&dir, &["--steps", "400", "--algo", algo]);
        let episodes = fs::read_to_string(dir.join("episodes.csv")).unwrap();
        assert!(episodes.starts_with("step,return\n200,"), "{episodes}");
        let metrics = fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
        let first = metrics.lines().next().unwrap();
        let keys: Vec<String> =
            serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(first)
                .unwrap()
                .into_iter()
                .map(|(k, v)| {
                    assert!(!v.is_null(), "{k} is null: {first}");
                    k
                })
                .collect();
        let own: &[&str] = if algo == "sac" {
            &["alpha", "entropy"]
        } else {
            &[
                "alpha",
                "beta_ub",
                "entropy",
                "kl",
                "kl_per_dim",
                "optimistic_loss",
                "tau",
            ]
        };
        let mut want = vec![
            "actor_loss",
            "critic_loss",
            "q_mean",
            "q_spread",
            "step",
            "update",
        ];
        want.extend(own);
        want.sort();
        assert_eq!(keys, want, "{first}");
    }
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn every_resume_is_counted_even_when_killed_before_a_checkpoint() {
    let root = scratch("resumes");
    let dir = root.join("r");
    let mut first = spawn_long_run(&dir, &["--checkpoint-every", "200"]);
    wait_for("a checkpoint", || {
        dir.join("checkpoint.safetensors").exists()
    });
    first.kill().unwrap();
    first.wait().unwrap();
    // No further checkpoint: only the resume itself can record the count.
    let cfg = fs::read_to_string(dir.join("config.toml")).unwrap();
    fs::write(
        dir.join("config.toml"),
        cfg.replace("checkpoint_every = 200", "checkpoint_every = 0"),
    )
    .unwrap();
    for k in 1..=3 {
        let mut r = dac()
            .arg("resume")
            .arg(&dir)
            .arg("--plain")
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        wait_for(&format!("resumes = {k} in summary.json"), || {
            fs::read_to_string(dir.join("summary.json"))
                .is_ok_and(|s| s.contains(&format!("\"resumes\": {k}")))
        });
        r.kill().unwrap();
        r.wait().unwrap();
    }
    fs::remove_dir_all(&root).unwrap();
}

/// `--threads` changes how a run is computed, not what: with networks big
/// enough that the faer backend splits every pass, one and two threads
/// write the same bytes (the tiny version of docs/performance.md's
/// end-to-end comparison), and each records its thread count.
#[test]
fn one_and_two_threads_write_the_same_run() {
    let root = scratch("threads");
    let run = |t: &str| {
        let dir = root.join(format!("t{t}"));
        ok(dac()
            .arg("train")
            .args([
                "--task",
                "pendulum",
                "--steps",
                "400",
                "--initial-steps",
                "200",
            ])
            .args(["--eval-every", "400", "--eval-episodes", "1"])
            .args(["--hidden", "64,64", "--batch-size", "64", "--threads", t])
            .args(["--plain", "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap());
        dir
    };
    let (one, two) = (run("1"), run("2"));
    for f in ["eval.csv", "episodes.csv", "metrics.jsonl"] {
        assert!(
            fs::read(one.join(f)).unwrap() == fs::read(two.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    // The agent file's metadata holds the run's config (with its threads):
    // compare the tensors, their table and their bytes.
    assert!(
        agent_tensors(&one) == agent_tensors(&two),
        "the agents differ"
    );
    let threads = |d: &Path| {
        let s: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
        s["threads"].as_u64()
    };
    assert_eq!((threads(&one), threads(&two)), (Some(1), Some(2)));
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_run_on_an_environment_this_program_does_not_know_is_named_as_such() {
    // What dac_rs.train(..., env="Hopper-v5") leaves: a run directory whose
    // task only the Python process that trained it can build.
    let dir = scratch("unknown-env-run");
    fs::create_dir_all(&dir).unwrap();
    fs::write(
        dir.join("config.toml"),
        "task = \"gymnasium:Hopper-v5\"\nalgo = \"sac\"\n",
    )
    .unwrap();
    for cmd in ["eval", "resume", "render"] {
        let err = fails(dac().arg(cmd).arg(&dir).output().unwrap());
        assert!(
            err.contains("is a run on the environment \"gymnasium:Hopper-v5\", which this program does not know")
                && err.contains("dac_rs.resume(..., env=...)"),
            "{cmd}: {err}"
        );
    }
    // A directory that is no run at all keeps its message.
    fs::write(dir.join("config.toml"), "task = 3\n").unwrap();
    let err = fails(dac().arg("eval").arg(&dir).output().unwrap());
    assert!(err.contains("is not a run directory"), "{err}");
}
