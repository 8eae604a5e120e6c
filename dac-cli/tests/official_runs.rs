//! `scripts/official/to_runs.py` turns the authors' own evaluation files
//! (`train_parallel.py`'s `<seed>.txt`, lines `step return`, beside the
//! `official.json` that `scripts/official/run.sh` writes) into run
//! directories `dac aggregate` reads: every seed counted, its steps in agent
//! steps (environment steps with `--env-steps`), its returns as written, and
//! an unfinished process's seeds marked unfinished.

mod common;

use std::fs;
use std::process::Command;

use common::*;

/// One `run.sh` output folder of the official DAC: two seeds in one
/// process, evaluations every 300 agent steps to 900.
fn official_out(dir: &std::path::Path, exit_status: i32, seeds: &[(u32, &str)]) {
    fs::create_dir_all(dir.join("evals")).unwrap();
    let meta = format!(
        r#"{{"algo": "DAC", "task": "cheetah-run", "seed": 0, "num_seeds": 2,
            "max_steps": 900, "eval_interval": 300, "eval_episodes": 1,
            "start_training": 200, "updates_per_step": 3, "action_repeat": 2,
            "replay_buffer_size": 3000000, "eval_dir": "evals", "commit": "2eac6ac",
            "exit_status": {exit_status}, "wall_seconds": 100.0, "extra_flags": []}}"#
    );
    fs::write(dir.join("official.json"), meta).unwrap();
    for (seed, text) in seeds {
        fs::write(dir.join(format!("evals/{seed}.txt")), text).unwrap();
    }
}

fn to_runs(root: &std::path::Path, out: &std::path::Path) -> String {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/official/to_runs.py");
    ok(Command::new("python3")
        .arg(script)
        .arg("--root")
        .arg(root)
        .arg(out)
        .output()
        .unwrap())
}

