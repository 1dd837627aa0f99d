//! The shell examples in README.md and docs/*.md run as written, with this build's `kdsample` first on
//! the PATH, in an empty folder holding a small `mesh.ply` (a renamed command, flag or output breaks
//! this test, not a reader's run). A block right after `<!-- not run: REASON -->` is skipped (CI runs
//! cargo and pip itself), and so is one after `<!-- run by tests/cluster.rs: ... -->` (the Slurm and Ray
//! recipes, run there against the daemons that test starts). The GNU parallel recipe's merged output must
//! equal a single run's (timing columns aside).

mod runs;

use std::path::{Path, PathBuf};
use std::process::Command;

use runs::{path_with_kdsample, rows_without_timings};

/// (document, line, code, skipped) of every ```sh block.
fn shell_blocks() -> Vec<(String, usize, String, bool)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut docs = vec![root.join("README.md")];
    let mut more: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    more.sort();
    docs.extend(more);
    let mut out = Vec::new();
    for doc in docs {
        let text = std::fs::read_to_string(&doc).expect("read doc");
        let name = doc.file_name().unwrap().to_string_lossy().into_owned();
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            if lines[i].trim() == "```sh" {
                let skipped = i > 0
                    && lines[..i].iter().rev().find(|l| !l.trim().is_empty()).is_some_and(|l| {
                        l.starts_with("<!-- not run:") || l.starts_with("<!-- run by tests/cluster.rs")
                    });
                let end = (i + 1..lines.len()).find(|&j| lines[j].trim() == "```").expect("closed block");
                out.push((name.clone(), i + 1, lines[i + 1..end].join("\n"), skipped));
                i = end;
            }
            i += 1;
        }
    }
    out
}

/// A small closed mesh (an octahedron) as ASCII PLY.
const MESH: &str = "ply\nformat ascii 1.0\nelement vertex 6\nproperty float x\nproperty float y\nproperty float z\n\
element face 8\nproperty list uchar uint vertex_indices\nend_header\n1 0 0\n-1 0 0\n0 1 0\n0 -1 0\n0 0 1\n0 0 -1\n\
3 0 2 4\n3 2 1 4\n3 1 3 4\n3 3 0 4\n3 2 0 5\n3 1 2 5\n3 3 1 5\n3 0 3 5\n";

fn run_block(dir: &Path, code: &str) -> std::process::Output {
    Command::new("bash")
        .args(["-euo", "pipefail", "-c", code])
        .current_dir(dir)
        .env("PATH", path_with_kdsample())
        .env("KDSAMPLE_PROGRESS_AFTER", "3600")
        // The examples' outputs are checked, not their times: two timing passes per tree.
        .env("KDSAMPLE_MIN_TRACE_SECONDS", "0")
        .output()
        .expect("run bash")
}

fn has_parallel() -> bool {
    Command::new("parallel").arg("--version").output().is_ok_and(|o| o.status.success())
}

#[test]
fn every_shell_example_in_the_docs_runs() {
    let blocks = shell_blocks();
    assert!(blocks.iter().filter(|b| !b.3).count() >= 2, "too few runnable shell blocks: {blocks:?}");
    let mut recipes = 0;
    for (doc, line, code, skipped) in blocks {
        if skipped {
            eprintln!("skipped: {doc}:{line} (marked not run here)");
            continue;
        }
        if code.contains("parallel ") && !has_parallel() {
            eprintln!("skipped: {doc}:{line} (GNU parallel not installed)");
            continue;
        }
        let dir = std::env::temp_dir().join(format!("kdsample-docs-{}-{doc}-{line}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("mesh.ply"), MESH).unwrap();
        let o = run_block(&dir, &code);
        assert!(
            o.status.success(),
            "{doc}:{line} failed ({:?}):\n{code}\nstdout: {}\nstderr: {}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        if let Some(at) = code.find("kdsample experiment ").filter(|_| code.contains(" --shard {}/3")) {
            // The recipe's merged run equals one run of the same experiment (its arguments before --shard).
            let args = &code[at..at + code[at..].find(" --shard").expect("--shard")];
            let single = run_block(&dir, &format!("{args} --quiet --out single"));
            assert!(single.status.success(), "{}", String::from_utf8_lossy(&single.stderr));
            let (head_m, rows_m) = rows_without_timings(&dir.join("results/results.csv"));
            let (head_s, rows_s) = rows_without_timings(&dir.join("single/results.csv"));
            assert_eq!(head_m, head_s);
            assert!(!rows_s.is_empty());
            assert_eq!(rows_m, rows_s, "{doc}:{line}: the merged shards differ from a single run");
            recipes += 1;
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(recipes >= 1 || !has_parallel(), "no GNU parallel recipe was checked against a single run");
}
