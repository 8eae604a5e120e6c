//! Where the integration tests find the workspace's example binaries.

use std::path::PathBuf;

/// `target/<profile>/examples/<name>`, next to this test binary's
/// `target/<profile>/deps/` (cargo builds the examples before the tests).
pub fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("examples")
        .join(name)
}