#[test]
fn official_evaluations_become_run_directories_dac_aggregate_reads() {
    let root = scratch("official-runs");
    let out = root.join("o");
    official_out(
        &out,
        0,
        &[
            (0, "300 0.0\n600 10.5\n900 20.25\n"),
            (1, "300 0.0\n600 30.5\n900 40.75\n"),
        ],
    );
    let runs = root.join("runs");
    let said = to_runs(&runs, &out);
    assert!(said.contains("3 evaluations"), "{said}");
    let seed1 = runs.join("dac-official/cheetah-run/seed1");
    assert_eq!(
        fs::read_to_string(seed1.join("eval.csv")).unwrap(),
        "step,mean\n300,0.0\n600,30.5\n900,40.75\n"
    );
    let agg = root.join("agg");
    let text = ok(aggregate(&runs)
        .args(["--strict", "--env-steps", "--point", "final", "--out"])
        .arg(&agg)
        .output()
        .unwrap());
    assert!(
        text.contains("aggregating 2 runs: dac/cheetah-run 2"),
        "{text}"
    );
    let scores = fs::read_to_string(agg.join("scores.csv")).unwrap();
    // Agent step 900 at action repeat 2 is environment step 1800; the
    // scores are the returns / 1000.
    for (seed, score) in [(0, "0.02025"), (1, "0.04075")] {
        let row = format!("dac,cheetah-run,{seed},1800,{score}");
        assert!(scores.contains(&row), "no {row} in\n{scores}");
    }

    // `--beside LABEL=DIR`: the same runs again as arms of their own, so
    // that one aggregate holds this project's and the authors' runs.
    let both = root.join("both");
    let text = ok(aggregate(&runs)
        .args(["--strict", "--point", "final", "--out"])
        .arg(&both)
        .arg("--beside")
        .arg(format!("official={}", runs.display()))
        .output()
        .unwrap());
    assert!(
        text.contains("aggregating 4 runs: dac (official)/cheetah-run 2, dac/cheetah-run 2"),
        "{text}"
    );
    let scores = fs::read_to_string(both.join("scores.csv")).unwrap();
    for row in [
        "dac,cheetah-run,1,900,0.04075",
        "dac (official),cheetah-run,1,900,0.04075",
    ] {
        assert!(scores.contains(row), "no {row} in\n{scores}");
    }
    let e = fails(
        aggregate(&runs)
            .arg("--beside")
            .arg(format!("x={}", runs.display()))
            .arg("--beside")
            .arg(format!("x={}", runs.display()))
            .output()
            .unwrap(),
    );
    assert!(e.contains("allowed: one run per arm, task and seed"), "{e}");
    let e = fails(
        aggregate(&runs)
            .args(["--beside", "runs"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("expected LABEL=DIR"), "{e}");

    // A process that died after its first evaluations: its seeds are
    // unfinished, counted only with --include-incomplete.
    let died = root.join("died");
    official_out(&died, 1, &[(0, "300 0.0\n600 10.5\n")]);
    let runs = root.join("runs-died");
    assert!(to_runs(&runs, &died).contains("(unfinished)"));
    let e = fails(aggregate(&runs).output().unwrap());
    assert!(e.contains("no runs with evaluations"), "{e}");
    let text = ok(aggregate(&runs)
        .arg("--include-incomplete")
        .output()
        .unwrap());
    assert!(
        text.contains("aggregating 1 runs: dac/cheetah-run 1"),
        "{text}"
    );
    fs::remove_dir_all(&root).unwrap();
}

/// `scripts/official/side-by-side.sh` with `ARGS` after `--out ROOT`.
fn side_by_side(root: &std::path::Path, args: &[&str]) -> std::process::Output {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scripts/official/side-by-side.sh");
    Command::new("bash")
        .arg(script)
        .arg("--official-dir")
        .arg(root.join("no-official-checkout"))
        .arg("--out")
        .arg(root)
        .args(args)
        .arg("--dac")
        .arg(env!("CARGO_BIN_EXE_dac"))
        .output()
        .unwrap()
}

/// The side-by-side script's own work, without the authors' code (which CI
/// does not have): an official run already complete in ROOT is kept, not
/// run again; this project's arm of it is trained with the released
/// preset at the same budget; both land in one aggregate, the official one
/// as `<arm> (official)`; a second call keeps this project's run too; and
/// bad options are refused before anything runs.
#[test]
fn side_by_side_keeps_complete_runs_and_aggregates_both_sides() {
    let root = scratch("side-by-side");
    let official = root.join("official/DAC-cheetah-run-s0");
    fs::create_dir_all(official.join("evals")).unwrap();
    let meta = r#"{"algo": "DAC", "task": "cheetah-run", "seed": 0, "num_seeds": 1,
        "max_steps": 300, "eval_interval": 150, "eval_episodes": 1,
        "start_training": 100, "updates_per_step": 1, "action_repeat": 2,
        "replay_buffer_size": 3000000, "eval_dir": "evals", "commit": "2eac6ac",
        "exit_status": 0, "wall_seconds": 10.0, "extra_flags": []}"#;
    fs::write(official.join("official.json"), meta).unwrap();
    fs::write(official.join("evals/0.txt"), "150 0.0\n300 12.5\n").unwrap();
    let budget = [
        "--tasks",
        "cheetah-run",
        "--seeds",
        "1",
        "--steps",
        "300",
        "--start-training",
        "100",
        "--eval-every",
        "150",
        "--eval-episodes",
        "1",
        "--replay-ratio",
        "1",
        "--algos",
        "DAC",
        "--cpus",
        "0",
    ];
    let out = side_by_side(&root, &budget);
    assert!(out.status.success(), "{}", text(&out));
    // The official run was kept as it was (the script would have removed
    // it before calling run.sh, which has no virtual environment here).
    assert_eq!(
        fs::read_to_string(official.join("official.json")).unwrap(),
        meta
    );
    let ours = root.join("ours/dac+released/cheetah-run/seed0");
    let config = fs::read_to_string(ours.join("config.toml")).unwrap();
    for line in [
        "preset = \"released\"",
        "total_steps = 300",
        "initial_steps = 100",
        "replay_ratio = 1",
        "eval_every = 150",
    ] {
        assert!(config.contains(line), "no {line} in\n{config}");
    }
    let scores = fs::read_to_string(root.join("aggregate/scores.csv")).unwrap();
    for row in [
        "dac+released,cheetah-run,0,",
        "dac+released (official),cheetah-run,0,300,0.0125",
    ] {
        assert!(scores.contains(row), "no {row} in\n{scores}");
    }
    assert!(root.join("aggregate/curves_cheetah-run.png").exists());

    // Again: both runs are complete, so neither is run again.
    fs::write(ours.join("kept"), "").unwrap();
    let out = side_by_side(&root, &budget);
    assert!(out.status.success());
    assert!(ours.join("kept").exists(), "this project's run was redone");

    for (args, says) in [
        (&["--algos", "DAC,BRO"][..], "BRO runs alone"),
        (&["--algos", "TD3"][..], "TD3 is not DAC, SAC or BRO"),
        (&["--seeds", "0"][..], "0 is not a positive whole number"),
    ] {
        let out = side_by_side(&root, args);
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
    }
    fs::remove_dir_all(&root).unwrap();
}

/// `scripts/official/run.sh` refuses, before anything runs, what would
/// make the authors' script run something else than asked: an official
/// folder of the wrong repository, an action repeat BRO's script does not
/// have, a budget that is not a whole number, no virtual environment.
#[test]
fn run_sh_refuses_what_it_cannot_run_as_asked() {
    let root = scratch("run-sh");
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/official/run.sh");
    // A stand-in virtual environment: run.sh only checks that its python
    // runs; every case below is refused before it is called.
    let venv = root.join("venv/bin");
    fs::create_dir_all(&venv).unwrap();
    std::os::unix::fs::symlink("/bin/false", venv.join("python")).unwrap();
    let dac_like = root.join("dac-checkout/jaxrl/agents/dac");
    fs::create_dir_all(&dac_like).unwrap();
    let checkout = root.join("dac-checkout");
    let bro = root.join("bro-checkout");
    fs::create_dir_all(bro.join("jaxrl/bro")).unwrap();
    let run = |official: &std::path::Path, venv: &std::path::Path, args: &[&str]| {
        let out = Command::new("bash")
            .arg(&script)
            .arg("--official-dir")
            .arg(official)
            .arg("--venv")
            .arg(venv)
            .arg("--out")
            .arg(root.join("out"))
            .args(args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let venv = root.join("venv");
    for (official, args, says) in [
        (
            &checkout,
            &["--algo", "BRO"][..],
            "is not a BiggerRegularizedOptimistic checkout",
        ),
        (
            &root,
            &["--algo", "DAC"][..],
            "is not a Decoupled-Actor-Critic checkout",
        ),
        (
            &checkout,
            &["--algo", "TD3"][..],
            "--algo is DAC, SAC or BRO",
        ),
        (
            &bro,
            &["--algo", "BRO", "--action-repeat", "2"][..],
            "BRO's script has no action repeat",
        ),
        (
            &checkout,
            &["--algo", "DAC", "--max-steps", "1e6"][..],
            "1e6 is not a whole number",
        ),
    ] {
        let e = run(official, &venv, args);
        assert!(e.contains(says), "{args:?}: {e}");
    }
    let e = run(&checkout, &root.join("no-venv"), &["--algo", "DAC"]);
    assert!(e.contains("run scripts/official/setup-venv.sh"), "{e}");
    fs::remove_dir_all(&root).unwrap();
}

/// `time_update.py` refuses, before it imports JAX, a checkout of the other
/// repository or none, an algorithm it cannot time, and empty counts, each
/// with exit 2 and the flag named.
#[test]
fn time_update_refuses_a_wrong_checkout_or_algorithm() {
    let root = scratch("time-update");
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/official/time_update.py");
    let dac = root.join("dac-checkout");
    fs::create_dir_all(dac.join("jaxrl/agents/dac")).unwrap();
    let bro = root.join("bro-checkout");
    fs::create_dir_all(bro.join("jaxrl/bro")).unwrap();
    for (official, args, says) in [
        (&bro, &["--algo", "DAC"][..], "has no jaxrl/agents/dac"),
        (&dac, &["--algo", "BRO"][..], "has no jaxrl/bro"),
        (
            &root,
            &["--algo", "SAC"][..],
            "not a checkout for --algo SAC",
        ),
        (
            &dac,
            &["--algo", "TD3"][..],
            "argument --algo: invalid choice",
        ),
        (
            &dac,
            &["--algo", "DAC", "--updates", "0"][..],
            "--updates and --calls must be at least 1",
        ),
    ] {
        let out = Command::new("python3")
            .arg(&script)
            .arg("--official-dir")
            .arg(official)
            .args(args)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
    }
    fs::remove_dir_all(&root).unwrap();
}
