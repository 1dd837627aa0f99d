//! Kill-safe experiment runs: SIGKILL at random moments (before, during and between rows) and then
//! `--resume` leaves every row exactly once, equal (timings aside) to an uninterrupted run's; Ctrl-C
//! (SIGINT) stops after the finished rows and says how to resume; a second run on a folder in use stops
//! at once naming the first's pid; a stale lock is taken over; an unwritable folder is one clear error.
#![cfg(unix)]

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;
mod runs;
use common::check_success;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("killsafe-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Small scenes, 56 rows with 2 seeds, well under a second on an idle machine.
fn args(out: &Path) -> Vec<String> {
    args_seeds(out, "2")
}

fn args_seeds(out: &Path, seeds: &str) -> Vec<String> {
    let mut v: Vec<String> = [
        "experiment",
        "builtin:tetra:5",
        "builtin:city:2",
        "--percents",
        "100,50,10",
        "--seeds",
        seeds,
        // The row counts below hold with or without Embree compiled in.
        "--full-builders",
        "pruned",
        "--ray-view",
        "16",
        "--quiet",
        "--out",
    ]
    .map(String::from)
    .to_vec();
    v.push(out.to_str().unwrap().to_string());
    v
}

const ROWS: usize = 2 * 2 * (2 * 3 + 1) * 2;

fn spawn(out: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(args(out))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn kdsample")
}

/// Header and records with the columns that measure time or memory emptied, the header first.
fn rows_without_timings(path: &Path) -> Vec<Vec<String>> {
    let (head, mut rows) = runs::rows_without_timings(path);
    rows.insert(0, head);
    rows
}

/// The first five columns (scene, kind, preset, percent, seed) and the mode: a row's identity.
fn keys(rows: &[Vec<String>]) -> Vec<String> {
    let head = &rows[0];
    let mode = head.iter().position(|h| h == "mode").unwrap();
    rows[1..].iter().map(|r| format!("{:?} {}", &r[..5], r[mode])).collect()
}

/// xorshift from a seed printed by the test, so a failing schedule can be replayed (KILLSAFE_SEED).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

fn kill(child: &Child, sig: libc::c_int) {
    // SAFETY: signalling a child this test spawned and has not yet waited for.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

#[test]
fn sigkill_at_random_moments_then_resume_equals_an_uninterrupted_run() {
    let base = dir("sigkill");
    let reference = base.join("reference");
    let t0 = Instant::now();
    check_success(&spawn(&reference, &[]).wait_with_output().unwrap());
    let full = t0.elapsed();
    let want = rows_without_timings(&reference.join("results.csv"));
    assert_eq!(want.len() - 1, ROWS);

    let seed = std::env::var("KILLSAFE_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or_else(|| {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64 | 1
    });
    eprintln!("kill schedule seed {seed} (KILLSAFE_SEED={seed} replays it); uninterrupted run {full:?}");
    let mut rng = Rng(seed);
    let out = base.join("killed");
    // Kills at once (before any row), then at random moments up to past a whole run's time: several land
    // while a row is built or results.csv is rewritten, others between rows.
    let mut times = vec![Duration::ZERO, Duration::from_millis(2)];
    for _ in 0..8 {
        let ms = full.as_millis().max(50) as u64 * 12 / 10;
        times.push(Duration::from_millis(rng.next() % ms));
    }
    let mut stale_seen = false;
    for (i, t) in times.iter().enumerate() {
        let child = spawn(&out, &["--resume"]);
        std::thread::sleep(*t);
        kill(&child, libc::SIGKILL);
        let o = child.wait_with_output().unwrap();
        stale_seen |= String::from_utf8_lossy(&o.stderr).contains("stale lock");
        // Whatever moment the kill came, results.csv is whole: parsable rows, each once.
        let csv = out.join("results.csv");
        if csv.exists() {
            let got = rows_without_timings(&csv);
            let k = keys(&got);
            let mut unique = k.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), k.len(), "kill {i} at {t:?}: duplicated rows");
            for r in &got[1..] {
                assert!(want[1..].contains(r), "kill {i} at {t:?}: a row differs from the reference's: {r:?}");
            }
        }
    }
    let o = spawn(&out, &["--resume"]).wait_with_output().unwrap();
    check_success(&o);
    stale_seen |= String::from_utf8_lossy(&o.stderr).contains("stale lock");
    // Kills after the lock was written leave it stale: a later run takes it over and says so.
    assert!(stale_seen, "no run reported taking over a stale lock");
    let got = rows_without_timings(&out.join("results.csv"));
    assert_eq!(got, want, "after kills and --resume the rows differ from an uninterrupted run's");
    for f in ["summary.csv", "results.json", "report.md"] {
        assert!(out.join(f).is_file(), "{f} missing after resume");
    }
    assert_eq!(std::fs::read_to_string(out.join(".kdsample.lock")).unwrap(), "", "lock released");
}

