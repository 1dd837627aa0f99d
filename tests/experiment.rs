//! `kdsample experiment` end to end on small scenes: every output parses, one row per scene x kind x
//! percent x seed in a fixed order, 100% rows equal `kdsample build`, resume adds no duplicates, bad
//! scenes fail before any work.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use kdsample::experiment::{Row, read_rows};

fn kdsample(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("experiment-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The shared mesh (if present under $KDSAMPLE_SCENES, default ../shared/scenes) plus a small built-in.
fn scenes() -> Vec<String> {
    let dir = std::env::var_os("KDSAMPLE_SCENES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes"));
    let mesh = dir.join("suzanne.obj");
    let mut v = vec!["builtin:tetra:4".to_string()];
    if mesh.exists() {
        v.push(mesh.to_string_lossy().into_owned());
    } else {
        eprintln!("skipped: {} not found (set KDSAMPLE_SCENES)", mesh.display());
    }
    v
}

const PERCENTS: [f64; 3] = [100.0, 20.0, 2.0];
const SEEDS: u64 = 2;

fn run(out: &Path, scenes: &[String], extra: &[&str]) -> Output {
    let mut args = vec!["experiment", "--percents", "100,20,2", "--seeds", "2", "--ray-view", "24", "--quiet", "--out"];
    let o = out.to_str().unwrap();
    args.push(o);
    args.extend(scenes.iter().map(|s| s.as_str()));
    args.extend(extra);
    kdsample(&args)
}

fn check_success(o: &Output) {
    assert!(
        o.status.success(),
        "stdout {}\nstderr {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn experiment_writes_every_output_with_one_row_per_combination() {
    let out = out_dir("full");
    let scenes = scenes();
    check_success(&run(&out, &scenes, &[]));
    let rows = read_rows(&out.join("results.csv")).unwrap();
    assert_eq!(rows.len(), scenes.len() * 2 * PERCENTS.len() * SEEDS as usize);
    // Deterministic order: scene, kind (points, triangles), percent as given, seed.
    let mut expect = Vec::new();
    for s in &scenes {
        for k in ["points", "triangles"] {
            for p in PERCENTS {
                for seed in 1..=SEEDS {
                    expect.push((s.clone(), k.to_string(), p, seed));
                }
            }
        }
    }
    let got: Vec<_> = rows.iter().map(|r| (r.scene.clone(), r.kind.clone(), r.percent, r.seed)).collect();
    assert_eq!(got, expect);
    for r in &rows {
        assert_eq!(r.preset, if r.kind == "points" { "thesis" } else { "pbrt" });
        assert_eq!(r.ray_seconds.is_some(), r.kind == "triangles");
        assert!(r.sah_cost > 0.0 && r.total_seconds >= r.build_seconds);
    }
    let summary = csv::Reader::from_path(out.join("summary.csv")).unwrap().records().count();
    assert_eq!(summary, scenes.len() * 2 * PERCENTS.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for f in ["version", "parameters", "threads", "cpu_model", "date"] {
        assert!(json["context"].get(f).is_some(), "context.{f}");
    }
    assert_eq!(json["rows"].as_array().unwrap().len(), rows.len());
    assert_eq!(json["recommendations"].as_array().unwrap().len(), scenes.len() * 2);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in ["Figure 2", "Figure 3", "Figure 4", "Figures 5-8", "Ratios to 100%", "thesis bmw", "knee", "plots/"]
    {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    if md.contains("Plots could not be drawn") {
        eprintln!("skipped: plot checks (no TrueType font on this machine)");
        return hundred_percent_rows_equal_build(&rows);
    }
    let plots: Vec<_> = std::fs::read_dir(out.join("plots")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(plots.len(), scenes.len() * 2 * 3 * 2, "{plots:?}");
    for p in &plots {
        let p = out.join("plots").join(p);
        assert!(std::fs::metadata(&p).unwrap().len() > 0, "{}", p.display());
        if p.extension().unwrap() == "svg" {
            assert!(std::fs::read_to_string(&p).unwrap().contains("<svg"));
        } else {
            assert_eq!(&std::fs::read(&p).unwrap()[1..4], b"PNG");
        }
    }
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    hundred_percent_rows_equal_build(&rows);
}

/// Every 100% row has the statistics `kdsample build --json` prints for the same scene and kind.
fn hundred_percent_rows_equal_build(rows: &[Row]) {
    for r in rows.iter().filter(|r| r.percent == 100.0 && r.seed == 1) {
        let o = kdsample(&["build", &r.scene, "--kind", &r.kind, "--preset", &r.preset, "--json"]);
        check_success(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["primitives"], r.primitives);
        assert_eq!(v["nodes"], r.nodes, "{} {}", r.scene, r.kind);
        assert_eq!(v["inner_nodes"], r.inner_nodes);
        assert_eq!(v["leaves"], r.leaves);
        assert_eq!(v["leaves_one_prim"], r.leaves_one_prim);
        assert_eq!(v["empty_leaves"], r.empty_leaves);
        assert_eq!(v["max_depth"], r.max_depth);
        assert_eq!(v["prim_refs"], r.prim_refs);
        assert_eq!(v["sah_cost"], r.sah_cost);
    }
}

#[test]
fn resume_does_not_duplicate_rows_and_fills_missing_ones() {
    let out = out_dir("resume");
    let scenes = vec!["builtin:mountain:4".to_string()];
    check_success(&run(&out, &scenes, &["--kind", "triangles"]));
    let csv = out.join("results.csv");
    let first = read_rows(&csv).unwrap();
    assert_eq!(first.len(), PERCENTS.len() * SEEDS as usize);
    // Resuming a complete run changes nothing.
    check_success(&run(&out, &scenes, &["--kind", "triangles", "--resume"]));
    assert_eq!(read_rows(&csv).unwrap(), first);
    // As if interrupted: drop the last two rows, resume, and get them back once each.
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&csv, lines[..lines.len() - 2].join("\n") + "\n").unwrap();
    check_success(&run(&out, &scenes, &["--kind", "triangles", "--resume"]));
    let again = read_rows(&csv).unwrap();
    assert_eq!(again.len(), first.len());
    assert_eq!(again[..first.len() - 2], first[..first.len() - 2]);
    let keys: Vec<_> = again.iter().map(|r| (r.percent, r.seed)).collect();
    let firsts: Vec<_> = first.iter().map(|r| (r.percent, r.seed)).collect();
    assert_eq!(keys, firsts);
    // Same seed, same tree.
    for (a, b) in again.iter().zip(&first) {
        assert_eq!((a.nodes, a.prim_refs, a.sah_cost), (b.nodes, b.prim_refs, b.sah_cost));
    }
}

#[test]
fn bad_scene_fails_before_any_work() {
    let out = out_dir("bad");
    let scenes = vec!["builtin:tetra:3".to_string(), "no/such/scene.obj".to_string()];
    let o = run(&out, &scenes, &[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no/such/scene.obj"), "{err}");
    assert!(!out.join("results.csv").exists(), "work was done before the bad scene was found");
    for bad in ["builtin:nosuch", "builtin:tetra:99", "builtin:tetra:x", "scene.xyz"] {
        let o = run(&out, &[bad.to_string()], &[]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
    let o = kdsample(&["experiment", "--percents", "0,50", "--out", out.to_str().unwrap(), "builtin:tetra:3"]);
    assert_eq!(o.status.code(), Some(2));
}
