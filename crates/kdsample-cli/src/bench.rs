//! `kdsample bench`: median build time and trace throughput on the standard view: primary rays, one
//! shadow ray and one diffuse bounce per hit (the experiment's rays, `experiment::trace::TraceRays`).

use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::experiment::trace::{RayType, TraceRays, count_from, primary_leaves};
use kdsample::geometry::Ray;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, KdTree, StartLeaf, TriangleAccel, Triangles};
use kdsample::sample::{SampleInfo, SampleSpec};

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
    /// Diffuse bounce rays (closest hit), one per primary hit: Mrays/s on one thread and on all.
    pub bounce_mrays_1t: f64,
    pub bounce_mrays: f64,
    pub bounce_rays: usize,
    /// Fraction of bounce rays that hit.
    pub bounce_hit_fraction: f64,
    pub bounce_nodes_per_ray: f64,
    pub bounce_tests_per_ray: f64,
    /// The preset named on the command line, when there is one (with several builders: the preset and
    /// the builder, `fast binned:32:32768`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The split search the tree was built with (`exact`, `pruned:BINS` or `binned:BINS:THRESHOLD`).
    pub builder: String,
    /// The sampled pipeline's fields (of the last build) with `--sample`; `build_seconds` is then the
    /// whole pipeline's median wall time.
    #[serde(flatten)]
    pub sample: Option<SampleInfo>,
    /// With several rows: the per-round ratios of this row's figures to the first row's (median, min,
    /// max over the interleaved rounds).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_spread: Option<RatioSpread>,
}

/// Median, least and greatest of per-round values.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Spread {
    /// The spread of `v` (NaN entries, from a zero divisor, ignored; all NaN for none left).
    pub fn of(v: &[f64]) -> Spread {
        let v: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return Spread { median: f64::NAN, min: f64::NAN, max: f64::NAN };
        }
        Spread {
            median: median(&v),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }

    /// `median (min-max)`, e.g. `0.62 (0.58-0.66)`.
    pub fn describe(&self) -> String {
        format!("{:.2} ({:.2}-{:.2})", self.median, self.min, self.max)
    }
}

/// Per-round ratios of a row's figures to the reference row's, over the interleaved rounds of `bench`:
/// build seconds (lower is faster) and Mrays/s (higher is faster).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct RatioSpread {
    pub rounds: usize,
    pub build_seconds: Spread,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub build_seconds_1t: Option<Spread>,
    pub primary_mrays_1t: Spread,
    pub shadow_mrays_1t: Spread,
    pub bounce_mrays_1t: Spread,
    pub primary_mrays: Spread,
    pub shadow_mrays: Spread,
    pub bounce_mrays: Spread,
}

/// The figures of one row in one round that [`RatioSpread`] divides.
struct RoundFigures {
    build: f64,
    build_1t: Option<f64>,
    mrays: [f64; 6],
}

impl From<&BenchReport> for RoundFigures {
    fn from(r: &BenchReport) -> Self {
        let m =
            [r.primary_mrays_1t, r.shadow_mrays_1t, r.bounce_mrays_1t, r.primary_mrays, r.shadow_mrays, r.bounce_mrays];
        RoundFigures { build: r.build_seconds, build_1t: None, mrays: m }
    }
}

impl From<&PeerRow> for RoundFigures {
    fn from(r: &PeerRow) -> Self {
        let m =
            [r.primary_mrays_1t, r.shadow_mrays_1t, r.bounce_mrays_1t, r.primary_mrays, r.shadow_mrays, r.bounce_mrays];
        RoundFigures { build: r.build_seconds, build_1t: r.build_seconds_1t, mrays: m }
    }
}

