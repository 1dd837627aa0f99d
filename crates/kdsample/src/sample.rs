//! Sampled construction (the thesis's method): shuffle the primitives with a seeded PCG generator, build
//! the SAH tree on the first ceil(p% * N), empty it, refill its leaves with all N, and cost the result.

use std::time::Instant;

use crate::error::{Error, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::{Aabb, Sphere};
use crate::kdtree::sampled::guided;
pub use crate::kdtree::sampled::{sample_indices, sample_size};
use crate::kdtree::{BuildParams, KdTree, Points, Primitives, Spheres, TreeStats, Triangles};
use crate::scene::{PrimKind, Scene};

/// Which primitive count the count-dependent depth rule (pbrt's 8 + 1.3 log2 N) is evaluated for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum DepthFrom {
    /// The sample's size, as the thesis's builder did.
    Sample,
    /// The full primitive count.
    Full,
}

impl DepthFrom {
    pub fn name(self) -> &'static str {
        match self {
            DepthFrom::Sample => "sample",
            DepthFrom::Full => "full",
        }
    }
}

/// What the pipeline does after refilling the sample's tree with every primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Nothing more: the thesis's method (leaves sized for the sample hold about 1/p too many).
    Refill,
    /// Build on every refilled leaf that the full set's stopping rules would still split.
    Refine,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Refill => "refill",
            Mode::Refine => "refine",
        }
    }
}

/// How far the tree built on the sample goes before refining takes over (refine mode only).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TopRule {
    /// The sample's tree with the preset's own rules, as in refill mode (deep, decided on few samples).
    Sample,
    /// Splits chosen for the expected full counts (the traversal cost scaled by p/100, so each sampled
    /// primitive stands for 100/p), and a leaf once a node holds at most
    /// `max(min_sample, leaf_full * p/100)` sampled primitives.
    Expected { leaf_full: u32, min_sample: u32 },
    /// The sample's tree cut at this many levels.
    Levels(u32),
}

impl TopRule {
    /// The default, chosen by measurement (`crates/kdsample-cli/examples/refine_sweep.rs`, docs/ARCHITECTURE.md).
    pub const DEFAULT: TopRule = TopRule::Expected { leaf_full: 16384, min_sample: 512 };

    /// Parses `sample`, `expected:LEAF_FULL:MIN_SAMPLE` or `levels:K`.
    pub fn parse(s: &str) -> Result<TopRule> {
        let parts: Vec<&str> = s.split(':').collect();
        let num =
            |t: &str| t.parse::<u32>().map_err(|_| Error::Params(format!("refine top rule {s}: '{t}' is not a count")));
        Ok(match parts.as_slice() {
            ["sample"] => TopRule::Sample,
            ["expected", a, b] => TopRule::Expected { leaf_full: num(a)?, min_sample: num(b)? },
            ["levels", k] => TopRule::Levels(num(k)?),
            _ => {
                return Err(Error::Params(format!(
                    "refine top rule {s}: expected sample, expected:LEAF_FULL:MIN_SAMPLE or levels:K"
                )));
            }
        })
    }

    /// The rule in the syntax [`Self::parse`] reads.
    pub fn name(&self) -> String {
        match self {
            TopRule::Sample => "sample".into(),
            TopRule::Expected { leaf_full, min_sample } => format!("expected:{leaf_full}:{min_sample}"),
            TopRule::Levels(k) => format!("levels:{k}"),
        }
    }
}

/// What to sample: percent p in (0, 100], the shuffle's seed, the depth rule's count, and what follows
/// the refill.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleSpec {
    pub percent: f64,
    pub seed: u64,
    pub depth_from: DepthFrom,
    pub mode: Mode,
    /// How the top part is sized in refine mode.
    pub top: TopRule,
}

impl SampleSpec {
    /// The thesis's method at `percent` with `seed`: refill only, depth rule from the sample.
    pub fn new(percent: f64, seed: u64) -> Self {
        SampleSpec { percent, seed, depth_from: DepthFrom::Sample, mode: Mode::Refill, top: TopRule::DEFAULT }
    }

    /// The same with refining after the refill.
    pub fn refined(self) -> Self {
        SampleSpec { mode: Mode::Refine, ..self }
    }

    /// Checks that the percent lies in (0, 100]; the error names the value.
    pub fn validate(&self) -> Result<()> {
        if !(self.percent.is_finite() && self.percent > 0.0 && self.percent <= 100.0) {
            return Err(Error::Params(format!("sample percent must be in (0, 100], got {}", self.percent)));
        }
        Ok(())
    }

