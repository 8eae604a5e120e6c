//! `dac sweep --presets`: presets as a grid axis. Presets of different
//! algorithms share one sweep, each cell in its own `<algo>+<preset>`
//! directory with the preset in its `config.toml`, `dac aggregate` reports
//! one row per preset, and a preset/algorithm conflict is refused.

mod common;

use std::fs;

use common::*;

// One scenario: one sweep run, rerun and aggregated; each step reads what the last one wrote.
#[test]
fn presets_of_two_algorithms_share_a_sweep_and_aggregate_apart() {
    let root = scratch("sweep-presets");
    let out = root.join("grid");
    let sweep = || {
        ok(dac()
            .args(["sweep", "--presets", "sr-sac,sr-dac", "--tasks", "pendulum"])
            .args(["--seeds", "2", "--workers", "2"])
            .args(&TINY[2..])
            .args(["--steps", "400", "--out"])
            .arg(&out)
            .output()
            .unwrap())
    };
    let text = sweep();
    assert!(
        text.contains("sweep: 4 runs (2 arms x 1 tasks x 2 seeds)"),
        "{text}"
    );
    for (label, algo, preset) in [
        ("sac+sr-sac", "sac", "sr-sac"),
        ("dac+sr-dac", "dac", "sr-dac"),
    ] {
        for seed in 0..2 {
            let dir = out.join(format!("{label}/pendulum/seed{seed}"));
            assert!(
                dir.join("summary.json").exists(),
                "{} did not run",
                dir.display()
            );
            let c = fs::read_to_string(dir.join("config.toml")).unwrap();
            assert!(c.contains(&format!("algo = \"{algo}\"")), "{label}: {c}");
            assert!(
                c.contains(&format!("preset = \"{preset}\"")),
                "{label}: {c}"
            );
            // The preset's resets reach the run; the flag's replay ratio
            // overrides the preset's 15.
            assert!(
                c.contains("reset_steps = [50000, 250000, 500000, 750000]"),
                "{c}"
            );
            assert!(c.contains("replay_ratio = 1\n"), "{c}");
            assert!(c.contains(&format!("seed = {seed}\n")), "{c}");
        }
    }
    // Only the four cells: no plain `sac/` or `dac/` directory.
    let mut tops: Vec<_> = fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    tops.sort();
    assert_eq!(tops, ["dac+sr-dac", "sac+sr-sac"]);
    // Rerunning finds every cell complete under the same names.
    assert!(sweep().contains("0 trained, 4 skipped"));

    let text = ok(dac()
        .arg("aggregate")
        .arg(&out)
        .args([
            "--normalizer",
            "1",
            "--resamples",
            "100",
            "--curve-resamples",
            "20",
        ])
        .output()
        .unwrap());
    assert!(
        text.contains("dac+sr-dac/pendulum 2") && text.contains("sac+sr-sac/pendulum 2"),
        "{text}"
    );
    let agg = fs::read_to_string(out.join("aggregate/aggregate.csv")).unwrap();
    for label in ["dac+sr-dac", "sac+sr-sac"] {
        let rows = agg
            .lines()
            .filter(|l| l.starts_with(&format!("{label},iqm,")))
            .count();
        assert_eq!(rows, 1, "{label}:\n{agg}");
    }
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn conflicting_presets_and_algos_are_refused() {
    let root = scratch("sweep-presets-bad").join("grid");
    let sweep = |extra: &[&str]| {
        fails(
            dac()
                .args([
                    "sweep",
                    "--tasks",
                    "pendulum",
                    "--seeds",
                    "1",
                    "--dry-run",
                    "--out",
                ])
                .arg(&root)
                .args(extra)
                .output()
                .unwrap(),
        )
    };
    let e = sweep(&["--algos", "sac", "--presets", "sr-sac,sr-dac"]);
    assert!(
        e.contains("--presets \"sr-dac\"") && e.contains("\"dac\"") && e.contains("--algos sac"),
        "{e}"
    );
    let e = sweep(&["--algos", "dac,sac", "--presets", "sr-dac"]);
    assert!(e.contains("no preset of --presets is for \"sac\""), "{e}");
    let e = sweep(&["--presets", "none,minus-kl"]);
    assert!(e.contains("\"none\"") && e.contains("--algos"), "{e}");
    let e = sweep(&["--presets", "sr-dac,sr-dac"]);
    assert!(e.contains("dac+sr-dac is listed twice"), "{e}");
    let e = sweep(&["--presets", "sr-foo"]);
    assert!(e.contains("sr-foo") && e.contains("\"sr-sac\""), "{e}");
    let e = sweep(&["--preset", "sr-sac", "--presets", "sr-dac"]);
    assert!(e.contains("--preset \"sr-sac\" with --presets"), "{e}");
    assert!(!root.exists(), "a refused sweep wrote {}", root.display());
    // `none` with --algos: DAC's defaults next to an ablation.
    let text = ok(dac()
        .args([
            "sweep",
            "--tasks",
            "pendulum",
            "--seeds",
            "1",
            "--dry-run",
            "--out",
        ])
        .arg(&root)
        .args(["--algos", "dac", "--presets", "none,minus-kl"])
        .output()
        .unwrap());
    assert!(text.contains("2 runs (2 arms"), "{text}");
    fs::remove_dir_all(root.parent().unwrap()).unwrap();
}
