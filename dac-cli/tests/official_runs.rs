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