    /// The builder's settings for the tree on the sample of `sample_n` out of `n`, and its depth limit.
    fn top_params(&self, params: &BuildParams, sample_n: usize, n: usize) -> (BuildParams, u32) {
        let depth_n = match self.depth_from {
            DepthFrom::Sample => sample_n,
            DepthFrom::Full => n,
        };
        if self.mode == Mode::Refill {
            return (*params, params.max_depth_for(depth_n));
        }
        let full_depth = params.max_depth_for(n);
        match self.top {
            TopRule::Sample => (*params, params.max_depth_for(depth_n)),
            TopRule::Expected { leaf_full, min_sample } => {
                let frac = sample_n as f64 / n as f64;
                let leaf = ((leaf_full as f64 * frac).ceil() as u32).max(min_sample).max(params.leaf_size);
                let p = BuildParams { trav_cost: params.trav_cost * frac as f32, leaf_size: leaf, ..*params };
                (p, full_depth)
            }
            TopRule::Levels(k) => (*params, k.min(full_depth)),
        }
    }
}

/// The sampled pipeline's extra output fields (stable names: `kdsample build --sample --json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleInfo {
    pub sample_percent: f64,
    pub sample_size: usize,
    pub seed: u64,
    pub depth_from: DepthFrom,
    /// Drawing the sample and gathering its primitives.
    pub sample_seconds: f64,
    /// The builder's time on the sample (the top's, for the guided build), one stage of `total_seconds`.
    pub sample_build_seconds: f64,
    /// Growing the root cell to all primitives' box, emptying the leaves and refilling them with all
    /// primitives (0 at 100%: nothing to refill).
    pub refill_seconds: f64,
    /// Whether the refilled leaves were refined (built on with the full set's rules).
    pub refine: bool,
    /// Building on the refilled leaves (0 without `refine` and at 100%).
    pub refine_seconds: f64,
    /// Leaves handed to the builder by the refine stage.
    pub refined_leaves: usize,
    /// The top part's rule in refine mode (`TopRule::name`), empty in refill mode.
    pub top_rule: String,
    /// Statistics and bottom-up SAH cost of the refilled tree.
    pub cost_seconds: f64,
    /// Wall time of all stages together: the whole construction, also the statistics' `build_seconds`.
    pub total_seconds: f64,
}

/// The pipeline's fields as lines for `kdsample build` without `--json`.
pub fn describe(s: &SampleInfo) -> String {
    let refine = if s.refine {
        format!(", refine {:.3} s ({} leaves, top {})", s.refine_seconds, s.refined_leaves, s.top_rule)
    } else {
        String::new()
    };
    format!(
        "  sample           {:>12}   ({}% , seed {}, depth rule from {})\n  stages           sample {:.3} s, \
         sample's tree {:.3} s, refill {:.3} s{refine}, cost {:.3} s, total {:.3} s",
        s.sample_size,
        s.sample_percent,
        s.seed,
        s.depth_from.name(),
        s.sample_seconds,
        s.sample_build_seconds,
        s.refill_seconds,
        s.cost_seconds,
        s.total_seconds
    )
}

/// A sampled build: the refilled tree (indices into the full primitive set), its statistics and timings.
pub struct SampledBuild {
    pub tree: KdTree,
    pub stats: TreeStats,
    pub info: SampleInfo,
}

/// An item type the builder takes slices of: triangle corners, points or spheres.
trait Item: Copy + Sync + Sized {
    type Prims<'a>: Primitives
    where
        Self: 'a;
    fn wrap(items: &[Self]) -> Self::Prims<'_>;
}

impl Item for [Vec3; 3] {
    type Prims<'a> = Triangles<'a>;
    fn wrap(items: &[Self]) -> Triangles<'_> {
        Triangles(items)
    }
}

impl Item for Vec3 {
    type Prims<'a> = Points<'a>;
    fn wrap(items: &[Self]) -> Points<'_> {
        Points(items)
    }
}

impl Item for Sphere {
    type Prims<'a> = Spheres<'a>;
    fn wrap(items: &[Self]) -> Spheres<'_> {
        Spheres(items)
    }
}

