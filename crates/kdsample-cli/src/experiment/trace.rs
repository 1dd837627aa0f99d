//! Real rays through the experiment's triangle trees: the standard view's primary rays, one shadow ray
//! and one diffuse bounce per primary hit, timed uncounted (1 thread, all threads) and counted apart.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use glam::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::render::StandardView;
use crate::render::rays::{bounce_ray, facing_normal};
use crate::render::shade::{Legend, RenderOptions, Shade, render, write_png};
use kdsample::Accelerator;
use kdsample::geometry::{Aabb, Ray};
use kdsample::kdtree::traverse::{Counters, NoCounters, RayCounters};
use kdsample::kdtree::{StartLeaf, TriangleAccel};

/// The three ray types, in column order.
pub const RAY_TYPES: [RayType; 3] = [RayType::Primary, RayType::Shadow, RayType::Bounce];

/// Seed of the bounce directions (fixed, so every tree of a scene traces the same rays).
pub const BOUNCE_SEED: u64 = 0x6b64_7361_6d70_6c65;

/// Timed runs per ray type and thread setting; the fastest counts (a busy machine disturbs it less).
pub const TIMING_RUNS: usize = 2;

/// A kind of ray: closest-hit primary and bounce rays, any-hit shadow rays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayType {
    Primary,
    Shadow,
    Bounce,
}

impl RayType {
    pub fn name(self) -> &'static str {
        match self {
            RayType::Primary => "primary",
            RayType::Shadow => "shadow",
            RayType::Bounce => "bounce",
        }
    }

    /// Traces `ray` as this type: true when it hits (primary, bounce) or is blocked (shadow).
    #[inline]
    pub fn query<A: Accelerator, C: Counters>(self, accel: &A, ray: &Ray, c: &mut C) -> bool {
        self.query_from(accel, ray, StartLeaf::NONE, c)
    }

    /// [`Self::query`] of a ray that starts where `start` says (the leaf of the primary hit it leaves
    /// from: shadow and bounce rays start there instead of at the root; the answer is the same).
    #[inline]
    pub fn query_from<A: Accelerator, C: Counters>(self, accel: &A, ray: &Ray, start: StartLeaf, c: &mut C) -> bool {
        match self {
            RayType::Shadow => accel.any_hit_from(ray, start, c),
            RayType::Bounce => accel.closest_hit_from(ray, start, c).is_some(),
            RayType::Primary => accel.closest_hit(ray, c).is_some(),
        }
    }
}

/// The view of a scene (`--view`, `--up`: [`crate::render::view::scene_view`]) at `size` x `size`, with
/// the text saying which view it is. From the full scene's camera and box, so every sampled tree of the
/// scene is traced with the same rays.
pub fn scene_view(
    camera: Option<&kdsample::scene::Camera>,
    bounds: &Aabb,
    spec: &crate::render::view::ViewSpec,
    size: u32,
) -> Result<(StandardView, String)> {
    let (view, name) = crate::render::view::scene_view(camera, bounds, spec)?;
    Ok((view.with_size(size, size), name))
}

/// One scene's rays: primary rays of a view, and per primary hit one shadow ray and one bounce ray.
pub struct TraceRays {
    pub primary: Vec<Ray>,
    pub shadow: Vec<Ray>,
    pub bounce: Vec<Ray>,
    /// The primary ray each shadow ray leaves from (its index in `primary`).
    pub shadow_from: Vec<u32>,
    /// The primary ray each bounce ray leaves from.
    pub bounce_from: Vec<u32>,
}

