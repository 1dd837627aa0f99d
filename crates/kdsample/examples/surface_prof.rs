//! Times the surface queries (every hit along a ray, closest points, occupancy) on a scene:
//! `cargo run --release --example surface_prof -- SCENE [N] [ROUNDS]` (N rays and N points, default
//! 1,000,000; the median of ROUNDS rounds, default 3; `ONLY=count_intersections` times one query). Rays come from a camera outside the box through
//! the scene; points are uniform in its box, as `python/bench.py` draws them.

use std::time::Instant;

use glam::Vec3;
use kdsample::kdtree::traverse::RayCounters;
use kdsample::{Accel, BuildParams, Preset, Ray, Scene};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(args.get(1).map_or("builtin:mountain:8", String::as_str)).expect("scene");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let accel = Accel::build(&scene, &BuildParams::preset(Preset::Fast)).expect("build");
    let (lo, ext) = (scene.bounds.lo, scene.bounds.extent());
    // A simple LCG: the same points every run, no dependency.
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut unit = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let points: Vec<Vec3> = (0..n).map(|_| lo + Vec3::new(unit(), unit(), unit()) * ext).collect();
    let eye = scene.bounds.center() + ext * Vec3::new(0.9, 0.75, 1.5);
    let rays: Vec<Ray> = points.iter().map(|&p| Ray::new(eye, p - eye)).collect();
    // ONLY=name times just that query (for `perf record`).
    let only = std::env::var("ONLY").ok();
    let time = |name: &str, f: &dyn Fn() -> usize| {
        if only.as_deref().is_some_and(|o| o != name) {
            return;
        }
        let mut ts = Vec::new();
        let mut out = 0;
        for _ in 0..rounds {
            let t0 = Instant::now();
            out = f();
            ts.push(t0.elapsed().as_secs_f64());
        }
        let t = median(ts);
        println!("{name:24} {t:8.3} s  {:7.2} M/s  (result {out})", n as f64 / t * 1e-6);
    };
    println!("{}: {} triangles, {} nodes", scene.name, scene.triangles.len(), accel.stats().nodes);
    // Work per ray: nodes visited and triangles tested, closest hit against every hit.
    let (ta, tris) = (accel.triangle_accel(), scene.triangle_soup());
    let (mut closest, mut all, mut buf) = (RayCounters::default(), RayCounters::default(), Vec::new());
    for r in rays.iter().take(100_000) {
        ta.closest_hit(r, &mut closest);
        ta.all_hits(r, &tris, &mut buf, &mut all);
    }
    let mut near = RayCounters::default();
    for &p in points.iter().take(20_000) {
        ta.nearest(p, &mut near);
    }
    println!("per point: closest point {:.1} nodes {:.1} tests", near.nodes as f64 / 2e4, near.tests as f64 / 2e4);
    let per = |c: &RayCounters| (c.nodes as f64 / 1e5, c.tests as f64 / 1e5);
    println!(
        "per ray: closest hit {:.1} nodes {:.1} tests; every hit {:.1} nodes {:.1} tests",
        per(&closest).0,
        per(&closest).1,
        per(&all).0,
        per(&all).1
    );
    time("closest_hits", &|| accel.closest_hits(&rays).iter().filter(|h| h.is_some()).count());
    time("count_intersections", &|| accel.count_intersections(&rays).iter().map(|&c| c as usize).sum());
    time("list_intersections", &|| accel.list_intersections(&rays).hits.len());
    time("occupancy", &|| accel.occupancy(&points, 1).iter().filter(|&&o| o).count());
    time("closest_points", &|| accel.closest_points(&points).iter().filter(|c| c.is_some()).count());
}
