//! README's Rust example, built and run as a new user's project would: a crate of its own whose only
//! dependency is the line README gives (the doctests see the workspace's crates, so they cannot tell
//! whether that line is enough).

use std::path::Path;
use std::process::Command;

/// README's first ```rust block and the dependency line it gives in backquotes before it.
fn readme_example() -> (String, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let start = text.find("```rust\n").expect("a ```rust block in README.md");
    let body = &text[start + 8..];
    let code = &body[..body.find("```").expect("closed block")];
    let before = &text[..start];
    let dep = before
        .rsplit('`')
        .find(|s| s.starts_with("kdsample = "))
        .expect("a `kdsample = ...` dependency line before the example")
        .to_string();
    (dep, code.to_string())
}

#[test]
fn readme_rust_example_builds_and_runs_as_a_separate_crate() {
    let (dep, code) = readme_example();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap();
    // README's path is relative to a clone of this repository; the new project sits elsewhere.
    let dep = dep.replace("\"crates/kdsample\"", &format!("{:?}", root.join("crates/kdsample")));
    assert_ne!(dep, readme_example().0, "README's dependency line names the path crates/kdsample");
    let dir = std::env::temp_dir().join(format!("kdsample-readme-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("src")).unwrap();
    let manifest = format!(
        "[package]\nname = \"readme-example\"\nversion = \"0.1.0\"\nedition = \"2024\"\n\n[dependencies]\n{dep}\n\n\
         [workspace]\n"
    );
    std::fs::write(dir.join("Cargo.toml"), manifest).unwrap();
    std::fs::write(dir.join("src/main.rs"), format!("fn main() {{\n{code}}}\n")).unwrap();
    // The workspace's lock file: the same versions as the workspace's build, and no network.
    std::fs::copy(root.join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let run = || {
        Command::new(&cargo)
            .args(["run", "--offline"])
            .current_dir(&dir)
            // A target folder of its own: the one running this test is locked by its cargo.
            .env("CARGO_TARGET_DIR", root.join("target/readme-example"))
            .env_remove("RUSTFLAGS")
            // A jobserver this test's cargo was handed is not the nested cargo's to use.
            .env_remove("MAKEFLAGS")
            .env_remove("MFLAGS")
            .env_remove("CARGO_MAKEFLAGS")
            .output()
            .expect("run cargo")
    };
    let mut out = run();
    // A cargo that fails says why on stderr; one fresh-clone CI run (2026-12-24) saw it exit in 0.2 s
    // with nothing said, never seen by hand. Such a silent exit is reported and tried once more.
    if !out.status.success() && out.stderr.is_empty() {
        eprintln!(
            "cargo exited silently ({}); stdout {:?}; once more",
            out.status,
            String::from_utf8_lossy(&out.stdout)
        );
        out = run();
    }
    let _ = std::fs::remove_dir_all(&dir);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "README's example as a crate of its own ({}):\n{stderr}\nstdout: {stdout}",
        out.status
    );
    assert!(stdout.contains("nodes, SAH"), "{stdout}");
}