/// Runs the pipeline over `items` (triangles, points or spheres).
fn pipeline<T: Item>(items: &[T], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    let wrap = T::wrap;
    spec.validate()?;
    if items.is_empty() {
        return Err(Error::Input("no primitives to sample".into()));
    }
    let n = items.len();
    let t0 = Instant::now();
    let idx = sample_indices(n, spec.percent, spec.seed);
    let full = idx.len() == n;
    // Refine mode with an SAH builder is the guided build with the user's p: the sample decides the top,
    // every primitive is scattered through it, its splits checked, the bottoms built in full.
    if !full && spec.mode == Mode::Refine && !params.builder.is_sorted() {
        let sample_seconds = t0.elapsed().as_secs_f64();
        return Ok(guided_pipeline(&wrap(items), params, spec, &idx, t0, sample_seconds));
    }
    let subset: Vec<T> = if full { Vec::new() } else { idx.iter().map(|&i| items[i as usize]).collect() };
    let sample_seconds = t0.elapsed().as_secs_f64();
    let mut tree = if full {
        // p = 100 is the full build, whatever the mode: its leaves already are the builder's own.
        // The sample is the whole set, so either depth rule counts all n.
        KdTree::build(&wrap(items), params)
    } else {
        let (top, max_depth) = spec.top_params(params, idx.len(), n);
        // The thesis's builder splits the whole scene's box, whatever the sample's own box is.
        let root = params.builder.is_sorted().then(|| {
            let all = wrap(items);
            (0..n as u32).fold(Aabb::EMPTY, |b, i| b.union(all.bounds(i)))
        });
        let mut t = KdTree::build_in_root(&wrap(&subset), &top, max_depth, root);
        t.params = *params;
        t
    };
    drop(subset);
    let t1 = Instant::now();
    // Refilling grows the root cell to the full set's box (a sample's may be smaller).
    let refine = spec.mode == Mode::Refine;
    let filled = match (full, refine) {
        (true, _) => None,
        (false, false) => {
            tree.refill(&wrap(items));
            None
        }
        (false, true) => Some(tree.refill_for_refine(&wrap(items), params.max_depth_for(n))),
    };
    let refill_seconds = if full { 0.0 } else { t1.elapsed().as_secs_f64() };
    let t_refine = Instant::now();
    let refined_leaves = match &filled {
        Some(f) => tree.refine(&wrap(items), params, params.max_depth_for(n), f),
        None => 0,
    };
    drop(filled);
    let refine_seconds = if refine && !full { t_refine.elapsed().as_secs_f64() } else { 0.0 };
    let sample_build_seconds = tree.build_seconds;
    let (stats, cost_seconds, total_seconds) = cost_and_close(&mut tree, n, t0);
    let info = SampleInfo {
        sample_percent: spec.percent,
        sample_size: idx.len(),
        seed: spec.seed,
        depth_from: spec.depth_from,
        sample_seconds,
        sample_build_seconds,
        refill_seconds,
        refine,
        refine_seconds,
        refined_leaves,
        top_rule: if refine { spec.top.name() } else { String::new() },
        cost_seconds,
        total_seconds,
    };
    Ok(SampledBuild { tree, stats, info })
}

/// The last stage of both pipelines: the tree's statistics (their seconds), and the whole construction's
/// seconds since `t0`, which become the tree's and the statistics' `build_seconds` (the sample's own build
/// is a stage of it).
fn cost_and_close(tree: &mut KdTree, n: usize, t0: Instant) -> (TreeStats, f64, f64) {
    let t = Instant::now();
    let mut stats = tree.stats(n, 0);
    let cost_seconds = t.elapsed().as_secs_f64();
    let total_seconds = t0.elapsed().as_secs_f64();
    tree.set_build_seconds(total_seconds);
    stats.build_seconds = total_seconds;
    (stats, cost_seconds, total_seconds)
}

/// Refine mode through the guided build (`kdtree/sampled/guided.rs`) on the sample `idx` of `prims`.
fn guided_pipeline<P: Primitives>(
    prims: &P,
    params: &BuildParams,
    spec: &SampleSpec,
    idx: &[u32],
    t0: Instant,
    sample_seconds: f64,
) -> SampledBuild {
    let n = prims.len();
    let (top, top_depth) = spec.top_params(params, idx.len(), n);
    let top = BuildParams { builder: guided::bottom_builder(params.builder), ..top };
    let max_depth = params.max_depth_for(n);
    let (built, stages, g) = guided::build_from_sample(prims, params, max_depth, idx, &top, top_depth, t0);
    let mut tree = KdTree::from_built(built, params, t0.elapsed().as_secs_f64(), stages);
    let (stats, cost_seconds, total_seconds) = cost_and_close(&mut tree, n, t0);
    let info = SampleInfo {
        sample_percent: spec.percent,
        sample_size: idx.len(),
        seed: spec.seed,
        depth_from: spec.depth_from,
        sample_seconds,
        sample_build_seconds: stages.top_seconds - sample_seconds,
        refill_seconds: stages.scatter_seconds + stages.check_seconds,
        refine: true,
        refine_seconds: stages.bottom_seconds,
        refined_leaves: g.bottoms,
        top_rule: spec.top.name(),
        cost_seconds,
        total_seconds,
    };
    SampledBuild { tree, stats, info }
}

