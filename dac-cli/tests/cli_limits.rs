//! Limits that hold: every size that scales with a flag is checked against
//! the machine's memory before anything is allocated, thread counts and
//! integer flags are refused with the value typed, sweep files and Slurm
//! options are checked, and output errors end without a panic.

mod common;

use std::fs;

use common::*;

/// The error must be one `error: ` line at the end of the output (no
/// panic, no backtrace).
fn one_line(e: &str) {
    let at = e.find("error: ").unwrap_or_else(|| panic!("no error: {e}"));
    assert!(at == 0 || e[..at].ends_with('\n'), "{e}");
    assert_eq!(e[at..].trim_end().lines().count(), 1, "{e}");
    assert!(!e.contains("panicked") && !e.contains("backtrace"), "{e}");
}

#[test]
fn sizes_that_cannot_fit_are_refused_before_any_allocation() {
    let root = scratch("limits-memory");
    let dir = root.join("r");
    for (flags, says) in [
        (
            &["--set", "trainer.replay_capacity=10000000000"][..],
            "trainer.replay_capacity = 10000000000",
        ),
        (
            &["--set", "trainer.replay_capacity=10000000000", "--dry-run"][..],
            "trainer.replay_capacity = 10000000000",
        ),
        (&["--batch-size", "1000000000"][..], "batch size 1000000000"),
        (
            &["--eval-episodes", "1000000000000"][..],
            "1000000000000 evaluation episodes",
        ),
    ] {
        let e = fails(
            dac()
                .arg("train")
                .args(TINY)
                .args(["--steps", "400", "--run-dir"])
                .arg(&dir)
                .args(flags)
                .output()
                .unwrap(),
        );
        one_line(&e);
        assert!(e.contains(says), "{flags:?}: {e}");
        assert!(e.contains("this machine's") && e.contains(" bytes"), "{e}");
        assert!(!dir.exists(), "a refused start left {}", dir.display());
    }
    // --dry-run reports the estimate.
    let t = ok(dac()
        .arg("train")
        .args(TINY)
        .args(["--steps", "400", "--dry-run"])
        .output()
        .unwrap());
    assert!(
        t.contains("memory: at least ") && t.contains("replay buffer"),
        "{t}"
    );

    // A sweep's workers count together: the memory of two cells at once
    // fits, three do not.
    let sweep = |workers: &str, mem: Option<u128>| {
        let mut c = dac();
        c.args([
            "sweep", "--algos", "dac", "--tasks", "pendulum", "--seeds", "3",
        ])
        .args(&TINY[2..])
        .args([
            "--steps",
            "400",
            "--set",
            "trainer.replay_capacity=400",
            "--dry-run",
        ])
        .args(["--workers", workers, "--out"])
        .arg(root.join("grid"));
        if let Some(m) = mem {
            c.env("DAC_MEMORY_BYTES", m.to_string());
        }
        c.output().unwrap()
    };
    let t = ok(sweep("1", None));
    let one: u128 = t
        .split("memory: at least ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no estimate in {t}"));
    ok(sweep("2", Some(2 * one + 1)));
    let e = fails(sweep("3", Some(2 * one + 1)));
    one_line(&e);
    assert!(
        e.contains("3 cells at once (--workers 3)") && e.contains("fewer --workers"),
        "{e}"
    );
    fs::remove_dir_all(&root).unwrap();
}

