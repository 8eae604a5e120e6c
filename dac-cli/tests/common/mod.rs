//! Helpers of the `dac` binary's end-to-end tests.
#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A run's agent file without its metadata (which holds the run's config):
/// the tensor table and the tensor bytes, for comparing two runs' agents.
#[allow(dead_code)] // not every test binary compares agents
pub fn agent_tensors(run: &Path) -> (serde_json::Value, Vec<u8>) {
    let b = fs::read(run.join("agent.safetensors")).unwrap();
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    let mut table: serde_json::Value = serde_json::from_slice(&b[8..8 + n]).unwrap();
    table.as_object_mut().unwrap().remove("__metadata__");
    (table, b[8 + n..].to_vec())
}

/// The `dac` binary of this build.
pub fn dac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dac"))
}

/// `dac aggregate ROOT` with small bootstraps (the statistics' sizes do
/// not matter to these tests).
pub fn aggregate(root: &Path) -> Command {
    let mut c = dac();
    c.arg("aggregate")
        .arg(root)
        .args(["--resamples", "50", "--curve-resamples", "10"]);
    c
}

/// A fresh scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-cli-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// stdout and stderr of a finished command, as one text.
pub fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// stdout and stderr of a command that must succeed.
pub fn ok(out: Output) -> String {
    let t = text(&out);
    assert!(out.status.success(), "dac failed:\n{t}");
    t
}

/// stdout and stderr of a command that must fail (with exit code 1, not a
/// crash).
pub fn fails(out: Output) -> String {
    let t = text(&out);
    assert!(!out.status.success(), "dac should have failed:\n{t}");
    assert_eq!(out.status.code(), Some(1), "dac crashed:\n{t}");
    t
}

/// Small, fast pendulum flags for `dac train` (append more to override).
pub const TINY: [&str; 16] = [
    "--task",
    "pendulum",
    "--initial-steps",
    "200",
    "--eval-every",
    "200",
    "--eval-episodes",
    "1",
    "--hidden",
    "16,16",
    "--batch-size",
    "16",
    "--replay-ratio",
    "1",
    "--metrics-every",
    "50",
];

/// Starts `dac train` of a long tiny run into `dir` in the background.
pub fn spawn_long_run(dir: &Path, extra: &[&str]) -> Child {
    dac()
        .arg("train")
        .args(TINY)
        .args(["--steps", "1000000", "--plain", "--run-dir"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Waits until `cond` holds (at most 120 s), panicking with `what` otherwise.
pub fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until the run directory's lock file names `pid`.
pub fn wait_for_lock(dir: &Path, pid: u32) {
    wait_for(&format!("PID {pid} to lock {}", dir.display()), || {
        fs::read_to_string(dir.join(".lock")).is_ok_and(|t| t.trim() == pid.to_string())
    });
}

/// Splits a shell line into words (quotes and `#` comments; no expansion).
pub fn words(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quote, mut started) = (Vec::new(), String::new(), None, false);
    for c in line.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                started = true;
            }
            (None, ' ' | '\t') => {
                if started {
                    out.push(std::mem::take(&mut cur));
                    started = false;
                }
            }
            (None, '#') if !started => break,
            (None, c) => {
                cur.push(c);
                started = true;
            }
        }
    }
    if started {
        out.push(cur);
    }
    out
}
