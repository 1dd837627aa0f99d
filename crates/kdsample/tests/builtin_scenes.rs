//! Built-in scenes through the public loader: `builtin:NAME[:SIZE]` specs, counts and errors.

use std::time::Instant;

use kdsample::scene::builtin::{self, triangle_count};
use kdsample::scene::{Scene, SceneError};

#[test]
fn every_builtin_loads_at_a_small_size_without_degenerate_triangles() {
    for info in builtin::list() {
        let size = info.min_size + 1;
        let scene = Scene::load(&format!("builtin:{}:{size}", info.name)).unwrap();
        assert_eq!(scene.degenerate_skipped, 0, "{}", info.name);
        assert_eq!(Some(scene.triangles.len() as u64), triangle_count(info.name, size), "{}", info.name);
        assert!(!scene.bounds.is_empty() && scene.bounds.extent().max_element() <= 200.0, "{}", info.name);
    }
}

#[test]
fn loader_reports_bad_sizes_and_unknown_names() {
    let err = Scene::load("builtin:sphereflake:9").unwrap_err();
    assert!(matches!(err, SceneError::BadBuiltinSize { .. }), "{err}");
    assert!(err.to_string().contains("from 0 to 5"), "{err}");
    let err = Scene::load("builtin:nope").unwrap_err();
    assert!(matches!(err, SceneError::UnknownBuiltin { .. }), "{err}");
}

/// Prints triangles and generation time of every scene at its smallest, default (and neighbours) and largest size.
/// Run with `cargo test --release --test builtin_scenes -- --ignored --nocapture`.
#[test]
#[ignore = "timing table; slow in debug builds"]
fn print_generation_times() {
    println!("{:<12} {:>5} {:>12} {:>10}", "name", "size", "triangles", "ms");
    for info in builtin::list() {
        let d = info.default_size;
        let mut sizes = vec![info.min_size, d.saturating_sub(1).max(info.min_size), d, d + 1, info.max_size];
        sizes.dedup();
        for size in sizes {
            let t = Instant::now();
            let mesh = builtin::generate_size(info.name, size).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            assert_eq!(Some(mesh.triangles.len() as u64), triangle_count(info.name, size));
            let mark = if size == info.default_size { " (default)" } else { "" };
            println!("{:<12} {:>5} {:>12} {:>10.1}{mark}", info.name, size, mesh.triangles.len(), ms);
        }
    }
}
