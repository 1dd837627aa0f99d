//! Points within a radius of a query (inclusive: reduced distance at most the radius's), their count,
//! and counts by distance band; and the same from every point of one tree against another (scipy's
//! `query_ball_tree`, `query_pairs`, `count_neighbors`, `sparse_distance_matrix`), one query per point in
//! the tree's leaf order (neighbouring queries one after the other), in parallel on rayon's pool.
//! With `eps > 0` the radius is `r * (1 + eps)`: every point within `r / (1 + eps)` is found and none
//! beyond `r * (1 + eps)`, as scipy promises, and the answer does not depend on the tree's shape.

use rayon::prelude::*;

use super::metric::{Kernel, Space, with_space};
use super::{LEAF, Metric, PointIndex};

/// Queries per parallel task in the tree-against-tree walks (fixed, so sums do not depend on threads).
const CHUNK: usize = 512;

/// `r` (with `eps`) as the reduced bound a ball query compares with.
fn reduced_radius(m: Metric, r: f64, eps: f64) -> f64 {
    if eps > 0.0 { m.reduce(r * (1.0 + eps)) } else { m.reduce(r) }
}

impl PointIndex {
    /// Every point within distance `r` of `q`, as caller's indices in increasing order, into `out`
    /// (cleared first).
    pub fn within(&self, q: &[f64], r: f64, m: Metric, out: &mut Vec<u32>) {
        let mut found = Vec::new();
        self.within_with(q, r, m, 0.0, &mut found);
        out.clear();
        out.extend(found.iter().map(|f| f.0));
    }

    /// Every point within `r` (with `eps`, see the module) of `q` as (index, distance), by increasing
    /// index, into `out` (cleared first). A negative or NaN `r` finds nothing.
    pub fn within_with(&self, q: &[f64], r: f64, m: Metric, eps: f64, out: &mut Vec<(u32, f64)>) {
        assert_eq!(q.len(), self.dim, "a query point has {} coordinates, the tree's points {}", q.len(), self.dim);
        out.clear();
        if self.nodes.is_empty() || r.is_nan() || r < 0.0 {
            return;
        }
        let rr = reduced_radius(m, r, eps);
        let mut q2 = Vec::new();
        self.wrap(q, &mut q2);
        with_space!(m, self.dim, self.period.as_deref(), |sp| self
            .ball(&q2, rr, sp, |j, d| out.push((self.perm[j], d))));
        out.sort_unstable_by_key(|f| f.0);
        for f in out.iter_mut() {
            f.1 = m.distance(f.1);
        }
    }

    /// How many points lie within `r` (with `eps`) of `q`: nodes wholly inside are counted unvisited.
    pub fn count_within(&self, q: &[f64], r: f64, m: Metric, eps: f64) -> usize {
        assert_eq!(q.len(), self.dim, "a query point has {} coordinates, the tree's points {}", q.len(), self.dim);
        if self.nodes.is_empty() || r.is_nan() || r < 0.0 {
            return 0;
        }
        let rr = reduced_radius(m, r, eps);
        let mut q2 = Vec::new();
        self.wrap(q, &mut q2);
        let mut bins = [0.0];
        with_space!(m, self.dim, self.period.as_deref(), |sp| self.bands(&q2, &[rr], None, sp, &mut bins));
        bins[0] as usize
    }

