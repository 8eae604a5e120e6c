//! docs/depending.md's crate, built and run: its `Cargo.toml` and
//! `src/main.rs` are taken from the page (the first ```toml and ```rust
//! blocks), the `../dac-rs/` paths pointed at this checkout, and the crate
//! is built outside the workspace with `cargo run --offline` (the
//! workspace's `Cargo.lock` pins the versions already in the registry
//! cache). Its build folder is kept under `target/`, so later runs are
//! incremental.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The first fenced block of `lang` in `md`.
fn block(md: &str, lang: &str) -> String {
    let open = format!("```{lang}\n");
    let start = md
        .find(&open)
        .unwrap_or_else(|| panic!("no ```{lang} block"))
        + open.len();
    let len = md[start..].find("```").unwrap();
    md[start..start + len].to_string()
}

fn target_dir() -> PathBuf {
    // target/<profile>/deps/<this test> -> target
    let exe = std::env::current_exe().unwrap();
    exe.ancestors().nth(3).unwrap().to_path_buf()
}

#[test]
fn the_depending_page_builds_and_runs_as_a_separate_crate() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let md = fs::read_to_string(repo.join("docs/depending.md")).unwrap();
    let manifest = block(&md, "toml");
    let main = block(&md, "rust");
    assert!(manifest.contains("../dac-rs/dac-core"), "{manifest}");

    let work = target_dir().join("depend-on-dac-core");
    let krate = work.join("my-agent");
    fs::create_dir_all(krate.join("src")).unwrap();
    let checkout = format!("{}/", repo.display());
    // Inside this repository's folder the crate must say it is its own
    // workspace; a crate elsewhere needs no such line.
    let manifest = manifest.replace("../dac-rs/", &checkout) + "\n[workspace]\n";
    fs::write(krate.join("Cargo.toml"), manifest).unwrap();
    fs::write(krate.join("src/main.rs"), main).unwrap();
    fs::copy(repo.join("Cargo.lock"), krate.join("Cargo.lock")).unwrap();

    let cargo = option_env!("CARGO").unwrap_or("cargo");
    let out = Command::new(cargo)
        .args(["run", "--offline", "--quiet"])
        .current_dir(&krate)
        .env("CARGO_TARGET_DIR", work.join("target"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let evals = stdout.lines().filter(|l| l.contains("eval return")).count();
    assert_eq!(evals, 2, "{stdout}");
    assert!(stdout.contains("evaluations: 2"), "{stdout}");
}
