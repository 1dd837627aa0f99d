//! Times the closest-hit batch of one pinhole view (Open3D's `create_rays_pinhole` camera, as
//! `python/bench.py --table` draws it) in its parts: the walk alone, the walk noting start leaves,
//! and with the hits' records (normal, face): `cargo run --release --example cast_prof -- SCENE [SIZE] [ROUNDS]`.

use std::time::Instant;

use glam::Vec3;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::{Accel, BuildParams, Preset, Ray, Scene};
use rayon::prelude::*;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(args.get(1).map_or("builtin:mountain:8", String::as_str)).expect("scene");
    let size: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    let accel = Accel::build(&scene, &BuildParams::preset(Preset::Fast)).expect("build");
    let (c, d) = (scene.bounds.center(), scene.bounds.extent().length());
    let eye = c + d * Vec3::new(0.6, 0.5, 1.0).normalize();
    let fwd = (c - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let f = 0.5 * size as f32 / (22.5f32.to_radians()).tan();
    let rays: Vec<Ray> = (0..size * size)
        .map(|i| {
            let (x, y) = ((i % size) as f32 + 0.5 - size as f32 / 2.0, (i / size) as f32 + 0.5 - size as f32 / 2.0);
            Ray::new(eye, fwd * f + right * x - up * y)
        })
        .collect();
    let ta = accel.triangle_accel();
    let tris = scene.triangle_soup();
    let faces = scene.face_ids.clone();
    type Run<'a> = (&'a str, Box<dyn Fn() -> usize + 'a>);
    let runs: Vec<Run> = vec![
        (
            "walk",
            Box::new(|| {
                rays.par_chunks(8)
                    .map(|c| {
                        ta.closest_hits_packet_untracked(c, &mut NoCounters)
                            .iter()
                            .take(c.len())
                            .filter(|h| h.is_some())
                            .count()
                    })
                    .sum()
            }),
        ),
        (
            "walk + start leaves",
            Box::new(|| {
                rays.par_chunks(8)
                    .map(|c| {
                        ta.closest_hits_packet(c, &mut NoCounters)
                            .iter()
                            .take(c.len())
                            .filter(|h| h.0.is_some())
                            .count()
                    })
                    .sum()
            }),
        ),
        (
            "walk + leaves + normal",
            Box::new(|| {
                rays.par_chunks(8)
                    .map(|c| {
                        ta.closest_hits_packet(c, &mut NoCounters)
                            .iter()
                            .take(c.len())
                            .filter(|h| {
                                h.0.is_some_and(|h| {
                                    let [a, b, c] = tris[h.prim as usize];
                                    (b - a).cross(c - a).normalize_or_zero().x > -2.0
                                })
                            })
                            .count()
                    })
                    .sum()
            }),
        ),
        (
            "walk + leaves + face",
            Box::new(|| {
                rays.par_chunks(8)
                    .map(|c| {
                        ta.closest_hits_packet(c, &mut NoCounters)
                            .iter()
                            .take(c.len())
                            .filter(|h| h.0.is_some_and(|h| faces[h.prim as usize] != u32::MAX))
                            .count()
                    })
                    .sum()
            }),
        ),
        (
            "walk + records, summed",
            Box::new(|| {
                rays.par_chunks(8)
                    .map(|c| {
                        accel
                            .closest_hits_leaf_packet(c)
                            .iter()
                            .take(c.len())
                            .filter(|h| h.0.is_some_and(|h| h.normal.x > -2.0 && h.face != u32::MAX))
                            .count()
                    })
                    .sum()
            }),
        ),
        ("hit records", Box::new(|| accel.closest_hits(&rays).iter().filter(|h| h.is_some()).count())),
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
