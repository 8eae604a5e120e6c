//! Flags mean what they say, and a failed start says why in one message and
//! leaves nothing behind.

mod common;

use std::fs;

use common::*;

#[test]
fn repeated_flags_replace_and_typed_set_errors_name_the_key() {
    let root = scratch("flags");
    let dir = root.join("r");
    ok(dac()
        .arg("train")
        .args(TINY)
        .args(["--hidden", "16,16", "--hidden", "8,8", "--plain"])
        .args(["--steps", "300", "--steps", "400", "--run-dir"])
        .arg(&dir)
        .output()
        .unwrap());
    let cfg = fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(cfg.contains("actor_hidden = [8, 8]"), "{cfg}");
    assert!(cfg.contains("critic_hidden = [8, 8]"), "{cfg}");
    assert!(cfg.contains("total_steps = 400"), "{cfg}");

    let e = fails(
        dac()
            .arg("train")
            .args(TINY)
            .args(["--set", "dac.common.batch_size=abc", "--run-dir"])
            .arg(root.join("typed"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("`dac.common.batch_size` = \"abc\""), "{e}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn networks_too_large_for_memory_are_refused_with_their_size() {
    let root = scratch("huge");
    let dir = root.join("r");
    let e = fails(
        dac()
            .arg("train")
            .args(TINY)
            .args(["--steps", "400", "--hidden", "100000,100000", "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap(),
    );
    // 1e10 weights in the middle layer of each of 4 networks.
    assert!(e.contains("need at least") && e.contains(" bytes"), "{e}");
    assert!(!dir.exists(), "a refused start left {}", dir.display());
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn missing_models_are_named_and_leave_no_run_directory() {
    let root = scratch("models");
    let real = dac_env::assets::suite_dir().join("cheetah.xml");
    // The test needs a real task file to copy: without the models it
    // would check nothing, so it fails and says how to fetch them.
    assert!(
        real.is_file(),
        "DMC models not found at {}: run `{}` (or set {})",
        real.display(),
        dac_env::assets::FETCH_COMMAND,
        dac_env::assets::MODELS_ENV
    );
    // The task file without the common/ folder it includes.
    let models = root.join("models");
    let suite = models.join("dm_control/suite");
    fs::create_dir_all(&suite).unwrap();
    fs::copy(&real, suite.join("cheetah.xml")).unwrap();
    let dir = root.join("r");
    let e = fails(
        dac()
            .env(dac_env::assets::MODELS_ENV, &models)
            .args(["train", "--task", "cheetah-run", "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap(),
    );
    assert!(
        e.contains(&format!("{}", suite.join("common").display())),
        "{e}"
    );
    assert!(!dir.exists(), "a failed start left {}", dir.display());
    // No models at all.
    let e = fails(
        dac()
            .env(dac_env::assets::MODELS_ENV, root.join("nowhere"))
            .args(["train", "--task", "cheetah-run", "--run-dir"])
            .arg(&dir)
            .output()
            .unwrap(),
    );
    assert!(e.contains("not found"), "{e}");
    assert!(!dir.exists(), "a failed start left {}", dir.display());
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn user_errors_are_one_message_even_with_rust_backtrace_set() {
    let root = scratch("user-errors");
    let run = |extra: &[&str]| {
        fails(
            dac()
                .env("RUST_BACKTRACE", "1")
                .args(extra)
                .args(["resume"])
                .arg(root.join("nothing-here"))
                .output()
                .unwrap(),
        )
    };
    let e = run(&[]);
    assert!(
        e.starts_with("error: ") && e.contains("not a run directory"),
        "{e}"
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(!e.contains("backtrace"), "{e}");
    let e = run(&["-v"]);
    assert!(e.contains("Stack backtrace"), "-v keeps the backtrace: {e}");
    fs::remove_dir_all(&root).unwrap();
}