/// `--threads` above the cores is capped with a one-line warning (the
/// pool never runs more threads than cores), and a worker thread the
/// system refuses is an error naming it, not a panic or a hang.
#[test]
fn threads_are_capped_to_the_cores_and_spawn_failure_is_an_error() {
    let root = scratch("limits-threads");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let dir = root.join("many");
    let t = ok(dac()
        .arg("train")
        .args(TINY)
        .args([
            "--steps",
            "400",
            "--plain",
            "--threads",
            "1000000",
            "--run-dir",
        ])
        .arg(&dir)
        .output()
        .unwrap());
    let warning = format!(
        "warning: threads = 1000000 is more than the {cores} cores this process may use; using {cores}"
    );
    assert_eq!(t.matches(&warning).count(), 1, "{t}");
    let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(
        summary.contains(&format!("\"threads\": {cores}")),
        "{summary}"
    );
    if cores >= 2 {
        // A stack no system can map: every worker spawn fails.
        let dir = root.join("refused");
        let e = fails(
            dac()
                .env("RUST_MIN_STACK", "1000000000000000")
                .arg("train")
                .args(TINY)
                .args(["--steps", "400", "--plain", "--threads", "2", "--run-dir"])
                .arg(&dir)
                .output()
                .unwrap(),
        );
        one_line(&e);
        assert!(e.contains("spawning dac-nn worker thread 1 of 1"), "{e}");
        assert!(!dir.exists(), "a failed start left {}", dir.display());
    }
    fs::remove_dir_all(&root).unwrap();
}

/// Seeds beyond what a config holds are refused with the value typed
/// (never shown as `-1` or negative); argument errors are one line and
/// exit 1; whitespace in an integer is refused alike for every flag.
#[test]
fn integer_flags_keep_the_value_typed_and_parse_errors_are_one_line() {
    let train = |extra: &[&str]| {
        dac()
            .args(["train", "--task", "pendulum", "--steps", "400", "--dry-run"])
            .args(extra)
            .output()
            .unwrap()
    };
    for seed in ["18446744073709551615", "9223372036854775808"] {
        let e = fails(train(&["--seed", seed]));
        one_line(&e);
        assert!(
            e.contains(&format!(
                "invalid --seed {seed}; allowed: an integer from 0 to 9223372036854775807"
            )),
            "{e}"
        );
        assert!(!e.contains("-1") && !e.contains("-9223"), "{e}");
    }
    let t = ok(train(&[
        "--seed",
        "9223372036854775807",
        "--initial-steps",
        "100",
    ]));
    assert!(t.contains("seed 9223372036854775807"), "{t}");
    let e = fails(
        dac()
            .args(["sweep", "--tasks", "pendulum", "--dry-run", "--out", "x"])
            .args(["--seeds", "9223372036854775808,1"])
            .output()
            .unwrap(),
    );
    one_line(&e);
    assert!(e.contains("seed 9223372036854775808 is too large"), "{e}");
    let e = fails(
        dac()
            .args(["sweep", "--tasks", "pendulum", "--dry-run", "--out", "x"])
            .args(["--seeds", "0..18446744073709551615"])
            .output()
            .unwrap(),
    );
    one_line(&e);
    assert!(e.contains("at most 100000 seeds"), "{e}");
    // clap's errors: one line, exit 1, the value and the allowed ones named.
    for (flags, says) in [
        (&["--steps", " 5"][..], "' 5'"),
        (&["--hidden", " 16"][..], "\" 16\" is not a width"),
        (&["--bogus"][..], "unexpected argument '--bogus'"),
        (&["--algo", "nope"][..], "[possible values: "),
    ] {
        let e = fails(train(flags));
        one_line(&e);
        assert!(e.contains(says), "{flags:?}: {e}");
    }
    ok(dac().arg("--version").output().unwrap());
}

/// A full stdout ends the command with one error line and exit 1, never a
/// panic; a pipe closed by its reader (`dac tasks | head -1`) ends it
/// quietly with exit 0.
#[test]
fn output_errors_end_quietly_without_a_panic() {
    let full = fs::OpenOptions::new().write(true).open("/dev/full");
    if let Ok(full) = full {
        let out = dac().arg("tasks").stdout(full).output().unwrap();
        let e = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(out.status.code(), Some(1), "{e}");
        one_line(&e);
        assert!(
            e.contains("writing to standard output: No space left on device"),
            "{e}"
        );
    }
    let mut child = dac()
        .arg("tasks")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Read one line, then close the pipe as `head -1` does.
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 16];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(e.is_empty(), "{e}");
}