/// Sampled build over triangles (indices of the result refer to `tris`).
pub fn sampled_triangles(tris: &[[Vec3; 3]], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    pipeline(tris, params, spec)
}

/// Sampled build over points (the thesis's kind; pass deduplicated vertices).
pub fn sampled_points(pts: &[Vec3], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    pipeline(pts, params, spec)
}

/// Sampled build over spheres (a point cloud as ray targets).
pub fn sampled_spheres(spheres: &[Sphere], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    pipeline(spheres, params, spec)
}

/// The primitives of one kind of a scene, prepared once and sampled many times.
pub enum PrimSet {
    Triangles(Vec<[Vec3; 3]>),
    Points(Vec<Vec3>),
}

impl PrimSet {
    /// The scene's triangles, its distinct vertices for points, or every triangle's corners for corners.
    pub fn from_scene(scene: &Scene, kind: PrimKind) -> PrimSet {
        match kind {
            PrimKind::Triangles => PrimSet::Triangles(scene.triangle_soup()),
            PrimKind::Points => PrimSet::Points(scene.unique_points()),
            PrimKind::Corners => PrimSet::Points(scene.corners()),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            PrimSet::Triangles(t) => t.len(),
            PrimSet::Points(p) => p.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The full (unsampled) build over this set, as `kdsample build` does it.
    pub fn build_full(&self, params: &BuildParams) -> KdTree {
        match self {
            PrimSet::Triangles(t) => KdTree::build(&Triangles(t), params),
            PrimSet::Points(p) => KdTree::build(&Points(p), params),
        }
    }

    /// The tree every command builds: the sampled pipeline's with `spec`, else the full build, with its
    /// statistics (`degenerate_skipped` copied in) and, when sampled, the pipeline's fields.
    pub fn tree(
        &self,
        params: &BuildParams,
        spec: Option<&SampleSpec>,
        degenerate_skipped: usize,
    ) -> Result<(KdTree, TreeStats, Option<SampleInfo>)> {
        Ok(match spec {
            Some(spec) => {
                let b = self.sampled(params, spec, degenerate_skipped)?;
                (b.tree, b.stats, Some(b.info))
            }
            None => {
                let tree = self.build_full(params);
                let stats = tree.stats(self.len(), degenerate_skipped);
                (tree, stats, None)
            }
        })
    }

    /// Runs the sampled pipeline on this set; `degenerate_skipped` is copied into the statistics.
    pub fn sampled(&self, params: &BuildParams, spec: &SampleSpec, degenerate_skipped: usize) -> Result<SampledBuild> {
        let mut b = match self {
            PrimSet::Triangles(t) => sampled_triangles(t, params, spec)?,
            PrimSet::Points(p) => sampled_points(p, params, spec)?,
        };
        b.stats.degenerate_skipped = degenerate_skipped;
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_size_is_ceil_of_percent() {
        assert_eq!(sample_size(1000, 100.0), 1000);
        assert_eq!(sample_size(1000, 10.0), 100);
        assert_eq!(sample_size(871_414, 10.0), 87_142);
        assert_eq!(sample_size(1000, 0.05), 1);
        assert_eq!(sample_size(3, 1.0), 1);
    }

    #[test]
    fn sample_indices_are_distinct_sorted_and_seeded() {
        let a = sample_indices(10_000, 5.0, 7);
        assert_eq!(a.len(), 500);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(a, sample_indices(10_000, 5.0, 7));
        assert_ne!(a, sample_indices(10_000, 5.0, 8));
        assert_eq!(sample_indices(5, 100.0, 3), vec![0, 1, 2, 3, 4]);
    }

    #[test]
    fn percent_out_of_range_is_an_error() {
        for p in [0.0, -1.0, 100.5, f64::NAN] {
            let spec = SampleSpec::new(p, 1);
            assert!(spec.validate().is_err(), "{p}");
        }
    }
}
