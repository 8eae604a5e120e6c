//! The mutation list of scripts/mutation-check.sh still applies to the
//! sources: each mutation's text is found exactly once and changes its
//! file (the tiny version of the command in docs/validation.md; the full
//! check rebuilds and tests once per mutation, minutes, and is not in CI).

use std::process::Command;

#[test]
fn every_mutation_still_applies() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new("bash")
        .arg(format!("{root}/scripts/mutation-check.sh"))
        .arg("--check")
        .output()
        .expect("run scripts/mutation-check.sh --check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let applied = stdout
        .lines()
        .filter(|l| l.starts_with("[applies]"))
        .count();
    assert!(applied >= 10, "only {applied} mutations listed:\n{stdout}");
    // A name filter selects a subset.
    let out = Command::new("bash")
        .arg(format!("{root}/scripts/mutation-check.sh"))
        .args(["--check", "barrier"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout)
            .matches("[applies]")
            .count(),
        1
    );
}
