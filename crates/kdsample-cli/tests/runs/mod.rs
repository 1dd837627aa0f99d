//! Helpers for the tests that compare experiment runs (`mod runs;`).

use std::path::Path;

/// A results.csv as header + records with the columns that measure time (or memory) emptied.
pub fn rows_without_timings(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let timing: Vec<bool> = head
        .iter()
        .map(|h| h.contains("seconds") || h.contains("mrays") || h.starts_with("trace_") || h == "peak_rss_bytes")
        .collect();
    let rows = rd
        .records()
        .map(|r| r.unwrap().iter().zip(&timing).map(|(v, t)| if *t { String::new() } else { v.to_string() }).collect())
        .collect();
    (head, rows)
}

/// PATH with this build's `kdsample` first, for shell blocks and the jobs they start.
#[allow(dead_code)] // not every test file that has `mod runs;` starts a shell
pub fn path_with_kdsample() -> std::ffi::OsString {
    let bin = Path::new(env!("CARGO_BIN_EXE_kdsample")).parent().unwrap().to_path_buf();
    let rest = std::env::var_os("PATH").unwrap_or_default();
    std::env::join_paths(std::iter::once(bin).chain(std::env::split_paths(&rest))).unwrap()
}
