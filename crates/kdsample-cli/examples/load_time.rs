//! Times `Scene::load` on the given files (default: the shared scenes), e.g.
//! `cargo run --release --example load_time -- ../shared/scenes/dragon_vrip.ply.gz`.
use std::time::Instant;

use kdsample::scene::Scene;

fn main() {
    let mut specs: Vec<String> = std::env::args().skip(1).collect();
    if specs.is_empty() {
        let dir = std::env::var("KDSAMPLE_SCENES").unwrap_or_else(|_| "../shared/scenes".into());
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path().display().to_string()).collect())
            .unwrap_or_default();
        files.retain(|f| !f.ends_with(".md"));
        files.sort();
        specs = files;
    }
    for spec in specs {
        let t = Instant::now();
        match Scene::load(&spec) {
            Ok(s) => println!(
                "{spec}: {} vertices, {} triangles (+{} degenerate) in {:.3} s",
                s.positions.len(),
                s.triangles.len(),
                s.degenerate_skipped,
                t.elapsed().as_secs_f64()
            ),
            Err(e) => println!("{spec}: error after {:.3} s: {e}", t.elapsed().as_secs_f64()),
        }
    }
}