#[test]
fn ctrl_c_stops_after_the_finished_rows_and_says_how_to_resume() {
    let base = dir("sigint");
    let out = base.join("run");
    // A run long enough to be stopped in the middle: more seeds.
    let child = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(args_seeds(&out, "6"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let csv = out.join("results.csv");
    let t0 = Instant::now();
    while !csv.exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    kill(&child, libc::SIGINT);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let rows = rows_without_timings(&csv).len() - 1;
    if o.status.success() {
        // The run finished before the signal arrived (a very fast machine): nothing to check.
        assert_eq!(rows, ROWS * 3);
        return;
    }
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("stopping after the current row"), "{err}");
    assert!(err.contains(&format!("interrupted: {rows} of {} rows are in", ROWS * 3)), "{err}");
    assert!(err.contains("--resume") && err.contains("--seeds 6"), "the resume command: {err}");
    assert!(rows > 0 && rows < ROWS * 3);
    assert!(!out.join("report.md").exists(), "an interrupted run writes no report");
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args_seeds(&out, "6")).arg("--resume").output().unwrap();
    check_success(&o);
    assert_eq!(rows_without_timings(&csv).len() - 1, ROWS * 3);
}

#[test]
fn a_second_run_on_a_folder_in_use_stops_at_once_naming_the_first() {
    let base = dir("lock");
    let out = base.join("run");
    let first = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(args_seeds(&out, "20"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lock = out.join(".kdsample.lock");
    let t0 = Instant::now();
    while std::fs::read_to_string(&lock).map_or(true, |s| s.trim().is_empty()) && t0.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(2));
    }
    let t1 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args(&out)).arg("--resume").output().unwrap();
    let second = t1.elapsed();
    let first_done = first.id();
    kill(&first, libc::SIGKILL);
    let _ = first.wait_with_output();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("in use by process {first_done}")), "{err}");
    assert!(second < Duration::from_secs(5), "the second run took {second:?}");
    // The first was killed: its lock is stale, and the next run takes it over and says so.
    assert_eq!(std::fs::read_to_string(&lock).unwrap().trim(), first_done.to_string());
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(["experiment", "builtin:tetra:2", "--percents", "100", "--seeds", "1", "--no-trace", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    check_success(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("taking over the stale lock") && err.contains(&first_done.to_string()), "{err}");
}

#[test]
fn an_unwritable_output_folder_is_one_clear_error_before_any_work() {
    let base = dir("unwritable");
    std::fs::create_dir_all(&base).unwrap();
    let file = base.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    for out in [file.join("sub"), file.clone()] {
        let t0 = Instant::now();
        // A scene that takes a while to build: the error must come before it.
        let o = Command::new(env!("CARGO_BIN_EXE_kdsample"))
            .args(["experiment", "builtin:city:80", "--percents", "100", "--seeds", "1", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("output folder") && err.contains(out.to_str().unwrap()), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    }
    // A read-only file system (where there is one to try: /proc refuses new folders even for root).
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(["experiment", "builtin:city:80", "--quiet", "--out", "/proc/kdsample-never"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot create output folder /proc/kdsample-never"), "{err}");
}
