//! The reproduction examples' presets, as docs/reproduction.md lists them:
//! `figure1a --set S --preset P --list` prints the planned cells of every
//! set and preset without training (the tiny version of those commands;
//! the full ones are hours to weeks). The example binary is the one
//! `cargo test` builds next to this test.

use std::path::PathBuf;
use std::process::Command;

fn example(name: &str) -> PathBuf {
    // target/<profile>/deps/<this test> -> target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().join("examples");
    dir.join(name)
}

#[test]
fn every_figure1a_set_and_preset_plans_its_cells() {
    let bin = example("figure1a");
    assert!(bin.exists(), "{} not built", bin.display());
    for (set, tasks) in [("table2", 10), ("table3", 17), ("dog", 4)] {
        for preset in ["full", "two-hour", "tiny"] {
            let out = Command::new(&bin)
                .args(["--set", set, "--preset", preset, "--list"])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{set}/{preset}: {text}{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let first = text.lines().next().unwrap_or_default();
            assert!(first.contains(&format!("preset {preset}")), "{first}");
            if preset == "full" {
                assert!(
                    first.contains(&format!("{tasks} tasks")),
                    "{set} full should cover {tasks} tasks: {first}"
                );
            }
        }
    }
    // An unknown set is refused, naming the allowed ones.
    let out = Command::new(&bin)
        .args(["--set", "nope", "--list"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("table3"), "{err}");
}
