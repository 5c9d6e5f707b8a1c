//! Shared helpers for the cross-crate tests.

use std::path::PathBuf;

/// The workspace root (specs live under it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// A spec file under `specs/clusters/`.
pub fn cluster(name: &str) -> PathBuf {
    root().join("specs/clusters").join(name)
}