impl TraceRays {
    /// Places the secondary rays from `accel`'s primary hits (any exact tree of the set gives the same).
    pub fn new<A: Accelerator>(accel: &A, tris: &[[Vec3; 3]], view: &StandardView) -> Self {
        let primary = view.primary_rays();
        let pairs: Vec<(usize, Ray, Option<Ray>)> = primary
            .par_iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let h = accel.closest_hit(r, &mut NoCounters)?;
                let n = facing_normal(&tris[h.prim as usize], r.dir);
                let mut rng = Pcg64::seed_from_u64(BOUNCE_SEED ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
                let bounce = (n != Vec3::ZERO).then(|| bounce_ray(r, h.t, n, view.diag, &mut rng));
                Some((i, view.shadow_ray(r, h.t, n), bounce.filter(|b| b.dir.is_finite())))
            })
            .collect();
        let shadow = pairs.iter().map(|p| p.1).collect();
        let shadow_from = pairs.iter().map(|p| p.0 as u32).collect();
        let bounce = pairs.iter().filter_map(|p| p.2).collect();
        let bounce_from = pairs.iter().filter(|p| p.2.is_some()).map(|p| p.0 as u32).collect();
        TraceRays { primary, shadow, bounce, shadow_from, bounce_from }
    }

    /// Where each ray of type `t` starts in `accel`: for shadow and bounce rays the leaf of their
    /// primary ray's hit, from one untimed primary pass through `accel` (hints are per tree: each
    /// tree gets its own, as a renderer has them from its own primary hits); none for primary rays.
    pub fn starts<A: Accelerator>(&self, accel: &A, t: RayType) -> Vec<StartLeaf> {
        self.starts_in(&primary_leaves(accel, &self.primary), t)
    }

    /// [`Self::starts`] from the [`primary_leaves`] already found: each shadow and bounce ray starts in
    /// the leaf of the primary ray it leaves; primary rays start at the root.
    pub fn starts_in(&self, leaves: &[StartLeaf], t: RayType) -> Vec<StartLeaf> {
        let from = match t {
            RayType::Primary => return vec![StartLeaf::NONE; leaves.len()],
            RayType::Shadow => &self.shadow_from,
            RayType::Bounce => &self.bounce_from,
        };
        from.iter().map(|&i| leaves[i as usize]).collect()
    }

    /// The standard view of `accel`'s box (the rays `bench` traces): the primary rays traced once (all
    /// threads) to place the secondary rays.
    pub fn of_tree(accel: &TriangleAccel, tris: &[[Vec3; 3]]) -> Self {
        Self::new(accel, tris, &StandardView::new(&accel.tree().bounds()))
    }

    pub fn of(&self, t: RayType) -> &[Ray] {
        match t {
            RayType::Primary => &self.primary,
            RayType::Shadow => &self.shadow,
            RayType::Bounce => &self.bounce,
        }
    }

    /// All rays of all types.
    pub fn len(&self) -> usize {
        self.primary.len() + self.shadow.len() + self.bounce.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The leaf of each primary ray's closest hit in `accel` ([`StartLeaf::NONE`] for a miss): one
/// untimed pass, from which [`TraceRays::starts_in`] gives every secondary ray its start.
pub fn primary_leaves<A: Accelerator>(accel: &A, primary: &[Ray]) -> Vec<StartLeaf> {
    primary.par_iter().map(|r| accel.closest_hit_leaf(r, &mut NoCounters).1).collect()
}

/// One ray type through one tree: counts from a counted pass, times from uncounted passes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TypeMeasure {
    pub rays: usize,
    /// Rays that hit (primary, bounce) or are blocked (shadow).
    pub hits: usize,
    /// Fastest wall seconds over [`TIMING_RUNS`] on one thread.
    pub seconds_1t: f64,
    /// Fastest wall seconds over [`TIMING_RUNS`] on all threads.
    pub seconds: f64,
    pub counters: RayCounters,
}

impl TypeMeasure {
    fn per_ray(&self, x: u64) -> f64 {
        if self.rays == 0 { 0.0 } else { x as f64 / self.rays as f64 }
    }

    pub fn hit_fraction(&self) -> f64 {
        self.per_ray(self.hits as u64)
    }

    pub fn nodes_per_ray(&self) -> f64 {
        self.per_ray(self.counters.nodes)
    }

    pub fn tests_per_ray(&self) -> f64 {
        self.per_ray(self.counters.tests)
    }

    /// Measured cost per ray: `trav * nodes + isect * tests`, the SAH's own units.
    pub fn measured_cost(&self, trav: f64, isect: f64) -> f64 {
        trav * self.nodes_per_ray() + isect * self.tests_per_ray()
    }

    /// Millions of rays per second from `seconds` (0 when nothing was traced).
    pub fn mrays(&self, seconds: f64) -> f64 {
        if self.rays == 0 || seconds <= 0.0 { 0.0 } else { self.rays as f64 / seconds * 1e-6 }
    }
}

/// Counts nodes, tests and hits of `rays` traced as type `t` (all threads; the sums do not depend on them).
pub fn count<A: Accelerator>(accel: &A, t: RayType, rays: &[Ray]) -> (RayCounters, usize) {
    count_from(accel, t, rays, &[])
}

