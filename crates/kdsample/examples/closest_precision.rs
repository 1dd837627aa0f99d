//! Closest points, for comparing their precision and speed with other libraries'.
//!
//! `cargo run --release --example closest_precision -- points POSITIONS FACES QUERIES OUT` reads a
//! mesh (POSITIONS: little-endian f32 x y z per vertex; FACES: u32 triples) and query points (f32
//! triples), and writes each query's closest point to OUT (f32 triples; NaN for none), for a script
//! to score against a float64 reference.
//!
//! `cargo run --release --example closest_precision -- speed [SCENE] [N] [ROUNDS]` times
//! `Accel::closest_points` for N points uniform in the scene's box (default: the dragon,
//! `../shared/scenes/dragon_vrip.ply.gz`, 200,000 points, the median of 5 rounds).

use std::path::Path;
use std::time::Instant;

use glam::Vec3;
use kdsample::{Accel, BuildParams, Preset, Scene};

fn read_f32(path: &str) -> Vec<f32> {
    let bytes = std::fs::read(path).expect("read");
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
}

fn read_u32(path: &str) -> Vec<u32> {
    let bytes = std::fs::read(path).expect("read");
    bytes.chunks_exact(4).map(|b| u32::from_le_bytes(b.try_into().unwrap())).collect()
}

fn points(args: &[String]) {
    let positions: Vec<[f32; 3]> = read_f32(&args[0]).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let faces: Vec<[u32; 3]> = read_u32(&args[1]).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let queries: Vec<Vec3> = read_f32(&args[2]).chunks_exact(3).map(Vec3::from_slice).collect();
    let scene = Scene::from_indexed(&positions, &faces).expect("mesh");
    let accel = Accel::build(&scene, &BuildParams::preset(Preset::Fast)).expect("build");
    let out: Vec<u8> = accel
        .closest_points(&queries)
        .iter()
        .flat_map(|c| c.map_or([f32::NAN; 3], |c| c.point.to_array()))
        .flat_map(f32::to_le_bytes)
        .collect();
    std::fs::write(&args[3], out).expect("write");
}

fn speed(args: &[String]) {
    let path = args.first().map_or("../shared/scenes/dragon_vrip.ply.gz", String::as_str);
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let mesh = kdsample::scene::load_mesh(Path::new(path)).expect("load");
    let scene = Scene::from_mesh("scene", mesh, Path::new(path)).expect("scene");
    let accel = Accel::build(&scene, &BuildParams::preset(Preset::Fast)).expect("build");
    let (lo, ext) = (scene.bounds.lo, scene.bounds.extent());
    // A simple LCG: the same points every run.
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut unit = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let pts: Vec<Vec3> = (0..n).map(|_| lo + Vec3::new(unit(), unit(), unit()) * ext).collect();
    let mut ts = Vec::new();
    let mut sum = 0.0f64;
    for _ in 0..rounds {
        let t0 = Instant::now();
        let cps = accel.closest_points(&pts);
        ts.push(t0.elapsed().as_secs_f64());
        sum = cps.iter().flatten().map(|c| c.distance as f64).sum();
    }
    ts.sort_by(f64::total_cmp);
    let t = ts[ts.len() / 2];
    println!(
        "closest_points {} triangles {n} points: {t:.4} s median of {rounds} ({:.2} M/s; sum of distances {sum:.6})",
        scene.triangles.len(),
        n as f64 / t * 1e-6
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("points") if args.len() == 5 => points(&args[1..]),
        Some("speed") => speed(&args[1..]),
        _ => eprintln!("usage: closest_precision points POSITIONS FACES QUERIES OUT | speed [SCENE] [N] [ROUNDS]"),
    }
}
