//! What the tests of a runner binary of a user's own (`examples/custom_runner.rs`,
//! `examples/custom_algorithm.rs`) share: scratch folders, checked outputs,
//! and a run killed with SIGKILL after its second checkpoint and resumed.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A fresh folder for one test, unique to this process.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-custom-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// The output of a command that must have succeeded (stdout, then stderr).
pub fn ok(out: Output) -> String {
    let t = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "failed:\n{t}");
    t
}

/// Trains `args` (which end with `--run-dir`) into `root/whole`, and into
/// `root/cut` killed with SIGKILL once its second checkpoint is written,
/// then resumed; asserts that the two run directories hold the same bytes
/// and returns the resume's output.
pub fn kill_resume_matches(runner: impl Fn() -> Command, args: &[String], root: &Path) -> String {
    let whole = root.join("whole");
    ok(runner().args(args).arg(&whole).output().unwrap());
    let cut = root.join("cut");
    let mut child = runner()
        .args(args)
        .arg(&cut)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let ckpt = cut.join("checkpoint.safetensors");
    let start = Instant::now();
    let (mut seen, mut stamp) = (0, None);
    while seen < 2 {
        if let Ok(m) = fs::metadata(&ckpt)
            && stamp != Some(m.modified().ok())
        {
            seen += 1;
            stamp = Some(m.modified().ok());
        }
        assert!(start.elapsed() < Duration::from_secs(120), "no checkpoint");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !cut.join("agent.safetensors").exists(),
        "finished before the kill"
    );
    let text = ok(runner()
        .args(["resume", cut.to_str().unwrap(), "--plain"])
        .output()
        .unwrap());
    for f in [
        "eval.csv",
        "episodes.csv",
        "metrics.jsonl",
        "config.toml",
        "agent.safetensors",
    ] {
        let a = fs::read(whole.join(f)).unwrap();
        let b = fs::read(cut.join(f)).unwrap();
        assert!(a == b, "{f} differs between the whole and the resumed run");
    }
    text
}
