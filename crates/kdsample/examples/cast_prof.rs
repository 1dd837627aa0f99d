//! Times the closest-hit batch of one pinhole view (Open3D's `create_rays_pinhole` camera, as
//! `python/bench.py --table` draws it) in its parts: the walk alone, the walk noting start leaves,
//! with the hits' records (normal, face), and collected into vectors: `cargo run --release --example cast_prof -- SCENE [SIZE] [ROUNDS]`.

use std::time::Instant;

use glam::Vec3;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::scene::view::StandardView;
use kdsample::{Accel, BuildParams, Preset, Ray, Scene};
use rayon::prelude::*;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(args.get(1).map_or("builtin:mountain:8", String::as_str)).expect("scene");
    let size: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    let accel = Accel::build(&scene, &BuildParams::preset(Preset::Fast)).expect("build");
    // bench.py's camera: 45 degrees, from the diagonal's length along (0.6, 0.5, 1) at the box's centre.
    let (c, d) = (scene.bounds.center(), scene.bounds.extent().length());
    let eye = c + d * Vec3::new(0.6, 0.5, 1.0).normalize();
    let view = StandardView::look_at(eye, c, Vec3::Y, 45.0, eye, d).expect("a camera").with_size(size, size);
    let rays = view.primary_rays();
    let ta = accel.triangle_accel();
    // Hits found by `trace` over packets of 8 neighbouring rays, in parallel.
    let packets = |trace: &(dyn Fn(&[Ray]) -> usize + Sync)| -> usize { rays.par_chunks(8).map(trace).sum() };
    type Run<'a> = (&'a str, Box<dyn Fn() -> usize + 'a>);
    let runs: Vec<Run> = vec![
        (
            "walk",
            Box::new(|| {
                packets(&|c| ta.closest_hits_packet_untracked(c, &mut NoCounters)[..c.len()].iter().flatten().count())
            }),
        ),
        (
            "walk + start leaves",
            Box::new(|| {
                packets(&|c| {
                    ta.closest_hits_packet(c, &mut NoCounters)[..c.len()].iter().filter(|h| h.0.is_some()).count()
                })
            }),
        ),
        (
            "walk + records, summed",
            Box::new(|| {
                packets(&|c| {
                    let hits = accel.closest_hits_leaf_packet(c);
                    hits[..c.len()]
                        .iter()
                        .filter(|h| h.0.is_some_and(|h| h.normal.x > -2.0 && h.face != u32::MAX))
                        .count()
                })
            }),
        ),
        ("hit records", Box::new(|| accel.closest_hits(&rays).iter().flatten().count())),
        ("hit records + leaves", Box::new(|| accel.closest_hits_leaf(&rays).iter().filter(|h| h.0.is_some()).count())),
    ];
    let mut times = vec![Vec::new(); runs.len()];
    let mut out = vec![0; runs.len()];
    for _ in 0..rounds {
        for (k, (_, f)) in runs.iter().enumerate() {
            let t0 = Instant::now();
            out[k] = f();
            times[k].push(t0.elapsed().as_secs_f64());
        }
    }
    println!("{}: {} triangles, {} rays", scene.name, scene.triangles.len(), rays.len());
    for (k, (name, _)) in runs.iter().enumerate() {
        println!("{name:24} {:8.4} s  (hits {})", median(times[k].clone()), out[k]);
    }
}
