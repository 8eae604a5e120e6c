//! One writer per run directory: real `dac` processes compete for one
//! directory; the second is refused with the holder's PID, and a SIGKILLed
//! holder leaves no stale lock.

mod common;

use std::fs;
use std::process::Stdio;

use common::*;

#[test]
fn a_second_writer_is_refused_naming_the_holder() {
    let root = scratch("lock");
    let dir = root.join("run");
    let mut holder = spawn_long_run(&dir, &["--checkpoint-every", "200"]);
    wait_for_lock(&dir, holder.id());
    let pid = format!("PID {}", holder.id());

    // At once, while the holder may not have written config.toml yet.
    let e = fails(dac().arg("resume").arg(&dir).output().unwrap());
    assert!(
        e.contains("in use by another dac process") && e.contains(&pid),
        "{e}"
    );
    // A second `dac train` into the same directory, once it holds a run.
    wait_for("config.toml", || dir.join("config.toml").exists());
    let e = fails(
        dac()
            .arg("train")
            .args(TINY)
            .args(["--steps", "400", "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap(),
    );
    assert!(e.contains("already holds a run"), "{e}");
    // SIGKILL: the kernel frees the lock; a resume takes it at once.
    wait_for("a checkpoint", || {
        dir.join("checkpoint.safetensors").exists()
    });
    holder.kill().unwrap();
    holder.wait().unwrap();
    let mut next = dac()
        .arg("resume")
        .arg(&dir)
        .arg("--plain")
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for_lock(&dir, next.id());
    assert!(next.try_wait().unwrap().is_none(), "the resume ended early");
    next.kill().unwrap();
    next.wait().unwrap();
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn two_trains_started_together_one_wins_cleanly() {
    let root = scratch("lock-race");
    let dir = root.join("run");
    let spawn = || {
        dac()
            .arg("train")
            .args(TINY)
            .args(["--steps", "1000000", "--plain", "--run-dir"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (mut a, mut b) = (spawn(), spawn());
    // Exactly one is refused, with a clear message (not a rename error of a
    // shared temporary file); the other keeps the directory.
    let start = std::time::Instant::now();
    let (mut winner, loser) = loop {
        if start.elapsed() > std::time::Duration::from_secs(60) {
            let _ = (a.kill(), b.kill());
            panic!("neither run was refused: both write the directory");
        }
        if a.try_wait().unwrap().is_some() {
            break (b, a);
        }
        if b.try_wait().unwrap().is_some() {
            break (a, b);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    let out = loser.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(
        e.contains("in use by another dac process") || e.contains("already holds a run"),
        "{e}"
    );
    wait_for_lock(&dir, winner.id());
    assert!(winner.try_wait().unwrap().is_none(), "both runs ended");
    winner.kill().unwrap();
    winner.wait().unwrap();
    fs::remove_dir_all(&root).unwrap();
}

/// A writer that holds the lock but has not written config.toml yet (a
/// `dac train` that is starting) makes the directory "in use" for a
/// resume, not "not a run directory". The lock is held by this test process.
#[test]
fn a_starting_writer_is_in_use_not_missing() {
    let root = scratch("lock-starting");
    let dir = root.join("run");
    fs::create_dir_all(&dir).unwrap();
    let held = dac_run::run::lock::RunLock::acquire(&dir).unwrap();
    let e = fails(dac().arg("resume").arg(&dir).output().unwrap());
    let pid = format!("PID {}", std::process::id());
    assert!(
        e.contains("in use by another dac process") && e.contains(&pid),
        "{e}"
    );
    drop(held);
    // Unlocked and still without config.toml: not a run directory.
    let e = fails(dac().arg("resume").arg(&dir).output().unwrap());
    assert!(e.contains("not a run directory"), "{e}");
    fs::remove_dir_all(&root).unwrap();
}