/// [`count`] with each ray started where `starts` says (from the root past its end).
pub fn count_from<A: Accelerator>(accel: &A, t: RayType, rays: &[Ray], starts: &[StartLeaf]) -> (RayCounters, usize) {
    rays.par_iter()
        .enumerate()
        .fold(
            || (RayCounters::default(), 0usize),
            |(mut c, h), (i, r)| {
                let hit = t.query_from(accel, r, starts.get(i).copied().unwrap_or(StartLeaf::NONE), &mut c);
                (c, h + hit as usize)
            },
        )
        .reduce(
            || (RayCounters::default(), 0),
            |(mut a, ha), (b, hb)| {
                a += b;
                (a, ha + hb)
            },
        )
}

fn fastest(runs: usize, mut f: impl FnMut() -> usize) -> f64 {
    (0..runs.max(1))
        .map(|_| {
            let t0 = Instant::now();
            std::hint::black_box(f());
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// How long a tree's all-threads trace is timed: samples, each every ray type once, until at least
/// `min_seconds` of tracing over at least [`MIN_SAMPLES`] samples whose median is known to
/// [`MAX_SPREAD`] ([`relative_spread`]), or `max_seconds` in all. `min_seconds` 0: [`TIMING_RUNS`]
/// samples, nothing more.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimingPolicy {
    pub min_seconds: f64,
    pub max_seconds: f64,
}

/// Fewest timing samples that count as a measurement (with a non-zero `min_seconds`).
pub const MIN_SAMPLES: usize = 3;
/// The relative standard error of the median at which a measurement stops.
pub const MAX_SPREAD: f64 = 0.02;
/// Most timing samples of one tree, whatever the time.
const MAX_SAMPLES: usize = 400;

impl TimingPolicy {
    /// At least 0.2 s of tracing per tree and its median known to 2%, at most 3 s.
    pub const DEFAULT: TimingPolicy = TimingPolicy { min_seconds: 0.2, max_seconds: 3.0 };

    /// Whether the samples are enough: `seconds` each sample's tracing time, `values` what its spread is
    /// judged on (the seconds, or their ratios to a reference's).
    fn done(&self, seconds: &[f64], values: &[f64]) -> bool {
        let (n, total) = (seconds.len(), seconds.iter().sum::<f64>());
        if self.min_seconds <= 0.0 {
            return n >= TIMING_RUNS;
        }
        n >= MAX_SAMPLES
            || (n >= 2 && total >= self.max_seconds)
            || (n >= MIN_SAMPLES && total >= self.min_seconds && relative_spread(values) <= MAX_SPREAD)
    }
}

/// How well timing samples know their median, relative to it: the median's standard error,
/// 1.2533 sigma / sqrt(n), with sigma estimated robustly from the interquartile range (IQR / 1.349), so
/// that a sample the machine preempted widens it little and more samples narrow it.
pub fn relative_spread(samples: &[f64]) -> f64 {
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let m = median(&v);
    if n < 2 || m <= 0.0 {
        return 0.0;
    }
    let q = |p: f64| {
        let x = p * (n - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        v[i] + f * (v[(i + 1).min(n - 1)] - v[i])
    };
    1.2533 * (q(0.75) - q(0.25)) / 1.349 / (n as f64).sqrt() / m
}

/// The median of sorted or unsorted values (0 for none).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => 0.0,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// How a tree's all-threads trace time was measured: samples taken, their relative spread, and (timed
/// against a [`Reference`]) the median ratio of its samples to the reference's beside them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TraceTiming {
    pub samples: usize,
    pub spread: f64,
    pub reference_ratio: Option<f64>,
}

/// The tree a scene's later trees are timed against, sample by sample in turn (A B A B), so that the
/// machine's drift between rows cancels: the scene's first traced tree, its rays' start leaves, and its
/// all-threads seconds per ray type as first measured (the level the later trees' ratios scale).
pub struct Reference {
    accel: TriangleAccel,
    starts: [Vec<StartLeaf>; 3],
    level: [f64; 3],
}

impl Reference {
    /// `accel` as the reference of `rays`, with its seconds per type `m` measured alone.
    pub fn new(accel: TriangleAccel, rays: &TraceRays, m: &[TypeMeasure; 3]) -> Reference {
        let starts = type_starts(&accel, rays);
        Reference { accel, starts, level: m.map(|x| x.seconds) }
    }
}

/// Where each ray of each type starts in `accel` ([`TraceRays::starts_in`] from one untimed primary pass).
fn type_starts<A: Accelerator>(accel: &A, rays: &TraceRays) -> [Vec<StartLeaf>; 3] {
    let leaves = primary_leaves(accel, &rays.primary);
    RAY_TYPES.map(|t| rays.starts_in(&leaves, t))
}

/// One all-threads pass of every ray type through `accel` from `starts`: seconds per type.
fn all_threads_pass<A: Accelerator>(accel: &A, rays: &TraceRays, starts: &[Vec<StartLeaf>; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| {
        let (t, rs) = (RAY_TYPES[i], rays.of(RAY_TYPES[i]));
        let q = |(r, s): (&Ray, &StartLeaf)| t.query_from(accel, r, *s, &mut NoCounters) as usize;
        fastest(1, || rs.par_iter().zip(&starts[i]).map(q).sum())
    })
}

/// A tree's measurement: per ray type, and how the all-threads time was taken.
pub type Measure = ([TypeMeasure; 3], TraceTiming);

/// Measures every ray type through `accel`: a counted pass (which also warms the caches), uncounted
/// timing on one thread (the faster of [`TIMING_RUNS`]), then on all threads by `policy`: each type's
/// time is its median over the samples. With a `reference`, each sample is followed by one of the
/// reference's, and a type's time is the median of the two's ratios times the reference's level: what
/// the tree would have measured beside the reference's first measurement (the policy's spread is then the
/// ratios'). Shadow and bounce rays start in the leaf of their primary hit in this tree
/// ([`TraceRays::starts`], untimed).
pub fn measure<A: Accelerator>(
    accel: &A,
    rays: &TraceRays,
    policy: &TimingPolicy,
    reference: Option<&Reference>,
) -> Measure {
    let starts = type_starts(accel, rays);
    let q = |t: RayType, (r, s): (&Ray, &StartLeaf)| t.query_from(accel, r, *s, &mut NoCounters) as usize;
    let mut m = [0, 1, 2].map(|i| {
        let (t, rs) = (RAY_TYPES[i], rays.of(RAY_TYPES[i]));
        let (counters, hits) = count_from(accel, t, rs, &starts[i]);
        let seconds_1t = fastest(TIMING_RUNS, || rs.iter().zip(&starts[i]).map(|x| q(t, x)).sum());
        TypeMeasure { rays: rs.len(), hits, seconds_1t, seconds: 0.0, counters }
    });
    // Per type: seconds, or ratios to the reference's sample; per sample: seconds and the spread's values.
    let (mut per_type, mut secs, mut noise): ([Vec<f64>; 3], Vec<f64>, Vec<f64>) = Default::default();
    while !policy.done(&secs, &noise) {
        let mine = all_threads_pass(accel, rays, &starts);
        let total: f64 = mine.iter().sum();
        secs.push(total);
        match reference {
            Some(r) => {
                let theirs = all_threads_pass(&r.accel, rays, &r.starts);
                for i in 0..3 {
                    per_type[i].push(if theirs[i] > 0.0 { mine[i] / theirs[i] } else { 1.0 });
                }
                let t: f64 = theirs.iter().sum();
                noise.push(if t > 0.0 { total / t } else { 1.0 });
            }
            None => {
                for i in 0..3 {
                    per_type[i].push(mine[i]);
                }
                noise.push(total);
            }
        }
    }
    for (i, (mi, v)) in m.iter_mut().zip(&per_type).enumerate() {
        mi.seconds = median(v) * reference.map_or(1.0, |r| r.level[i]);
    }
    let reference_ratio = reference.map(|_| median(&noise));
    (m, TraceTiming { samples: secs.len(), spread: relative_spread(&noise), reference_ratio })
}

/// A heatmap written for the report: which tree, where, and its own largest per-pixel count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeatmapFile {
    pub percent: f64,
    pub seed: u64,
    /// Path relative to the output directory.
    pub file: String,
    pub heat_max: u64,
}

/// A scene's heatmaps on one colour scale (written beside them as JSON, so a resumed run still reports them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Heatmaps {
    pub scene: String,
    pub size: u32,
    /// The common top of the colour scale: the largest per-pixel count of all the images.
    pub scale: u64,
    pub images: Vec<HeatmapFile>,
}

