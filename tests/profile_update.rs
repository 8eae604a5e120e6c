//! `examples/profile_update.rs`, the program docs/performance.md profiles
//! (`perf record ... target/release/examples/profile_update 400 1`), in a
//! tiny version: each of its updates at both sizes, on one and two threads.

mod example_bin;

use std::process::Command;

use example_bin::example;

fn run(algo: &str, sizes: &str, threads: &str) -> String {
    let bin = example("profile_update");
    assert!(bin.exists(), "{} not built", bin.display());
    let out = Command::new(bin)
        .args(["2", threads])
        .env("DAC_PROFILE_ALGO", algo)
        .env("DAC_PROFILE_SIZES", sizes)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout).unwrap()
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
