//! Profiling harness: builds once, then traces the standard view's primary or shadow rays repeatedly.
use kdsample::bench::ViewRays;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let scene = Scene::load(&args.next().expect("SCENE")).expect("scene loads");
    let which = args.next().unwrap_or_else(|| "shadow".into());
    let tris = scene.triangle_soup();
    let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
    let rays = ViewRays::new(&accel, &tris);
    for _ in 0..5 {
        let t0 = Instant::now();
        let n = if which == "shadow" {
            rays.shadow.iter().filter(|r| accel.any_hit(r, &mut NoCounters)).count()
        } else {
            rays.primary.iter().filter(|r| accel.closest_hit(r, &mut NoCounters).is_some()).count()
        };
        let len = if which == "shadow" { rays.shadow.len() } else { rays.primary.len() };
        println!("{which}: {:.2} Mrays/s ({n} hits)", len as f64 / t0.elapsed().as_secs_f64() * 1e-6);
    }
}
