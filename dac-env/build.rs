//! Links Debian's MuJoCo 2.2.2 (`libmujoco-dev`). Bindings are pre-generated
//! (src/ffi/bindings.rs, see scripts/regen-mujoco-bindings.sh); this script
//! only finds and links the library.
//!
//! `MUJOCO_LIB_DIR` overrides the folder searched for `libmujoco.so`.

use std::path::{Path, PathBuf};

fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");
    println!("cargo:rerun-if-env-changed=DOCS_RS");
    // docs.rs builds documentation only (nothing is linked) and has no
    // libmujoco-dev.
    if std::env::var_os("DOCS_RS").is_some() {
        return;
    }
    println!("cargo:rerun-if-changed=build.rs");
    let candidates: Vec<PathBuf> = match std::env::var_os("MUJOCO_LIB_DIR") {
        Some(dir) => vec![PathBuf::from(dir)],
        None => [
            "/usr/lib/x86_64-linux-gnu",
            "/usr/lib/aarch64-linux-gnu",
            "/usr/lib",
            "/usr/local/lib",
        ]
        .iter()
        .map(PathBuf::from)
        .collect(),
    };
    let found = candidates.iter().find(|d| has_mujoco(d));
    match found {
        Some(dir) => {
            println!("cargo:rustc-link-search=native={}", dir.display());
            println!("cargo:rustc-link-lib=dylib=mujoco");
        }
        None => {
            let searched: Vec<String> =
                candidates.iter().map(|d| d.display().to_string()).collect();
            panic!(
                "\n\ndac-env: libmujoco.so (MuJoCo 2.2.2) not found in {}.\n\
                 Install it with: apt-get install -y libmujoco-dev\n\
                 (or point MUJOCO_LIB_DIR at the folder holding libmujoco.so)\n\n",
                searched.join(", ")
            );
        }
    }
}

fn has_mujoco(dir: &Path) -> bool {
    dir.join("libmujoco.so").exists()
}