impl RatioSpread {
    /// The spread of `rows[i] / reference[i]` over rounds i.
    fn of(rows: &[RoundFigures], reference: &[RoundFigures]) -> RatioSpread {
        let div = |a: f64, b: f64| if b == 0.0 { f64::NAN } else { a / b };
        let pairs = || rows.iter().zip(reference);
        let m = |k: usize| Spread::of(&pairs().map(|(a, b)| div(a.mrays[k], b.mrays[k])).collect::<Vec<_>>());
        let one: Option<Vec<f64>> = pairs().map(|(a, b)| Some(div(a.build_1t?, b.build_1t?))).collect();
        RatioSpread {
            rounds: rows.len(),
            build_seconds: Spread::of(&pairs().map(|(a, b)| div(a.build, b.build)).collect::<Vec<_>>()),
            build_seconds_1t: one.map(|v| Spread::of(&v)),
            primary_mrays_1t: m(0),
            shadow_mrays_1t: m(1),
            bounce_mrays_1t: m(2),
            primary_mrays: m(3),
            shadow_mrays: m(4),
            bounce_mrays: m(5),
        }
    }
}

/// One row's reports of the interleaved rounds as one report: timed figures are medians over the
/// rounds (`build_seconds_all` every round's build), the rest the last round's (they do not vary).
pub fn merge_rounds(rounds: &[BenchReport]) -> BenchReport {
    let last = rounds.last().expect("at least one round").clone();
    let med = |f: fn(&BenchReport) -> f64| median(&rounds.iter().map(f).collect::<Vec<_>>());
    BenchReport {
        build_seconds: med(|r| r.build_seconds),
        build_seconds_all: rounds.iter().flat_map(|r| r.build_seconds_all.iter().copied()).collect(),
        repeat: rounds.len(),
        primary_mrays_1t: med(|r| r.primary_mrays_1t),
        shadow_mrays_1t: med(|r| r.shadow_mrays_1t),
        primary_mrays: med(|r| r.primary_mrays),
        shadow_mrays: med(|r| r.shadow_mrays),
        bounce_mrays_1t: med(|r| r.bounce_mrays_1t),
        bounce_mrays: med(|r| r.bounce_mrays),
        ..last
    }
}

/// Rows measured in interleaved rounds (`rounds[round][row]`) as one report per row, each with its
/// per-round ratios to the first row when there are several rows.
pub fn merge_row_rounds(rounds: &[Vec<BenchReport>]) -> Vec<BenchReport> {
    let rows = rounds.first().map_or(0, |r| r.len());
    let column = |i: usize| rounds.iter().map(|r| RoundFigures::from(&r[i])).collect::<Vec<_>>();
    (0..rows)
        .map(|i| {
            let mut m = merge_rounds(&rounds.iter().map(|r| r[i].clone()).collect::<Vec<_>>());
            if rows > 1 {
                m.ratio_spread = Some(RatioSpread::of(&column(i), &column(0)));
            }
            m
        })
        .collect()
}

/// The standard view's rays for a tree: primary rays, and per primary hit one shadow ray and one
/// diffuse bounce ray, placed exactly as the experiment places them ([`TraceRays::of_tree`]).
pub type ViewRays = TraceRays;

/// Median of a non-empty slice.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) }
}

/// Times `one` and `all` in turn (one, all, one, all: `runs` pairs) and returns each one's median
/// seconds. In turn, not each `runs` times in a block, so that a host whose speed moves between the
/// two blocks (a vCPU's sibling busy, a boost lost) moves both alike and their ratio, the scaling, holds.
pub fn time_pairs(runs: usize, mut one: impl FnMut(), mut all: impl FnMut()) -> (f64, f64) {
    let time = |f: &mut dyn FnMut()| {
        let t0 = Instant::now();
        f();
        t0.elapsed().as_secs_f64()
    };
    let (a, b): (Vec<f64>, Vec<f64>) = (0..runs.max(1)).map(|_| (time(&mut one), time(&mut all))).unzip();
    (median(&a), median(&b))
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
    let rays = ViewRays::of_tree(&accel, tris);
    let mut report = trace_report(scene, tris.len(), &accel, &rays, builds, repeat);
    report.sample = info;
    Ok(report)
}

