//! `examples/profile_update.rs`, the program docs/performance.md profiles
//! (`perf record ... target/release/examples/profile_update 400 1`), in a
//! tiny version: each of its updates at both sizes, on one and two threads.

mod example_bin;

use std::process::Command;

use example_bin::example;

fn run_with(env: &[(&str, &str)], threads: &str) -> std::process::Output {
    let bin = example("profile_update");
    assert!(bin.exists(), "{} not built", bin.display());
    let mut cmd = Command::new(bin);
    cmd.args(["2", threads]).env_remove("DAC_PROFILE_PRESET");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

fn run(algo: &str, sizes: &str, threads: &str) -> String {
    let out = run_with(
        &[("DAC_PROFILE_ALGO", algo), ("DAC_PROFILE_SIZES", sizes)],
        threads,
    );
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout).unwrap()
}

/// The GFLOP per update the line ends with.
fn gflop(line: &str) -> f64 {
    line.rsplit_once('(')
        .and_then(|(_, t)| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no GFLOP in {line:?}"))
}

/// `DAC_PROFILE_PRESET=released` (the paired timing against the authors'
/// code) builds DAC with the preset's 3 x 256 networks: more FLOPs per
/// update than DAC's defaults (2 x 256); an unknown preset is refused with
/// the allowed names.
#[test]
fn profile_update_takes_a_preset() {
    let out = run_with(&[("DAC_PROFILE_PRESET", "released")], "1");
    assert!(out.status.success(), "{out:?}");
    let released = String::from_utf8(out.stdout).unwrap();
    assert!(released.contains("ms per DAC update"), "{released}");
    let defaults = run("dac", "cheetah", "1");
    assert!(
        gflop(&released) > 1.3 * gflop(&defaults),
        "released {released} against defaults {defaults}"
    );
    let out = run_with(&[("DAC_PROFILE_PRESET", "no-such-preset")], "1");
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("\"released\""), "{e}");
}

#[test]
fn profile_update_runs_every_update_it_names() {
    for (algo, name) in [
        ("dac", "DAC"),
        ("sac", "SAC"),
        ("td3", "TD3"),
        ("bro", "BRO"),
    ] {
        for (sizes, threads) in [("cheetah", "1"), ("humanoid", "2")] {
            let line = run(algo, sizes, threads);
            let ms: f64 = line
                .split_whitespace()
                .next()
                .and_then(|t| t.parse().ok())
                .unwrap_or_else(|| panic!("no time in {line:?}"));
            assert!(ms > 0.0 && ms.is_finite(), "{line}");
            assert!(line.contains(&format!("ms per {name} update")), "{line}");
        }
    }
}
