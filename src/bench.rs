//! `kdsample bench`: median build time and trace throughput on the standard view.

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::geometry::{Ray, triangle_normal};
use crate::kdtree::traverse::{NoCounters, RayCounters};
use crate::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use crate::render::StandardView;
use crate::sample::{SampleInfo, SampleSpec};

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
    /// The sampled pipeline's fields (of the last build) with `--sample`; `build_seconds` is then the
    /// whole pipeline's median wall time.
    #[serde(flatten)]
    pub sample: Option<SampleInfo>,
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

/// Builds `repeat` times (the full build, or the sampled pipeline with `sample`) and measures trace
/// throughput on the standard view through the last tree (median of `repeat` runs).
pub fn run(
    scene: &str,
    tris: &[[Vec3; 3]],
    params: &BuildParams,
    repeat: usize,
    sample: Option<&SampleSpec>,
) -> anyhow::Result<BenchReport> {
    let repeat = repeat.max(1);
    let (builds, tree, info) = build_repeated(tris, params, repeat, sample)?;
    let accel = TriangleAccel::new(tree, tris);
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
    Ok(BenchReport {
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
        sample: info,
    })
}

/// Builds `repeat` times; returns every build's wall time (the whole pipeline's when sampled: sample,
/// build, refill, refine), the last tree, and the last pipeline's fields.
pub fn build_repeated(
    tris: &[[Vec3; 3]],
    params: &BuildParams,
    repeat: usize,
    sample: Option<&SampleSpec>,
) -> anyhow::Result<(Vec<f64>, KdTree, Option<SampleInfo>)> {
    let mut builds = Vec::with_capacity(repeat);
    let mut last = None;
    for _ in 0..repeat.max(1) {
        match sample {
            Some(spec) => {
                let b = crate::sample::sampled_triangles(tris, params, spec)?;
                builds.push(b.info.total_seconds);
                last = Some((b.tree, Some(b.info)));
            }
            None => {
                let t = KdTree::build(&Triangles(tris), params);
                builds.push(t.build_seconds);
                last = Some((t, None));
            }
        }
    }
    let (tree, info) = last.expect("repeat >= 1");
    Ok((builds, tree, info))
}

/// One structure's row of `kdsample bench --peers`: its build and its throughput on the standard
/// view's rays (the same arrays for every row). Field names are a stable interface.
#[derive(Clone, Debug, Serialize)]
pub struct PeerRow {
    /// `kdsample`, `embree-medium`, `embree-high` or `pbrt3-kd`.
    pub name: String,
    /// Median build wall time, all threads.
    pub build_seconds: f64,
    /// Median build wall time on one thread.
    pub build_seconds_1t: Option<f64>,
    /// Bytes the structure holds for tracing, where known.
    pub memory_bytes: Option<usize>,
    /// Bottom-up SAH cost, for the k-d trees.
    pub sah_cost: Option<f64>,
    pub primary_mrays_1t: f64,
    pub shadow_mrays_1t: f64,
    pub primary_mrays: f64,
    pub shadow_mrays: f64,
    /// Fraction of primary rays that hit.
    pub hit_fraction: f64,
    /// Fraction of shadow rays that are blocked.
    pub occluded_fraction: f64,
    /// Each figure divided by the `kdsample` row's.
    pub ratios: PeerRatios,
}

/// A row's figures divided by the `kdsample` row's (`None` where either is unknown).
#[derive(Clone, Debug, Default, Serialize)]
pub struct PeerRatios {
    pub build_seconds: f64,
    pub build_seconds_1t: Option<f64>,
    pub memory_bytes: Option<f64>,
    pub sah_cost: Option<f64>,
    pub primary_mrays_1t: f64,
    pub shadow_mrays_1t: f64,
    pub primary_mrays: f64,
    pub shadow_mrays: f64,
    pub hit_fraction: f64,
}

/// Hit fractions within this of the `kdsample` row's count as agreeing (rays that graze an edge may
/// go either way in a test that is not watertight; 1e-4 is about 100 of the 1M primary rays).
pub const HIT_FRACTION_TOLERANCE: f64 = 1e-4;

/// What `kdsample bench --peers LIST --json` prints: `rows` first, then what they were measured on.
#[derive(Clone, Debug, Serialize)]
pub struct PeerTable {
    pub rows: Vec<PeerRow>,
    /// Whether every row's hit fraction is within [`HIT_FRACTION_TOLERANCE`] of the `kdsample` row's.
    pub hit_fractions_agree: bool,
    /// Largest difference from the `kdsample` row's hit fraction, in primary rays.
    pub max_hit_difference_rays: usize,
    pub scene: String,
    pub triangles: usize,
    pub primary_rays: usize,
    pub shadow_rays: usize,
    pub threads: usize,
    pub repeat: usize,
    /// The plain `kdsample bench` report of the same run.
    pub bench: BenchReport,
}