    /// The walk of a ball query: `hit(j, reduced distance)` for each point `j` (leaf order) within `rr`.
    fn ball<K: Kernel, const D: usize, const P: bool>(
        &self,
        q: &[f64],
        rr: f64,
        sp: Space<'_, K, D, P>,
        mut hit: impl FnMut(usize, f64),
    ) {
        let dim = self.dim;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let b = &self.boxes[2 * dim * n..2 * dim * (n + 1)];
            if sp.box_near(q, &b[..dim], &b[dim..]) > rr {
                continue;
            }
            let node = self.nodes[n];
            if node.axis == LEAF {
                for j in node.a as usize..node.b as usize {
                    let d = sp.point(q, &self.sorted[j * dim..(j + 1) * dim]);
                    if d <= rr {
                        hit(j, d);
                    }
                }
            } else {
                stack.push(node.right as usize);
                stack.push(n + 1);
            }
        }
    }

    /// Adds to `bins[i]` the weight of the points whose reduced distance from `q` is in band `i`: at
    /// most `radii[i]` and more than every smaller radius (`radii` reduced and increasing); weights are
    /// 1 each, or from `prefix` (the running sums of the weights in leaf order, `len() + 1` values).
    /// Nodes wholly in one band are added unvisited (without a period, where the bounds are exact).
    fn bands<K: Kernel, const D: usize, const P: bool>(
        &self,
        q: &[f64],
        radii: &[f64],
        prefix: Option<&[f64]>,
        sp: Space<'_, K, D, P>,
        bins: &mut [f64],
    ) {
        let dim = self.dim;
        let last = radii[radii.len() - 1];
        let band = |d: f64| radii.partition_point(|&r| r < d);
        let weight = |a: usize, b: usize| match prefix {
            Some(w) => w[b] - w[a],
            None => (b - a) as f64,
        };
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let b = &self.boxes[2 * dim * n..2 * dim * (n + 1)];
            let (lo, hi) = (&b[..dim], &b[dim..]);
            let near = sp.box_near(q, lo, hi);
            if near > last {
                continue;
            }
            let node = self.nodes[n];
            if !P {
                let i = band(near);
                if band(sp.box_far(q, lo, hi)) == i {
                    bins[i] += weight(node.a as usize, node.b as usize);
                    continue;
                }
            }
            if node.axis == LEAF {
                for j in node.a as usize..node.b as usize {
                    let i = band(sp.point(q, &self.sorted[j * dim..(j + 1) * dim]));
                    if i < bins.len() {
                        bins[i] += weight(j, j + 1);
                    }
                }
            } else {
                stack.push(node.right as usize);
                stack.push(n + 1);
            }
        }
    }

    /// For every point `i` of `self`, the points of `other` within `r` (with `eps`) of it, by increasing
    /// index: scipy's `query_ball_tree`. Distances are measured in `other`'s space (its period).
    pub fn ball_tree(&self, other: &PointIndex, r: f64, m: Metric, eps: f64) -> Vec<Vec<u32>> {
        let mut out = vec![Vec::new(); self.len()];
        let found = self.each_point(|q, buf: &mut Vec<(u32, f64)>| {
            other.within_with(q, r, m, eps, buf);
            buf.iter().map(|f| f.0).collect::<Vec<u32>>()
        });
        for (j, v) in found.into_iter().enumerate() {
            out[self.perm[j] as usize] = v;
        }
        out
    }

    /// Every pair `(i, j)`, `i < j`, of points within `r` (with `eps`) of each other: scipy's
    /// `query_pairs`, in the tree's leaf order (deterministic; sort them for another order). Each pair is
    /// found once, from its point earlier in leaf order, whose walk skips the nodes wholly before it.
    pub fn pairs(&self, r: f64, m: Metric, eps: f64) -> Vec<(u32, u32)> {
        if self.nodes.is_empty() || r.is_nan() || r < 0.0 {
            return Vec::new();
        }
        let rr = reduced_radius(m, r, eps);
        let dim = self.dim;
        let chunks: Vec<Vec<(u32, u32)>> = (0..self.len().div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut found = Vec::new();
                let mut q2 = Vec::new();
                for j0 in c * CHUNK..((c + 1) * CHUNK).min(self.len()) {
                    self.wrap(&self.sorted[j0 * dim..(j0 + 1) * dim], &mut q2);
                    let i = self.perm[j0];
                    with_space!(m, dim, self.period.as_deref(), |sp| self.ball_after(&q2, rr, sp, j0, |j| {
                        let o = self.perm[j];
                        found.push(if i < o { (i, o) } else { (o, i) });
                    }));
                }
                found
            })
            .collect();
        chunks.concat()
    }

    /// [`Self::ball`] restricted to the leaf order's points after `j0`: `hit(j)` for each within `rr`.
    fn ball_after<K: Kernel, const D: usize, const P: bool>(
        &self,
        q: &[f64],
        rr: f64,
        sp: Space<'_, K, D, P>,
        j0: usize,
        mut hit: impl FnMut(usize),
    ) {
        let dim = self.dim;
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = self.nodes[n];
            if node.b as usize <= j0 + 1 {
                continue;
            }
            let b = &self.boxes[2 * dim * n..2 * dim * (n + 1)];
            if sp.box_near(q, &b[..dim], &b[dim..]) > rr {
                continue;
            }
            if node.axis == LEAF {
                for j in (node.a as usize).max(j0 + 1)..node.b as usize {
                    if sp.point(q, &self.sorted[j * dim..(j + 1) * dim]) <= rr {
                        hit(j);
                    }
                }
            } else {
                stack.push(node.right as usize);
                stack.push(n + 1);
            }
        }
    }

    /// Every `(i, j, distance)` with point `i` of `self` and `j` of `other` within `max_distance`,
    /// sorted by `(i, j)`: scipy's `sparse_distance_matrix`.
    pub fn distances_within(&self, other: &PointIndex, max_distance: f64, m: Metric) -> Vec<(u32, u32, f64)> {
        let found = self.each_point(|q, buf: &mut Vec<(u32, f64)>| {
            other.within_with(q, max_distance, m, 0.0, buf);
            buf.clone()
        });
        let mut all: Vec<(u32, u32, f64)> = found
            .into_iter()
            .enumerate()
            .flat_map(|(j, v)| {
                let i = self.perm[j];
                v.into_iter().map(move |(o, d)| (i, o, d))
            })
            .collect();
        all.par_sort_unstable_by_key(|t| (t.0, t.1));
        all
    }

    /// Weighted pair counts by distance band between `self`'s points and `other`'s: `out[i]` sums
    /// `w_self[a] * w_other[b]` (1 where no weights) over pairs whose distance is at most `radii[i]` and
    /// more than every smaller radius (`radii` increasing): scipy's `count_neighbors` before its
    /// cumulative sum. Weights are by the caller's index.
    pub fn count_bands(
        &self,
        other: &PointIndex,
        radii: &[f64],
        m: Metric,
        w_self: Option<&[f64]>,
        w_other: Option<&[f64]>,
    ) -> Vec<f64> {
        let mut total = vec![0.0; radii.len()];
        if radii.is_empty() || self.is_empty() || other.is_empty() {
            return total;
        }
        let rr: Vec<f64> = radii.iter().map(|&r| if r < 0.0 { -1.0 } else { m.reduce(r) }).collect();
        let prefix: Option<Vec<f64>> = w_other.map(|w| {
            let mut p = Vec::with_capacity(other.len() + 1);
            p.push(0.0);
            let mut acc = 0.0;
            for &i in &other.perm {
                acc += w[i as usize];
                p.push(acc);
            }
            p
        });
        let dim = self.dim;
        let chunks: Vec<Vec<f64>> = (0..self.len().div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut sums = vec![0.0; rr.len()];
                let mut bins = vec![0.0; rr.len()];
                let mut q2 = Vec::new();
                for j in c * CHUNK..((c + 1) * CHUNK).min(self.len()) {
                    bins.iter_mut().for_each(|b| *b = 0.0);
                    other.wrap(&self.sorted[j * dim..(j + 1) * dim], &mut q2);
                    with_space!(m, dim, other.period.as_deref(), |sp| other.bands(
                        &q2,
                        &rr,
                        prefix.as_deref(),
                        sp,
                        &mut bins
                    ));
                    let w = w_self.map_or(1.0, |w| w[self.perm[j] as usize]);
                    for (s, b) in sums.iter_mut().zip(&bins) {
                        *s += w * b;
                    }
                }
                sums
            })
            .collect();
        for c in chunks {
            for (t, s) in total.iter_mut().zip(c) {
                *t += s;
            }
        }
        total
    }

    /// `f(point, scratch)` for each of `self`'s points in leaf order, in parallel; the answers in that order.
    fn each_point<T: Send>(&self, f: impl Fn(&[f64], &mut Vec<(u32, f64)>) -> T + Sync) -> Vec<T> {
        let dim = self.dim;
        self.sorted
            .par_chunks(dim.max(1) * CHUNK)
            .flat_map_iter(|c| {
                let mut buf = Vec::new();
                c.chunks(dim.max(1)).map(|q| f(q, &mut buf)).collect::<Vec<T>>()
            })
            .collect()
    }
}