/// The ray side of [`run`]: each ray type through `accel`, median of `repeat` runs on one thread and on
/// all threads, then a counted pass; `builds` are the build times measured before.
pub fn trace_report(
    scene: &str,
    triangles: usize,
    accel: &TriangleAccel,
    rays: &ViewRays,
    builds: Vec<f64>,
    repeat: usize,
) -> BenchReport {
    let repeat = repeat.max(1);
    // [one thread, all threads] seconds and the counted pass, per ray type.
    let leaves = primary_leaves(accel, &rays.primary);
    let measure = |t: RayType| {
        let rs = rays.of(t);
        let starts = rays.starts_in(&leaves, t);
        let q = |(r, s): (&Ray, &StartLeaf)| t.query_from(accel, r, *s, &mut NoCounters) as usize;
        // One untimed pass first, so that no timed pass pays for first touches of a new tree's pages
        // (each interleaved round traces a tree built just before).
        std::hint::black_box(rs.par_iter().zip(&starts).map(q).sum::<usize>());
        let (one, all) = time_pairs(
            repeat,
            || _ = std::hint::black_box(rs.iter().zip(&starts).map(q).sum::<usize>()),
            || _ = std::hint::black_box(rs.par_iter().zip(&starts).map(q).sum::<usize>()),
        );
        let (c, hits) = count_from(accel, t, rs, &starts);
        (one, all, c, hits)
    };
    let (p1, pn, pc, hits) = measure(RayType::Primary);
    let (s1, sn, sc, blocked) = measure(RayType::Shadow);
    let (b1, bn, bc, bounce_hits) = measure(RayType::Bounce);
    let all_rays = (rays.primary.len() + rays.shadow.len()) as f64;
    let per = |x: u64, n: usize| if n == 0 { 0.0 } else { x as f64 / n as f64 };
    let stats = accel.tree().stats(triangles, 0);
    let mrays = |n: usize, s: f64| if n == 0 || s <= 0.0 { 0.0 } else { n as f64 / s * 1e-6 };
    BenchReport {
        scene: scene.to_string(),
        triangles,
        build_seconds: median(&builds),
        build_seconds_all: builds,
        repeat,
        primary_mrays_1t: mrays(rays.primary.len(), p1),
        shadow_mrays_1t: mrays(rays.shadow.len(), s1),
        primary_mrays: mrays(rays.primary.len(), pn),
        shadow_mrays: mrays(rays.shadow.len(), sn),
        primary_rays: rays.primary.len(),
        shadow_rays: rays.shadow.len(),
        hit_fraction: per(hits as u64, rays.primary.len()),
        occluded_fraction: per(blocked as u64, rays.shadow.len()),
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
        bounce_mrays_1t: mrays(rays.bounce.len(), b1),
        bounce_mrays: mrays(rays.bounce.len(), bn),
        bounce_rays: rays.bounce.len(),
        bounce_hit_fraction: per(bounce_hits as u64, rays.bounce.len()),
        bounce_nodes_per_ray: per(bc.nodes, rays.bounce.len()),
        bounce_tests_per_ray: per(bc.tests, rays.bounce.len()),
        preset: None,
        builder: accel.tree().params().builder.name(),
        sample: None,
        ratio_spread: None,
    }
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
                let b = kdsample::sample::sampled_triangles(tris, params, spec)?;
                builds.push(b.info.total_seconds);
                last = Some((b.tree, Some(b.info)));
            }
            None => {
                let t = KdTree::build(&Triangles(tris), params);
                builds.push(t.build_seconds());
                last = Some((t, None));
            }
        }
    }
    let (tree, info) = last.expect("repeat >= 1");
    Ok((builds, tree, info))
}

