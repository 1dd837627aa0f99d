//! Helpers shared by the integration tests (`mod common;` in each test file).

use std::path::PathBuf;

/// Where the shared scenes live: `$KDSAMPLE_SCENES`, default `../shared/scenes` beside the repository.
pub fn scenes_dir() -> PathBuf {
    std::env::var_os("KDSAMPLE_SCENES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes"))
}

/// The spec of shared scene `name`, or `None` after printing that the test skips it (a fresh clone
/// without the scenes must pass, saying what it skipped).
#[allow(dead_code)] // not every test file uses every helper
pub fn shared_scene(name: &str) -> Option<String> {
    let p = scenes_dir().join(name);
    if p.exists() {
        Some(p.to_string_lossy().into_owned())
    } else {
        eprintln!("skipped: {} not found (set KDSAMPLE_SCENES)", p.display());
        None
    }
}

/// Asserts that a `kdsample` run succeeded, printing its status, stdout and stderr otherwise.
#[allow(dead_code)] // not every test file runs the binary
pub fn check_success(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "status {:?}\nstdout {}\nstderr {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}
