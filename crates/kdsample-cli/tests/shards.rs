//! `kdsample experiment --shard K/N` and `experiment merge`: three shards run concurrently and merged
//! equal a single run's rows (timing columns aside) and files; the shards split the rows without overlap;
//! bad `--shard` values and shards of different runs are clear errors; a merge with a shard left out
//! reports the missing rows and exits 1.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;
use common::check_success;
mod runs;
use runs::rows_without_timings;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn kdsample(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("shards-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Small scenes, two percents, two seeds, a tiny view, the pruned full build alone (with or without
/// Embree compiled in): seconds per run.
const RUN: [&str; 13] = [
    "experiment",
    "builtin:tetra:3",
    "builtin:city:1",
    "--percents",
    "100,20",
    "--seeds",
    "2",
    "--full-builders",
    "pruned",
    "--ray-view",
    "16",
    "--quiet",
    "--out",
];

fn spawn(out: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(RUN)
        .arg(out)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn kdsample")
}

#[test]
fn three_concurrent_shards_merge_into_the_single_run() {
    let base = dir("three");
    let shards: Vec<PathBuf> = (1..=3).map(|k| base.join(format!("shard{k}"))).collect();
    let single = base.join("single");
    let mut children: Vec<_> =
        shards.iter().enumerate().map(|(i, d)| spawn(d, &["--shard", &format!("{}/3", i + 1)])).collect();
    children.push(spawn(&single, &[]));
    for c in children {
        check_success(&c.wait_with_output().unwrap());
    }
    // The shards split the rows: none empty, none shared, all of them together.
    let mut all = Vec::new();
    for (i, d) in shards.iter().enumerate() {
        let (_, rows) = rows_without_timings(&d.join("results.csv"));
        assert!(!rows.is_empty(), "shard {} has no rows", i + 1);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("results.json")).unwrap()).unwrap();
        assert_eq!(json["context"]["shard"], serde_json::json!({"index": i + 1, "count": 3}));
        assert_eq!(json["context"]["run"]["scenes"], serde_json::json!(["builtin:tetra:3", "builtin:city:1"]));
        all.extend(rows);
    }
    let merged = base.join("merged");
    let args: Vec<&str> = ["experiment", "merge", merged.to_str().unwrap()]
        .into_iter()
        .chain(shards.iter().map(|d| d.to_str().unwrap()))
        .collect();
    let o = kdsample(&args);
    check_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("merged 3 folders: 40 of 40 rows (0 duplicated, 0 missing)"), "{err}");
    let (head_m, rows_m) = rows_without_timings(&merged.join("results.csv"));
    let (head_s, rows_s) = rows_without_timings(&single.join("results.csv"));
    assert_eq!(head_m, head_s);
    // scenes x kinds x (modes x percents + the pruned full build) x seeds.
    assert_eq!(rows_m.len(), 2 * 2 * (2 * 2 + 1) * 2);
    assert_eq!(rows_m, rows_s, "merged rows differ from the single run's");
    all.sort();
    let mut sorted = rows_s.clone();
    sorted.sort();
    assert_eq!(all, sorted, "the shards' rows together are the single run's, each once");
    // The same files as a single run: summary, JSON, report and every plot (heatmaps included).
    for f in ["summary.csv", "results.json", "report.md"] {
        assert!(merged.join(f).is_file(), "{f} missing");
    }
    let list = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d.join("plots"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    };
    assert_eq!(list(&merged), list(&single));
    assert!(list(&merged).iter().any(|f| f.contains("heatmap")));
    let summary = |d: &Path| rows_without_timings(&d.join("summary.csv")).1.len();
    assert_eq!(summary(&merged), summary(&single));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 40);
    assert_eq!(json["context"]["merged_from"].as_array().unwrap().len(), 3);
    assert_eq!(json["context"]["shard"], serde_json::Value::Null);

    // One shard left out: the missing rows are named and the exit status is 1.
    let partial = base.join("partial");
    let o = kdsample(&[
        "experiment",
        "merge",
        partial.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shards not given: 3/3") && err.contains("rows missing"), "{err}");
    // The same shard twice: duplicates reported and dropped.
    let twice = base.join("twice");
    let mut args: Vec<&str> = vec!["experiment", "merge", twice.to_str().unwrap()];
    args.extend(shards.iter().map(|d| d.to_str().unwrap()));
    args.push(shards[0].to_str().unwrap());
    let o = kdsample(&args);
    check_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("shard 1/3 is given 2 times") && err.contains("duplicated rows"), "{err}");
    assert_eq!(rows_without_timings(&twice.join("results.csv")).1, rows_s);

    // A shard of another run: refused, naming the folders and the parameter.
    let other = base.join("other");
    let o = kdsample(&[
        "experiment",
        "builtin:tetra:3",
        "builtin:city:1",
        "--percents",
        "100,10",
        "--seeds",
        "2",
        "--ray-view",
        "16",
        "--quiet",
        "--shard",
        "3/3",
        "--out",
        other.to_str().unwrap(),
    ]);
    check_success(&o);
    let bad = base.join("bad");
    let o = kdsample(&[
        "experiment",
        "merge",
        bad.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        other.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("not shards of one run") && err.contains("percents") && err.contains("other"), "{err}");
    assert!(!bad.join("results.csv").exists());
}

#[test]
fn bad_shard_values_and_folders_are_clear_errors() {
    for (v, want) in [
        ("4/3", "shard K must be from 1 to 3"),
        ("0/3", "shard K must be from 1 to 3"),
        ("2", "expected K/N"),
        ("a/3", "expected K/N"),
        ("1/0", "at least 1"),
    ] {
        let o = kdsample(&["experiment", "builtin:tetra:2", "--shard", v, "--out", "/nonexistent/never"]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want) && !err.contains("panicked"), "{v}: {err}");
    }
    let d = dir("nojson");
    std::fs::create_dir_all(&d).unwrap();
    let out = dir("nojson-out");
    let o = kdsample(&["experiment", "merge", out.to_str().unwrap(), d.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("results.json") && err.contains("--resume") && !err.contains("panicked"), "{err}");
    let o = kdsample(&["experiment", "merge", out.to_str().unwrap(), "/nonexistent/shard"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("no such folder"));
}

#[test]
fn one_shard_of_one_is_the_whole_run() {
    let a = dir("one-of-one");
    let o = kdsample(&[
        "experiment",
        "builtin:tetra:2",
        "--percents",
        "100,50",
        "--seeds",
        "1",
        "--no-trace",
        "--quiet",
        "--shard",
        "1/1",
        "--out",
        a.to_str().unwrap(),
    ]);
    check_success(&o);
    assert_eq!(rows_without_timings(&a.join("results.csv")).1.len(), 2 * (2 * 2 + 1));
    // More shards than rows: an empty shard still writes its folder, and the merge takes it.
    let base = dir("empty");
    let one = ["experiment", "builtin:tetra:2", "--percents", "100", "--seeds", "1", "--kind", "triangles"];
    let one: Vec<&str> =
        one.into_iter().chain(["--modes", "refill", "--full-builders", "none", "--no-trace", "--quiet"]).collect();
    let mut dirs = Vec::new();
    for k in 1..=2 {
        let d = base.join(format!("s{k}"));
        let shard = format!("{k}/2");
        let o = kdsample(&[&one[..], &["--shard", &shard, "--out", d.to_str().unwrap()]].concat());
        check_success(&o);
        dirs.push(d);
    }
    let (head, rows) = rows_without_timings(&dirs[1].join("results.csv"));
    assert!(rows.is_empty() && head.contains(&"sah_cost".to_string()), "{head:?}");
    let m = base.join("merged");
    let o =
        kdsample(&["experiment", "merge", m.to_str().unwrap(), dirs[0].to_str().unwrap(), dirs[1].to_str().unwrap()]);
    check_success(&o);
    assert_eq!(rows_without_timings(&m.join("results.csv")).1.len(), 1);
}

#[test]
fn plan_deals_every_row_once_and_writes_nothing() {
    let out = dir("plan-never-written");
    let o = kdsample(&[
        "experiment",
        "builtin:tetra:3",
        "builtin:mountain:4",
        "--quick",
        "--plan",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.exists(), "--plan wrote its output folder");
    let text = String::from_utf8_lossy(&o.stdout);
    let total: usize = text.lines().next().unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
    let shards: Vec<&str> = text.lines().filter(|l| l.contains("/4 ")).collect();
    assert_eq!(shards.len(), 4, "{text}");
    let rows: usize = shards.iter().map(|l| l.split_whitespace().nth(1).unwrap().parse::<usize>().unwrap()).sum();
    assert_eq!(rows, total, "{text}");
    let share: f64 =
        shards.iter().map(|l| l.split_whitespace().nth(2).unwrap().trim_end_matches('%').parse::<f64>().unwrap()).sum();
    assert!((share - 100.0).abs() < 0.3, "{text}");
    for (args, want) in
        [(vec!["--plan", "0"], "at least 1"), (vec!["--plan", "2", "--shard", "1/2"], "cannot be used with")]
    {
        let o = kdsample(&[&["experiment", "builtin:tetra:2"][..], &args].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want) && !err.contains("panicked"), "{args:?}: {err}");
    }
}