/// Several presets' reports side by side, one row each (throughput in Mrays/s), in 120 columns.
pub fn render_presets(reports: &[BenchReport]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let w = reports.iter().filter_map(|r| r.preset.as_ref().map(|p| p.len())).max().unwrap_or(0).max(8);
    let _ = writeln!(
        s,
        "  {:<w$} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>10} {:>10}",
        "preset",
        "build s",
        "nodes",
        "prim 1t",
        "shad 1t",
        "bnc 1t",
        "prim",
        "shad",
        "bounce",
        "nodes/ray",
        "tests/ray"
    );
    for r in reports {
        let _ = writeln!(
            s,
            "  {:<w$} {:>8.3} {:>9} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>10.1} {:>10.1}",
            r.preset.as_deref().unwrap_or("-"),
            r.build_seconds,
            r.nodes,
            r.primary_mrays_1t,
            r.shadow_mrays_1t,
            r.bounce_mrays_1t,
            r.primary_mrays,
            r.shadow_mrays,
            r.bounce_mrays,
            r.nodes_per_ray,
            r.tests_per_ray
        );
    }
    let first = reports.first().and_then(|r| r.preset.as_deref()).unwrap_or("-");
    for r in reports.iter().skip(1) {
        if let Some(sp) = &r.ratio_spread {
            let _ = writeln!(
                s,
                "  {:<w$} / {first}, median of {} per-round ratios (min-max): build {}, prim 1t {}, shad 1t {}, bnc 1t {}",
                r.preset.as_deref().unwrap_or("-"),
                sp.rounds,
                sp.build_seconds.describe(),
                sp.primary_mrays_1t.describe(),
                sp.shadow_mrays_1t.describe(),
                sp.bounce_mrays_1t.describe()
            );
        }
    }
    s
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
    /// Diffuse bounce rays (closest hit; rtcIntersect1 for Embree), one thread and all threads.
    pub bounce_mrays_1t: f64,
    pub bounce_mrays: f64,
    /// Fraction of bounce rays that hit.
    pub bounce_hit_fraction: f64,
    /// The per-round ratios of this row's figures to the `kdsample` row's over `bench`'s interleaved
    /// rounds (median, min, max); `ratios` are the ratios of the medians.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ratio_spread: Option<RatioSpread>,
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
    pub bounce_mrays_1t: f64,
    pub bounce_mrays: f64,
}

/// The `kdsample` row's throughput divided by the better Embree row's (MEDIUM or HIGH), per ray type:
/// the targets (>= 0.8 primary and shadow, >= 0.7 bounce, per thread).
#[derive(Clone, Debug, Default, Serialize)]
pub struct VsEmbree {
    pub primary_1t: f64,
    pub shadow_1t: f64,
    pub bounce_1t: f64,
    pub primary: f64,
    pub shadow: f64,
    pub bounce: f64,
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
    pub bounce_rays: usize,
    /// kdsample against the better Embree row, when there is an Embree row.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_embree: Option<VsEmbree>,
    /// `vs_embree` per round (against that round's better Embree row): median, min and max.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_embree_spread: Option<VsEmbreeSpread>,
    /// The `kdsample-8` row (packets of 8) against the better Embree packet row (`rtcIntersect8`),
    /// when both were measured (`--peers packets`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_embree_packets: Option<VsEmbree>,
    /// `vs_embree_packets` per round.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_embree_packets_spread: Option<VsEmbreeSpread>,
}

