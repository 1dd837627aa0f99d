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
