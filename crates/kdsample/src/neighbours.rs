//! Point trees that answer point queries, as scipy's `cKDTree` does: the k nearest points of a query
//! point and every point within a radius. Exact: the answers testing every point gives, ties in
//! distance broken by the lower index.

use glam::Vec3;
use rayon::prelude::*;

use crate::kdtree::nearest::{Pending, walk_depth_first};
use crate::kdtree::{BuildParams, KdTree, TreeStats};
use crate::sample::{PrimSet, SampleInfo, SampleSpec};
use crate::{Error, Result};

/// A k-d tree over points as given (duplicates kept, so indices are the caller's).
#[derive(Clone, Debug)]
pub struct PointTree {
    tree: KdTree,
    points: Vec<Vec3>,
    /// The points in the leaves' order (`points[prim_indices[j]]` at `j`): a leaf's points are
    /// neighbours in memory, where the indices scatter them.
    leaf_points: Vec<Vec3>,
    stats: TreeStats,
    sample: Option<SampleInfo>,
}

/// A query's scratch space: the walk's stack and the best points so far.
#[derive(Default)]
pub struct Scratch {
    stack: Vec<Pending>,
    found: Vec<(f32, u32)>,
}

impl PointTree {
    /// The tree over `points` (every coordinate finite), full or sampled as `spec` says.
    pub fn build(points: &[Vec3], params: &BuildParams, spec: Option<&SampleSpec>) -> Result<PointTree> {
        if points.is_empty() {
            return Err(Error::Input("no points".into()));
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::Input(format!("point {i} has a non-finite coordinate")));
        }
        params.validate().map_err(Error::Params)?;
        let set = PrimSet::Points(points.to_vec());
        let (tree, stats, sample) = set.tree(params, spec, 0)?;
        Ok(Self::from_tree(tree, points.to_vec(), stats, sample))
    }

    /// A point tree from a tree whose leaves hold every point in its cell (e.g. a sphere tree's).
    pub(crate) fn from_tree(tree: KdTree, points: Vec<Vec3>, stats: TreeStats, sample: Option<SampleInfo>) -> Self {
        let leaf_points = tree.prim_indices().par_iter().map(|&i| points[i as usize]).collect();
        PointTree { tree, points, leaf_points, stats, sample }
    }

    pub fn tree(&self) -> &KdTree {
        &self.tree
    }

    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    pub fn stats(&self) -> &TreeStats {
        &self.stats
    }

    pub fn sample_info(&self) -> Option<&SampleInfo> {
        self.sample.as_ref()
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The `k` points nearest `q` as (squared distance, index), nearest first (ties: lower index),
    /// into `out` (cleared first); fewer when the tree has fewer points.
    pub fn nearest_k(&self, q: Vec3, k: usize, out: &mut Vec<(f32, u32)>) {
        let mut scratch = Scratch::default();
        self.nearest_k_in(q, k, &mut scratch);
        out.clear();
        out.extend_from_slice(&scratch.found);
    }

    /// [`Self::nearest_k`] into `scratch.found`, reusing its buffers.
    fn nearest_k_in(&self, q: Vec3, k: usize, scratch: &mut Scratch) {
        let Scratch { stack, found } = scratch;
        found.clear();
        if k == 0 {
            return;
        }
        if k == 1 {
            let mut best = (f32::INFINITY, u32::MAX);
            walk_depth_first(self.tree.nodes(), &self.tree.bounds(), q, stack, |off, count| {
                for (p, &i) in self.leaf(off, count) {
                    let d = (*p - q).length_squared();
                    if d <= best.0 && (d, i) < best {
                        best = (d, i);
                    }
                }
                best.0
            });
            found.extend((best.1 != u32::MAX).then_some(best));
            return;
        }
        // `found` as a sorted list of the best k so far (k is small: insertion beats a heap).
        walk_depth_first(self.tree.nodes(), &self.tree.bounds(), q, stack, |off, count| {
            for (p, &i) in self.leaf(off, count) {
                let d = (*p - q).length_squared();
                let full = found.len() == k;
                if full && (d, i) >= found[k - 1] {
                    continue;
                }
                let at = found.partition_point(|&e| e < (d, i));
                if found.get(at) == Some(&(d, i)) {
                    continue; // a point in two leaves (on a split plane)
                }
                if full {
                    found.pop();
                }
                found.insert(at, (d, i));
            }
            if found.len() == k { found[k - 1].0 } else { f32::INFINITY }
        });
    }

    /// A leaf's points and their indices.
    #[inline(always)]
    fn leaf(&self, off: usize, count: usize) -> impl Iterator<Item = (&Vec3, &u32)> {
        self.leaf_points[off..off + count].iter().zip(&self.tree.prim_indices()[off..off + count])
    }

    /// Every point within distance `r` of `q` (squared distance <= r^2), by index, into `out`.
    pub fn within(&self, q: Vec3, r: f32, out: &mut Vec<u32>) {
        self.within_in(q, r, &mut Vec::new(), out);
    }

    /// [`Self::within`] with the walk's stack given.
    fn within_in(&self, q: Vec3, r: f32, stack: &mut Vec<Pending>, out: &mut Vec<u32>) {
        out.clear();
        let r2 = r * r;
        walk_depth_first(self.tree.nodes(), &self.tree.bounds(), q, stack, |off, count| {
            for (p, &i) in self.leaf(off, count) {
                if (*p - q).length_squared() <= r2 {
                    out.push(i);
                }
            }
            r2
        });
        out.sort_unstable();
        out.dedup();
    }

    /// [`Self::nearest_k`] of every query, in parallel: `k` (distance, index) per query, flat;
    /// `(inf, len)` where there are fewer than `k` points (as `cKDTree`).
    pub fn query(&self, queries: &[Vec3], k: usize) -> (Vec<f32>, Vec<u32>) {
        let missing = self.points.len() as u32;
        let rows: Vec<(Vec<f32>, Vec<u32>)> = queries
            .par_chunks(1024)
            .map(|c| {
                let (mut d, mut ix, mut scratch) =
                    (Vec::with_capacity(c.len() * k), Vec::with_capacity(c.len() * k), Scratch::default());
                for &q in c {
                    self.nearest_k_in(q, k, &mut scratch);
                    for j in 0..k {
                        let (dd, ii) = scratch.found.get(j).map_or((f32::INFINITY, missing), |&(d2, i)| (d2.sqrt(), i));
                        d.push(dd);
                        ix.push(ii);
                    }
                }
                (d, ix)
            })
            .collect();
        let (mut d, mut ix) = (Vec::with_capacity(queries.len() * k), Vec::with_capacity(queries.len() * k));
        for (a, b) in rows {
            d.extend(a);
            ix.extend(b);
        }
        (d, ix)
    }

    /// [`Self::within`] of every query, in parallel: query `i`'s points are
    /// `indices[splits[i]..splits[i + 1]]`.
    pub fn query_ball_point(&self, queries: &[Vec3], r: f32) -> (Vec<usize>, Vec<u32>) {
        let parts: Vec<(Vec<usize>, Vec<u32>)> = queries
            .par_chunks(1024)
            .map(|c| {
                let (mut counts, mut all, mut buf, mut stack) =
                    (Vec::with_capacity(c.len()), Vec::new(), Vec::new(), Vec::new());
                for &q in c {
                    self.within_in(q, r, &mut stack, &mut buf);
                    counts.push(buf.len());
                    all.extend_from_slice(&buf);
                }
                (counts, all)
            })
            .collect();
        let mut splits = vec![0usize];
        let mut indices = Vec::new();
        for (counts, all) in parts {
            for n in counts {
                splits.push(splits.last().expect("starts with 0") + n);
            }
            indices.extend(all);
        }
        (splits, indices)
    }
}

/// [`PointTree::nearest_k`] by testing every point.
pub fn brute_nearest_k(points: &[Vec3], q: Vec3, k: usize) -> Vec<(f32, u32)> {
    let mut all: Vec<(f32, u32)> =
        points.iter().enumerate().map(|(i, p)| ((*p - q).length_squared(), i as u32)).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    all.truncate(k);
    all
}

/// [`PointTree::within`] by testing every point.
pub fn brute_within(points: &[Vec3], q: Vec3, r: f32) -> Vec<u32> {
    let r2 = r * r;
    (0..points.len() as u32).filter(|&i| (points[i as usize] - q).length_squared() <= r2).collect()
}