/// [`VsEmbree`] over `bench`'s interleaved rounds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct VsEmbreeSpread {
    pub primary_1t: Spread,
    pub shadow_1t: Spread,
    pub bounce_1t: Spread,
    pub primary: Spread,
    pub shadow: Spread,
    pub bounce: Spread,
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
                bounce_mrays_1t: div(r.bounce_mrays_1t, kd.bounce_mrays_1t),
                bounce_mrays: div(r.bounce_mrays, kd.bounce_mrays),
            };
            max_diff = max_diff.max((r.hit_fraction - kd.hit_fraction).abs());
        }
        let vs = |kd: &PeerRow, packets: bool| {
            let is_packet = |r: &PeerRow| r.name.ends_with("-8");
            let embree: Vec<&PeerRow> =
                rows.iter().filter(|r| r.name.starts_with("embree") && is_packet(r) == packets).collect();
            let best = |f: fn(&PeerRow) -> f64| embree.iter().map(|r| f(r)).fold(0.0, f64::max);
            (!embree.is_empty()).then(|| VsEmbree {
                primary_1t: div(kd.primary_mrays_1t, best(|r| r.primary_mrays_1t)),
                shadow_1t: div(kd.shadow_mrays_1t, best(|r| r.shadow_mrays_1t)),
                bounce_1t: div(kd.bounce_mrays_1t, best(|r| r.bounce_mrays_1t)),
                primary: div(kd.primary_mrays, best(|r| r.primary_mrays)),
                shadow: div(kd.shadow_mrays, best(|r| r.shadow_mrays)),
                bounce: div(kd.bounce_mrays, best(|r| r.bounce_mrays)),
            })
        };
        let vs_embree = vs(&kd, false);
        let vs_embree_packets = rows.iter().find(|r| r.name == "kdsample-8").and_then(|k| vs(k, true));
        PeerTable {
            vs_embree_packets,
            vs_embree_packets_spread: None,
            bounce_rays: bench.bounce_rays,
            vs_embree,
            vs_embree_spread: None,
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

    /// One table from the tables of the interleaved rounds (`rounds[round]`, rows in the same order
    /// each round): medians of the rounds' figures, their ratios, and the spread of the per-round
    /// ratios.
    pub fn from_rounds(rounds: Vec<PeerTable>) -> PeerTable {
        let n = rounds.len();
        let benches: Vec<BenchReport> = rounds.iter().map(|t| t.bench.clone()).collect();
        let bench = merge_rounds(&benches);
        let rows_n = rounds[0].rows.len();
        let column = |i: usize| rounds.iter().map(|t| RoundFigures::from(&t.rows[i])).collect::<Vec<_>>();
        let rows: Vec<PeerRow> = (0..rows_n)
            .map(|i| {
                let all: Vec<&PeerRow> = rounds.iter().map(|t| &t.rows[i]).collect();
                let med = |f: fn(&PeerRow) -> f64| median(&all.iter().map(|r| f(r)).collect::<Vec<_>>());
                let one: Option<Vec<f64>> = all.iter().map(|r| r.build_seconds_1t).collect();
                PeerRow {
                    build_seconds: med(|r| r.build_seconds),
                    build_seconds_1t: one.map(|v| median(&v)),
                    primary_mrays_1t: med(|r| r.primary_mrays_1t),
                    shadow_mrays_1t: med(|r| r.shadow_mrays_1t),
                    primary_mrays: med(|r| r.primary_mrays),
                    shadow_mrays: med(|r| r.shadow_mrays),
                    bounce_mrays_1t: med(|r| r.bounce_mrays_1t),
                    bounce_mrays: med(|r| r.bounce_mrays),
                    ratio_spread: Some(RatioSpread::of(&column(i), &column(0))),
                    ..all[n - 1].clone()
                }
            })
            .collect();
        let mut table = PeerTable::new(bench, rows);
        let spread = |get: fn(&PeerTable) -> Option<&VsEmbree>| {
            let vs: Vec<&VsEmbree> = rounds.iter().filter_map(get).collect();
            let s = |f: fn(&VsEmbree) -> f64| Spread::of(&vs.iter().map(|v| f(v)).collect::<Vec<_>>());
            (vs.len() == n).then(|| VsEmbreeSpread {
                primary_1t: s(|v| v.primary_1t),
                shadow_1t: s(|v| v.shadow_1t),
                bounce_1t: s(|v| v.bounce_1t),
                primary: s(|v| v.primary),
                shadow: s(|v| v.shadow),
                bounce: s(|v| v.bounce),
            })
        };
        table.vs_embree_spread = spread(|t| t.vs_embree.as_ref());
        table.vs_embree_packets_spread = spread(|t| t.vs_embree_packets.as_ref());
        table
    }

    /// The human-readable table: figures, then ratios to `kdsample`, then whether the hit fractions agree.
    pub fn render(&self) -> String {
        render_tables(std::slice::from_ref(self))
    }
}