/// Smallest side of the report's heatmaps in pixels (the traced view may be smaller: `--ray-view`).
pub const HEATMAP_MIN_SIZE: u32 = 512;

/// Renders heatmaps (primary + shadow rays, nodes + tests per pixel) of `trees` = (percent, seed, accel)
/// on one scale into `out/plots/`, named from `base`; writes `base_heatmaps.json` beside them. `view`
/// is the scene's traced view ([`scene_view`]).
pub fn write_heatmaps(
    out: &Path,
    scene: &str,
    base: &str,
    tris: &[[Vec3; 3]],
    view: &StandardView,
    trees: &[(f64, u64, &TriangleAccel)],
) -> Result<Heatmaps> {
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    // At least 512 pixels a side whatever the traced view's size, so the report's pictures read.
    let size = view.width.max(HEATMAP_MIN_SIZE);
    let view = view.with_size(size, size);
    let mut opts = RenderOptions {
        shade: Shade::Heatmap,
        bounces: 0,
        seed: 1,
        heat_scale: None,
        heat_log: true,
        legend: Legend::Below,
    };
    let maxes: Vec<u64> = trees.iter().map(|(_, _, a)| render(a, tris, &view, &opts).heat_max).collect();
    let scale = maxes.iter().copied().max().unwrap_or(0).max(1);
    opts.heat_scale = Some(scale);
    let mut images = Vec::new();
    for (&(percent, seed, accel), heat_max) in trees.iter().zip(maxes) {
        let img = render(accel, tris, &view, &opts);
        let file = format!("plots/{base}_heatmap_p{}.png", percent.to_string().replace('.', "_"));
        write_png(&out.join(&file), img.width, img.height, &img.rgb)?;
        images.push(HeatmapFile { percent, seed, file, heat_max });
    }
    let h = Heatmaps { scene: scene.to_string(), size: view.width, scale, images };
    super::write_atomic(&heatmaps_json(out, base), serde_json::to_string_pretty(&h)?.as_bytes())?;
    Ok(h)
}

