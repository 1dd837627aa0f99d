//! Sampled construction (the thesis's method): shuffle the primitives with a seeded PCG generator, build
//! the SAH tree on the first ceil(p% * N), empty it, refill its leaves with all N, and cost the result.

use std::time::Instant;

use anyhow::{Result, bail};
use glam::Vec3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::kdtree::{BuildParams, KdTree, Points, Primitives, TreeStats, Triangles};
use crate::scene::{PrimKind, Scene};

/// Which primitive count the count-dependent depth rule (pbrt's 8 + 1.3 log2 N) is evaluated for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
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

/// What to sample: percent p in (0, 100], the shuffle's seed and the depth rule's count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleSpec {
    pub percent: f64,
    pub seed: u64,
    pub depth_from: DepthFrom,
}

impl SampleSpec {
    /// Checks that the percent lies in (0, 100]; the error names the value.
    pub fn validate(&self) -> Result<()> {
        if !(self.percent.is_finite() && self.percent > 0.0 && self.percent <= 100.0) {
            bail!("sample percent must be in (0, 100], got {}", self.percent);
        }
        Ok(())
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
    /// Growing the root cell to all primitives' box, emptying the leaves and refilling them with all
    /// primitives (0 at 100%: nothing to refill).
    pub refill_seconds: f64,
    /// Statistics and bottom-up SAH cost of the refilled tree.
    pub cost_seconds: f64,
    /// Wall time of all stages together (`build_seconds` in the stats is the builder's own).
    pub total_seconds: f64,
}

/// The pipeline's fields as lines for `kdsample build` without `--json`.
pub fn describe(s: &SampleInfo) -> String {
    format!(
        "  sample           {:>12}   ({}% , seed {}, depth rule from {})\n  stages           sample {:.3} s, \
         refill {:.3} s, cost {:.3} s, total {:.3} s",
        s.sample_size,
        s.sample_percent,
        s.seed,
        s.depth_from.name(),
        s.sample_seconds,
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

/// Number of primitives a p% sample of `n` takes: ceil(p/100 * n), at least 1 and at most n.
pub fn sample_size(n: usize, percent: f64) -> usize {
    if percent >= 100.0 {
        return n;
    }
    let k = (percent * n as f64 / 100.0).ceil() as usize;
    k.clamp(n.min(1), n)
}

/// The sample's indices into `0..n`, ascending: the first `sample_size` of a seeded PCG shuffle (a partial
/// Fisher-Yates, which draws the same distribution); the identity at 100%, so p = 100 is the full build.
pub fn sample_indices(n: usize, percent: f64, seed: u64) -> Vec<u32> {
    let k = sample_size(n, percent);
    let mut idx: Vec<u32> = (0..n as u32).collect();
    if k == n {
        return idx;
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    let (chosen, _) = idx.partial_shuffle(&mut rng, k);
    let mut out = chosen.to_vec();
    out.sort_unstable();
    out
}

/// An item type the builder takes slices of: triangle corners or points.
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

/// Runs the pipeline over `items` (triangles or points).
fn pipeline<T: Item>(items: &[T], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    let wrap = T::wrap;
    spec.validate()?;
    if items.is_empty() {
        bail!("no primitives to sample");
    }
    let n = items.len();
    let t0 = Instant::now();
    let idx = sample_indices(n, spec.percent, spec.seed);
    let full = idx.len() == n;
    let subset: Vec<T> = if full { Vec::new() } else { idx.iter().map(|&i| items[i as usize]).collect() };
    let sample_seconds = t0.elapsed().as_secs_f64();
    let depth_n = match spec.depth_from {
        DepthFrom::Sample => idx.len(),
        DepthFrom::Full => n,
    };
    let mut tree = if full {
        KdTree::build_with_depth_n(&wrap(items), params, depth_n)
    } else {
        KdTree::build_with_depth_n(&wrap(&subset), params, depth_n)
    };
    drop(subset);
    let t1 = Instant::now();
    if !full {
        // Refilling grows the root cell to the full set's box (a sample's may be smaller).
        tree.refill(&wrap(items));
    }
    let refill_seconds = if full { 0.0 } else { t1.elapsed().as_secs_f64() };
    let t2 = Instant::now();
    let stats = tree.stats(n, 0);
    let cost_seconds = t2.elapsed().as_secs_f64();
    let info = SampleInfo {
        sample_percent: spec.percent,
        sample_size: idx.len(),
        seed: spec.seed,
        depth_from: spec.depth_from,
        sample_seconds,
        refill_seconds,
        cost_seconds,
        total_seconds: t0.elapsed().as_secs_f64(),
    };
    Ok(SampledBuild { tree, stats, info })
}

/// Sampled build over triangles (indices of the result refer to `tris`).
pub fn sampled_triangles(tris: &[[Vec3; 3]], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    pipeline(tris, params, spec)
}

/// Sampled build over points (the thesis's kind; pass deduplicated vertices).
pub fn sampled_points(pts: &[Vec3], params: &BuildParams, spec: &SampleSpec) -> Result<SampledBuild> {
    pipeline(pts, params, spec)
}

/// The primitives of one kind of a scene, prepared once and sampled many times.
pub enum PrimSet {
    Triangles(Vec<[Vec3; 3]>),
    Points(Vec<Vec3>),
}

impl PrimSet {
    /// The scene's triangles, or its unique vertices for points.
    pub fn from_scene(scene: &Scene, kind: PrimKind) -> PrimSet {
        match kind {
            PrimKind::Triangles => PrimSet::Triangles(scene.triangle_soup()),
            PrimKind::Points => PrimSet::Points(scene.unique_points()),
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
            let spec = SampleSpec { percent: p, seed: 1, depth_from: DepthFrom::Sample };
            assert!(spec.validate().is_err(), "{p}");
        }
    }
}