/// One table for the tables of several presets measured on the same rays (their Embree rows, shared,
/// printed once): figures, ratios to each preset's `kdsample` row, kdsample against the better Embree row,
/// and whether the hit fractions agree. Fits in 120 columns.
pub fn render_tables(tables: &[PeerTable]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let Some(first) = tables.first() else { return s };
    let _ = writeln!(
        s,
        "peers on the standard view: {} primary + {} shadow + {} bounce rays, the same for every row;\n  \
         medians of {} interleaved rounds; {} threads (\"1t\": one)",
        first.primary_rays, first.shadow_rays, first.bounce_rays, first.repeat, first.threads
    );
    let label = |t: &PeerTable, r: &PeerRow| match (&t.bench.preset, tables.len() > 1 && !r.name.starts_with("embree"))
    {
        (Some(p), true) => format!("{} {p}", r.name),
        _ => r.name.clone(),
    };
    // The first column fits the longest label ("kdsample fast binned:64:2048", "ratio to kd ...").
    let w = tables
        .iter()
        .flat_map(|t| t.rows.iter().map(move |r| label(t, r).len()))
        .chain(tables.iter().map(|t| t.bench.preset.as_ref().map_or(11, |p| 12 + p.len())))
        .max()
        .unwrap_or(16)
        .max(16);
    let head = |s: &mut String, what: &str| {
        let _ = writeln!(
            s,
            "  {:<w$} {:>7} {:>8} {:>7} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8}",
            what,
            "build s",
            "build 1t",
            "mem MB",
            "SAH",
            "prim 1t",
            "shad 1t",
            "bnc 1t",
            "prim",
            "shad",
            "bounce",
            "hit frac"
        );
    };
    let opt = |v: Option<f64>, prec: usize| v.map_or("-".to_string(), |x| format!("{x:.prec$}"));
    // Each table's rows, Embree's only once (they are the same measurement in every table): the kdsample
    // rows first, then Embree's, then the rest, each in table order.
    let mut rows: Vec<(&PeerTable, &PeerRow)> = tables
        .iter()
        .flat_map(|t| t.rows.iter().map(move |r| (t, r)))
        .filter(|(t, r)| !r.name.starts_with("embree") || std::ptr::eq(*t, first))
        .collect();
    rows.sort_by_key(|(_, r)| match r.name.as_str() {
        "kdsample" => 0,
        n if n.starts_with("embree") => 1,
        _ => 2,
    });
    head(&mut s, "structure");
    for &(t, r) in &rows {
        let _ = writeln!(
            s,
            "  {:<w$} {:>7.3} {:>8} {:>7} {:>8} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>8.4}",
            label(t, r),
            r.build_seconds,
            opt(r.build_seconds_1t, 3),
            opt(r.memory_bytes.map(|b| b as f64 / 1e6), 1),
            opt(r.sah_cost, 1),
            r.primary_mrays_1t,
            r.shadow_mrays_1t,
            r.bounce_mrays_1t,
            r.primary_mrays,
            r.shadow_mrays,
            r.bounce_mrays,
            r.hit_fraction
        );
    }
    let _ = writeln!(s, "  (throughput in Mrays/s; memory in 10^6 bytes)");
    for t in tables {
        let what = match (&t.bench.preset, tables.len() > 1) {
            (Some(p), true) => format!("ratio to kd {p}"),
            _ => "ratio to kd".to_string(),
        };
        head(&mut s, &what);
        // Medians of the per-round ratios where there are rounds, else the ratios of the medians.
        for r in &t.rows {
            let q = &r.ratios;
            let sp = r.ratio_spread.as_ref();
            let m = |x: f64, f: fn(&RatioSpread) -> Spread| sp.map_or(x, |sp| f(sp).median);
            let one = sp.and_then(|sp| sp.build_seconds_1t).map(|x| x.median).or(q.build_seconds_1t);
            let _ = writeln!(
                s,
                "  {:<w$} {:>7.2} {:>8} {:>7} {:>8} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>8.4}",
                label(t, r),
                m(q.build_seconds, |x| x.build_seconds),
                opt(one, 2),
                opt(q.memory_bytes, 2),
                opt(q.sah_cost, 3),
                m(q.primary_mrays_1t, |x| x.primary_mrays_1t),
                m(q.shadow_mrays_1t, |x| x.shadow_mrays_1t),
                m(q.bounce_mrays_1t, |x| x.bounce_mrays_1t),
                m(q.primary_mrays, |x| x.primary_mrays),
                m(q.shadow_mrays, |x| x.shadow_mrays),
                m(q.bounce_mrays, |x| x.bounce_mrays),
                q.hit_fraction
            );
        }
        let spreads: Vec<(&PeerRow, &RatioSpread)> =
            t.rows.iter().skip(1).filter_map(|r| Some((r, r.ratio_spread.as_ref()?))).collect();
        if let Some((_, first)) = spreads.first().filter(|(_, sp)| sp.rounds > 1) {
            let _ = writeln!(s, "  per-round ratios, min-max over {} rounds:", first.rounds);
            for (r, sp) in &spreads {
                let mm = |x: Spread| format!("{:.2}-{:.2}", x.min, x.max);
                let _ = writeln!(
                    s,
                    "  {:<w$} build {}{}, prim 1t {}, shad 1t {}, bnc 1t {}",
                    label(t, r),
                    mm(sp.build_seconds),
                    sp.build_seconds_1t.map_or(String::new(), |x| format!(" (1t {})", mm(x))),
                    mm(sp.primary_mrays_1t),
                    mm(sp.shadow_mrays_1t),
                    mm(sp.bounce_mrays_1t)
                );
            }
        }
    }
    for t in tables {
        let name = t.bench.preset.as_ref().map_or("kdsample".to_string(), |p| format!("kdsample {p}"));
        // "primary 0.71 (0.56-0.75), shadow ..., bounce ... per thread; ..., ..., ... on 2 threads".
        let spread_line = |v: &VsEmbreeSpread| {
            format!(
                "primary {}, shadow {}, bounce {} per thread; {}, {}, {} on {} threads",
                v.primary_1t.describe(),
                v.shadow_1t.describe(),
                v.bounce_1t.describe(),
                v.primary.describe(),
                v.shadow.describe(),
                v.bounce.describe(),
                t.threads
            )
        };
        if let Some(v) = &t.vs_embree_packets_spread {
            let _ = writeln!(
                s,
                "{name} packets of 8 / better Embree rtcIntersect8, median of per-round ratios (min-max): {}",
                spread_line(v)
            );
        }
        if let Some(v) = &t.vs_embree_spread {
            let _ = writeln!(s, "{name} / better Embree, median of per-round ratios (min-max): {}", spread_line(v));
        } else if let Some(v) = &t.vs_embree {
            let _ = writeln!(
                s,
                "{name} / better Embree: primary {:.2}x, shadow {:.2}x, bounce {:.2}x per thread; \
                 {:.2}x, {:.2}x, {:.2}x on {} threads",
                v.primary_1t, v.shadow_1t, v.bounce_1t, v.primary, v.shadow, v.bounce, t.threads
            );
        }
        if t.hit_fractions_agree {
            let _ = writeln!(
                s,
                "hit fractions agree: all rows within {} of {} primary rays of {name}'s",
                t.max_hit_difference_rays, t.primary_rays
            );
        } else {
            let _ = writeln!(
                s,
                "hit fractions DISAGREE: a row differs from {name}'s by {} of {} primary rays (tolerance {})",
                t.max_hit_difference_rays, t.primary_rays, HIT_FRACTION_TOLERANCE
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;

    #[test]
    fn time_pairs_runs_the_two_passes_in_turn_and_gives_each_its_own_median() {
        let order = RefCell::new(String::new());
        let sleep = |ms| std::thread::sleep(std::time::Duration::from_millis(ms));
        let (one, all) = time_pairs(
            3,
            || {
                order.borrow_mut().push('a');
                sleep(1);
            },
            || {
                order.borrow_mut().push('b');
                sleep(12);
            },
        );
        assert_eq!(order.into_inner(), "ababab");
        assert!(one >= 0.001 && all >= 0.012 && all > one, "one {one} s, all {all} s");
        // At least one pair, whatever `runs` says.
        let n = RefCell::new(0);
        time_pairs(0, || *n.borrow_mut() += 1, || *n.borrow_mut() += 10);
        assert_eq!(n.into_inner(), 11);
    }
}
