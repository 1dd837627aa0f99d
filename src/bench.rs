//! `kdsample bench`: median build time and trace throughput on the standard view.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::geometry::{Ray, triangle_normal};
use crate::kdtree::traverse::{NoCounters, RayCounters};
use crate::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use crate::render::StandardView;

/// What `kdsample bench --json` prints. Field names are a stable interface.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub scene: String,
    pub triangles: usize,
    /// Median wall time of `repeat` builds, all threads.
    pub build_seconds: f64,
    pub build_seconds_all: Vec<f64>,
    pub repeat: usize,
    pub primary_mrays_1t: f64,
    pub shadow_mrays_1t: f64,
    pub primary_mrays: f64,
    pub shadow_mrays: f64,
    pub primary_rays: usize,
    pub shadow_rays: usize,
    /// Fraction of primary rays that hit.
    pub hit_fraction: f64,
    /// Fraction of shadow rays that are blocked.
    pub occluded_fraction: f64,
    /// Mean nodes visited per ray, primary and shadow rays together.
    pub nodes_per_ray: f64,
    /// Mean triangles tested per ray, primary and shadow rays together.
    pub tests_per_ray: f64,
    pub primary_nodes_per_ray: f64,
    pub primary_tests_per_ray: f64,
    pub shadow_nodes_per_ray: f64,
    pub shadow_tests_per_ray: f64,
    pub threads: usize,
    pub nodes: usize,
    pub memory_bytes: usize,
    pub sah_cost: f64,
}

/// The standard view's rays for a tree: primary rays, and one shadow ray per primary hit.
pub struct ViewRays {
    pub primary: Vec<Ray>,
    pub shadow: Vec<Ray>,
}

impl ViewRays {
    /// Traces the primary rays once (all threads) to place the shadow rays.
    pub fn new(accel: &TriangleAccel, tris: &[[Vec3; 3]]) -> Self {
        let view = StandardView::new(&accel.tree.bounds);
        let primary = view.primary_rays();
        let shadow = primary
            .par_iter()
            .filter_map(|r| {
                let h = accel.closest_hit(r, &mut NoCounters)?;
                let [a, b, c] = tris[h.prim as usize];
                Some(view.shadow_ray(r, h.t, triangle_normal(a, b, c)))
            })
            .collect();
        ViewRays { primary, shadow }
    }
}

/// Median of a non-empty slice.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Times `f` `runs` times and returns the median seconds.
fn time_median(runs: usize, mut f: impl FnMut()) -> f64 {
    let t: Vec<f64> = (0..runs)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    median(&t)
}

/// Builds `repeat` times and measures trace throughput on the standard view (median of `repeat` runs).
pub fn run(scene: &str, tris: &[[Vec3; 3]], params: &BuildParams, repeat: usize) -> BenchReport {
    let repeat = repeat.max(1);
    let mut builds = Vec::with_capacity(repeat);
    let mut tree = None;
    for _ in 0..repeat {
        let t = KdTree::build(&Triangles(tris), params);
        builds.push(t.build_seconds);
        tree = Some(t);
    }
    let accel = TriangleAccel::new(tree.expect("repeat >= 1"), tris);
    let rays = ViewRays::new(&accel, tris);
    let closest = |r: &Ray| accel.closest_hit(r, &mut NoCounters).is_some() as usize;
    let occluded = |r: &Ray| accel.any_hit(r, &mut NoCounters) as usize;
    let mut hits = 0;
    let p1 = time_median(repeat, || hits = rays.primary.iter().map(closest).sum());
    let mut blocked = 0;
    let s1 = time_median(repeat, || blocked = rays.shadow.iter().map(occluded).sum());
    let pn = time_median(repeat, || hits = rays.primary.par_iter().map(closest).sum());
    let sn = time_median(repeat, || blocked = rays.shadow.par_iter().map(occluded).sum());
    let mut pc = RayCounters::default();
    for r in &rays.primary {
        accel.closest_hit(r, &mut pc);
    }
    let mut sc = RayCounters::default();
    for r in &rays.shadow {
        accel.any_hit(r, &mut sc);
    }
    let all_rays = (rays.primary.len() + rays.shadow.len()) as f64;
    let per = |x: u64, n: usize| if n == 0 { 0.0 } else { x as f64 / n as f64 };
    let stats = accel.tree.stats(tris.len(), 0);
    let mrays = |n: usize, s: f64| n as f64 / s * 1e-6;
    BenchReport {
        scene: scene.to_string(),
        triangles: tris.len(),
        build_seconds: median(&builds),
        build_seconds_all: builds,
        repeat,
        primary_mrays_1t: mrays(rays.primary.len(), p1),
        shadow_mrays_1t: mrays(rays.shadow.len(), s1),
        primary_mrays: mrays(rays.primary.len(), pn),
        shadow_mrays: mrays(rays.shadow.len(), sn),
        primary_rays: rays.primary.len(),
        shadow_rays: rays.shadow.len(),
        hit_fraction: hits as f64 / rays.primary.len() as f64,
        occluded_fraction: if rays.shadow.is_empty() { 0.0 } else { blocked as f64 / rays.shadow.len() as f64 },
        nodes_per_ray: (pc.nodes + sc.nodes) as f64 / all_rays,
        tests_per_ray: (pc.tests + sc.tests) as f64 / all_rays,
        primary_nodes_per_ray: per(pc.nodes, rays.primary.len()),
        primary_tests_per_ray: per(pc.tests, rays.primary.len()),
        shadow_nodes_per_ray: per(sc.nodes, rays.shadow.len()),
        shadow_tests_per_ray: per(sc.tests, rays.shadow.len()),
        threads: rayon::current_num_threads(),
        nodes: stats.nodes,
        memory_bytes: accel.memory_bytes(),
        sah_cost: stats.sah_cost,
    }
}
