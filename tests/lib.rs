//! Shared helpers of the workspace-level tests: where the golden cases and
//! the bundled sample live.

use std::path::PathBuf;

/// The repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The golden cases: `tests/golden` in the repository (override with
/// `FROG_GOLDEN`). Panics with a clear message when absent: the golden tests
/// must not pass vacuously.
pub fn golden_dir() -> PathBuf {
    let dir = std::env::var_os("FROG_GOLDEN")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("tests/golden"));
    assert!(
        dir.join("basic/dataset.h5").exists(),
        "golden cases not found at {} (set FROG_GOLDEN)",
        dir.display()
    );
    dir
}

/// The golden case names.
pub const GOLDEN_CASES: [&str; 3] = ["basic", "ties_empty", "crowded"];