impl PeerTable {
    /// Fills in every row's ratios against `rows[0]`, which must be the `kdsample` row.
    pub fn new(bench: BenchReport, mut rows: Vec<PeerRow>) -> PeerTable {
        let kd = rows[0].clone();
        let div = |a: f64, b: f64| if b == 0.0 { f64::NAN } else { a / b };
        let opt = |a: Option<f64>, b: Option<f64>| Some(div(a?, b?));
        let mem = |m: Option<usize>| m.map(|x| x as f64);
        let mut max_diff = 0.0f64;
        for r in &mut rows {
            r.ratios = PeerRatios {
                build_seconds: div(r.build_seconds, kd.build_seconds),
                build_seconds_1t: opt(r.build_seconds_1t, kd.build_seconds_1t),
                memory_bytes: opt(mem(r.memory_bytes), mem(kd.memory_bytes)),
                sah_cost: opt(r.sah_cost, kd.sah_cost),
                primary_mrays_1t: div(r.primary_mrays_1t, kd.primary_mrays_1t),
                shadow_mrays_1t: div(r.shadow_mrays_1t, kd.shadow_mrays_1t),
                primary_mrays: div(r.primary_mrays, kd.primary_mrays),
                shadow_mrays: div(r.shadow_mrays, kd.shadow_mrays),
                hit_fraction: div(r.hit_fraction, kd.hit_fraction),
            };
            max_diff = max_diff.max((r.hit_fraction - kd.hit_fraction).abs());
        }
        PeerTable {
            rows,
            hit_fractions_agree: max_diff <= HIT_FRACTION_TOLERANCE,
            max_hit_difference_rays: (max_diff * bench.primary_rays as f64).round() as usize,
            scene: bench.scene.clone(),
            triangles: bench.triangles,
            primary_rays: bench.primary_rays,
            shadow_rays: bench.shadow_rays,
            threads: bench.threads,
            repeat: bench.repeat,
            bench,
        }
    }

    /// The human-readable table: figures, then ratios to `kdsample`, then whether the hit fractions agree.
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "peers on the standard view: {} primary + {} shadow rays, the same for every row; medians of {}; \
             {} threads (\"1t\": one)",
            self.primary_rays, self.shadow_rays, self.repeat, self.threads
        );
        let head = |s: &mut String, what: &str| {
            let _ = writeln!(
                s,
                "  {:<14} {:>9} {:>9} {:>10} {:>9} {:>11} {:>10} {:>11} {:>10} {:>9}",
                what,
                "build s",
                "build 1t",
                "memory MB",
                "SAH",
                "primary 1t",
                "shadow 1t",
                "primary",
                "shadow",
                "hit frac"
            );
        };
        let opt = |v: Option<f64>, prec: usize| v.map_or("-".to_string(), |x| format!("{x:.prec$}"));
        head(&mut s, "structure");
        for r in &self.rows {
            let _ = writeln!(
                s,
                "  {:<14} {:>9.3} {:>9} {:>10} {:>9} {:>11.2} {:>10.2} {:>11.2} {:>10.2} {:>9.4}",
                r.name,
                r.build_seconds,
                opt(r.build_seconds_1t, 3),
                opt(r.memory_bytes.map(|b| b as f64 / 1e6), 1),
                opt(r.sah_cost, 2),
                r.primary_mrays_1t,
                r.shadow_mrays_1t,
                r.primary_mrays,
                r.shadow_mrays,
                r.hit_fraction
            );
        }
        let _ = writeln!(s, "  (throughput in Mrays/s; memory in 10^6 bytes)");
        head(&mut s, "ratio to kd");
        for r in &self.rows {
            let q = &r.ratios;
            let _ = writeln!(
                s,
                "  {:<14} {:>9.2} {:>9} {:>10} {:>9} {:>11.2} {:>10.2} {:>11.2} {:>10.2} {:>9.4}",
                r.name,
                q.build_seconds,
                opt(q.build_seconds_1t, 2),
                opt(q.memory_bytes, 2),
                opt(q.sah_cost, 3),
                q.primary_mrays_1t,
                q.shadow_mrays_1t,
                q.primary_mrays,
                q.shadow_mrays,
                q.hit_fraction
            );
        }
        if self.hit_fractions_agree {
            let _ = writeln!(
                s,
                "hit fractions agree: all rows within {} of {} primary rays of kdsample's",
                self.max_hit_difference_rays, self.primary_rays
            );
        } else {
            let _ = writeln!(
                s,
                "hit fractions DISAGREE: a row differs from kdsample's by {} of {} primary rays (tolerance {})",
                self.max_hit_difference_rays, self.primary_rays, HIT_FRACTION_TOLERANCE
            );
        }
        s
    }
}
