//! End-to-end tests across Dorsal's crates live in `tests/tests/`. This library holds the few
//! helpers they share.

use std::path::PathBuf;

/// The repository root (the folder holding the workspace `Cargo.toml`).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A file under the repository's `data/` folder.
pub fn data_file(relative: &str) -> PathBuf {
    repo_root().join("data").join(relative)
}
