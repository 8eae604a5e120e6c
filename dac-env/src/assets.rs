//! Where the DeepMind Control Suite model files are found.
//!
//! The files come from the hash-pinned dm_control 1.0.9 wheel, fetched by
//! `scripts/fetch-dmc-models.sh` into `$DAC_DMC_MODELS` (default
//! `~/.cache/dac-rs/dmc-1.0.9`); the suite XMLs are then in
//! `<root>/dm_control/suite/`.

use std::path::PathBuf;

/// Environment variable naming the model cache root.
pub const MODELS_ENV: &str = "DAC_DMC_MODELS";

/// The dm_control version the model files are pinned to.
pub const DM_CONTROL_VERSION: &str = "1.0.9";

/// The command that fetches the model files.
pub const FETCH_COMMAND: &str = "scripts/fetch-dmc-models.sh";

/// The cache root: `$DAC_DMC_MODELS`, else `$HOME/.cache/dac-rs/dmc-1.0.9`.
pub(crate) fn models_root() -> PathBuf {
    if let Some(dir) = std::env::var_os(MODELS_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    let home = std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    home.join(".cache")
        .join("dac-rs")
        .join(format!("dmc-{DM_CONTROL_VERSION}"))
}

/// The folder holding the suite XMLs (`<root>/dm_control/suite`).
pub fn suite_dir() -> PathBuf {
    models_root().join("dm_control").join("suite")
}

/// Path of one suite file, or an error that names the fetch command.
pub(crate) fn suite_file(file: &str) -> Result<PathBuf, String> {
    let dir = suite_dir();
    let path = dir.join(file);
    if path.is_file() && dir.join("common").join("materials.xml").is_file() {
        Ok(path)
    } else {
        Err(format!(
            "DMC model file {} not found. Fetch the dm_control {DM_CONTROL_VERSION} model files with \
             `{FETCH_COMMAND}` (from the dac-rs repository root), or set {MODELS_ENV} to the folder \
             it fetched them into",
            path.display()
        ))
    }
}
