//! Peak memory from the OS: `build --json` and the experiment's rows carry `peak_rss_bytes`; a scene that
//! would not fit is one early error with the estimate ("needs about X GB ..., Y GB available") before any
//! loading or building (KDSAMPLE_MEMORY_AVAILABLE stands in for MemAvailable, so nothing large runs).

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

fn kdsample() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kdsample"))
}

fn linux() -> bool {
    Path::new("/proc/self/status").exists()
}

#[test]
fn build_json_reports_the_peak_resident_memory() {
    let o = kdsample().args(["build", "builtin:tetra:5", "--json", "--quiet"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Every field of before is still there, and the new one beside them.
    for f in ["primitives", "nodes", "memory_bytes", "build_seconds", "load_seconds", "threads"] {
        assert!(j.get(f).is_some(), "{f} missing");
    }
    if linux() {
        let peak = j["peak_rss_bytes"].as_u64().expect("peak_rss_bytes");
        // At least the tree itself, and not absurd.
        assert!(peak > j["memory_bytes"].as_u64().unwrap() && peak < 1 << 34, "{peak}");
    }
}

#[test]
fn experiment_rows_carry_the_builds_peak() {
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("memory-rows-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = kdsample()
        .args(["experiment", "builtin:tetra:4", "--percents", "100,10", "--seeds", "1", "--no-trace", "--quiet"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = kdsample_cli::experiment::read_rows(&out.join("results.csv")).unwrap();
    // Two kinds x (two modes x two percents + the pruned builder's full build).
    assert_eq!(rows.len(), 2 * (2 * 2 + 1));
    if linux() {
        assert!(rows.iter().all(|r| r.peak_rss_bytes.is_some_and(|b| b > 0)), "{rows:?}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert!(j["context"]["peak_rss"].is_string());
    assert!(j["rows"][0].get("peak_rss_bytes").is_some());
}

#[test]
fn a_scene_that_would_not_fit_is_an_early_error_with_the_estimate() {
    if !linux() {
        return;
    }
    // builtin:city:128 has 5.6M triangles: about a gigabyte at peak, so 100 MB is not enough.
    for args in [
        vec!["build", "builtin:city:128", "--json"],
        vec!["experiment", "builtin:city:128", "--quiet", "--out", "/nonexistent/never-written"],
    ] {
        let t0 = Instant::now();
        let o = kdsample().args(&args).env("KDSAMPLE_MEMORY_AVAILABLE", "100000000").output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("builtin:city:128 needs about ")
                && err.contains(" GB to build (5613458 triangles x ")
                && err.contains("0.1 GB available")
                && err.contains("KDSAMPLE_MEMORY_CHECK=off"),
            "{args:?}: {err}"
        );
        assert!(t0.elapsed() < Duration::from_secs(3), "not early: {:?}", t0.elapsed());
        assert!(o.stdout.is_empty());
    }
    // The check can be switched off; with enough memory it passes.
    let o = kdsample()
        .args(["build", "builtin:tetra:3", "--quiet"])
        .env("KDSAMPLE_MEMORY_AVAILABLE", "1")
        .env("KDSAMPLE_MEMORY_CHECK", "off")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