/// Where a scene's heatmap description lives.
pub fn heatmaps_json(out: &Path, base: &str) -> std::path::PathBuf {
    out.join("plots").join(format!("{base}_heatmaps.json"))
}

/// The heatmap description of a scene, if one was written and all its images exist.
pub fn read_heatmaps(out: &Path, base: &str) -> Option<Heatmaps> {
    let h: Heatmaps = serde_json::from_str(&std::fs::read_to_string(heatmaps_json(out, base)).ok()?).ok()?;
    h.images.iter().all(|i| out.join(&i.file).is_file()).then_some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spread is the median's relative standard error: 0 for equal samples, narrower with more
    /// samples of the same noise, and one preempted sample widens it little.
    #[test]
    fn relative_spread_is_the_medians_standard_error_and_shrinks_with_samples() {
        assert_eq!(relative_spread(&[1.0; 7]), 0.0);
        let noisy = |n: usize| (0..n).map(|i| 1.0 + 0.1 * ((i * 7 % 11) as f64 / 10.0 - 0.5)).collect::<Vec<_>>();
        let (few, many) = (relative_spread(&noisy(9)), relative_spread(&noisy(99)));
        assert!(few > 0.0 && many < 0.5 * few, "{few} {many}");
        let mut outlier = noisy(9);
        outlier[3] = 10.0;
        assert!(relative_spread(&outlier) < 2.0 * few, "{} {few}", relative_spread(&outlier));
        // The policy stops on a quiet measurement once it has the time, and never without MIN_SAMPLES.
        let p = TimingPolicy::DEFAULT;
        let done = |v: &[f64]| p.done(v, v);
        assert!(!done(&[0.5, 0.5]) && done(&[0.1, 0.1, 0.1]) && !done(&[0.01, 0.01, 0.01]));
        assert!(!p.done(&[0.1, 0.1, 0.1], &[1.0, 1.5, 0.7]), "noisy ratios to a reference go on");
        assert!(TimingPolicy { min_seconds: 0.0, max_seconds: 0.0 }.done(&[0.01; TIMING_RUNS], &[1.0; TIMING_RUNS]));
    }
}
