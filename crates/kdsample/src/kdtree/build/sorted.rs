//! The thesis's own builder (its section 4.3.1), as written: a node's points sorted along an axis, a
//! split at index i sends the first i to the left child and the rest to the right (so no child is ever
//! empty), every split's cost carries (1 - eb), a leaf at 1..=`leaf_size` points or the depth limit,
//! and when no suitable split is found, two retries on the other axes.
//!
//! A primitive stands for the centre of its box (a point is itself). The index partition decides the
//! tree's shape only: the leaves are then filled by the side rule (`refill.rs`), a primitive on a
//! plane going left, into the closed left box, as the thesis's refill sends a point; so the tree is
//! exact like any other. Points sorted once per axis (keys of position and index, ties by index as the
//! thesis's vector keeps them) are partitioned stably, O(N log N) in all.

use std::sync::atomic::{AtomicBool, Ordering};

use super::prims::Primitives;
use super::sah::{AxisSah, Output, ordered, unordered};
use crate::geometry::Aabb;
use crate::kdtree::node::KdNode;
use crate::kdtree::params::{BuildParams, BuilderKind, SortedAxes, SortedStop};

/// Nodes with more points than this have their children built as parallel tasks.
const PARALLEL: usize = 8 * 1024;

/// A point's sort key on one axis: its position (order-preserving bits) above its index.
#[inline(always)]
fn key(pos: f32, id: u32) -> u64 {
    ((ordered(pos) as u64) << 32) | id as u64
}

#[inline(always)]
fn key_pos(k: u64) -> f32 {
    unordered((k >> 32) as u32)
}

#[inline(always)]
fn key_id(k: u64) -> u32 {
    k as u32
}

/// A split at index `index` of the sorted list on `axis`: the plane at that point's position.
#[derive(Clone, Copy, Debug)]
struct IndexSplit {
    axis: usize,
    index: usize,
    pos: f32,
    cost: f32,
}

struct Sorted<'a> {
    params: BuildParams,
    axes: SortedAxes,
    stop: SortedStop,
    max_depth: u32,
    /// Scratch side marks by point id (true: left), written for disjoint ids by parallel tasks.
    left: &'a [AtomicBool],
}

/// Builds the thesis's tree shape over `points` (ids 0..n) inside `root` (which holds every point);
/// the returned leaves hold the index partition's points, which the caller replaces by a refill.
pub(crate) fn build(points: &[glam::Vec3], params: &BuildParams, max_depth: u32, root: Aabb) -> Output {
    let (axes, stop) = match params.builder {
        BuilderKind::Sorted { axes, stop } => (axes, stop),
        _ => (SortedAxes::Longest, SortedStop::Inside),
    };
    let n = points.len();
    let mut out = Output::default();
    if n == 0 {
        out.nodes.push(KdNode::leaf(0, 0));
        return out;
    }
    let lists: [Vec<u64>; 3] = std::array::from_fn(|k| {
        use rayon::prelude::*;
        let mut l: Vec<u64> = points.iter().enumerate().map(|(i, p)| key(p[k], i as u32)).collect();
        l.par_sort_unstable();
        l
    });
    let left: Vec<AtomicBool> = (0..n).map(|_| AtomicBool::new(false)).collect();
    let b = Sorted { params: *params, axes, stop, max_depth, left: &left };
    b.node(lists, root, 0, &mut out);
    out
}

impl Sorted<'_> {
    fn node(&self, lists: [Vec<u64>; 3], cell: Aabb, depth: u32, out: &mut Output) {
        let n = lists[0].len();
        let split = if n <= self.params.leaf_size as usize || depth >= self.max_depth {
            None
        } else {
            self.find_split(&lists, &cell)
        };
        let Some(s) = split else {
            out.nodes.push(KdNode::leaf(n as u32, out.prim_indices.len() as u32));
            out.prim_indices.extend(lists[0].iter().map(|&k| key_id(k)));
            return;
        };
        let here = out.nodes.len();
        out.nodes.push(KdNode::leaf(0, 0)); // placeholder until the above child's index is known
        let (below, above) = self.partition(lists, s);
        let (bc, ac) = cell.split(s.axis, s.pos);
        let above_index = if n > PARALLEL {
            let (b, a) = rayon::join(
                || {
                    let mut o = Output::default();
                    self.node(below, bc, depth + 1, &mut o);
                    o
                },
                || {
                    let mut o = Output::default();
                    self.node(above, ac, depth + 1, &mut o);
                    o
                },
            );
            out.append(b);
            let idx = out.nodes.len();
            out.append(a);
            idx
        } else {
            self.node(below, bc, depth + 1, out);
            let idx = out.nodes.len();
            self.node(above, ac, depth + 1, out);
            idx
        };
        // A point on the plane belongs to the closed left box: the refill sends it below.
        out.nodes[here] = KdNode::inner(s.axis, s.pos, above_index as u32, true);
    }

    /// The cheapest suitable split: on the cell's longest axis, retrying the two others in turn when
    /// it has none (`Longest`), or the cheapest over all three (`All`).
    fn find_split(&self, lists: &[Vec<u64>; 3], cell: &Aabb) -> Option<IndexSplit> {
        match self.axes {
            SortedAxes::Longest => {
                let first = cell.longest_axis();
                (0..3).find_map(|r| self.axis_split(&lists[(first + r) % 3], cell, (first + r) % 3))
            }
            SortedAxes::All => {
                (0..3).filter_map(|k| self.axis_split(&lists[k], cell, k)).fold(None, |best: Option<IndexSplit>, s| {
                    match best {
                        Some(b) if b.cost <= s.cost => Some(b),
                        _ => Some(s),
                    }
                })
            }
        }
    }

    /// The cheapest split of `list` (sorted on `axis`) at an index 1..n whose point lies strictly
    /// inside the cell (a plane on a face would leave a child of no volume), with formula (1):
    /// `trav + isect * (1 - eb) * (pL * i + pR * (n - i))`; with `Cheaper`, only splits cheaper than a
    /// leaf (`isect * n`) are suitable. Of equal costs the first index wins.
    fn axis_split(&self, list: &[u64], cell: &Aabb, axis: usize) -> Option<IndexSplit> {
        if cell.extent()[axis] <= 0.0 {
            return None;
        }
        let p = &self.params;
        let n = list.len();
        let sah = AxisSah::new(cell, axis);
        let scale = p.isect_cost * (1.0 - p.empty_bonus);
        let limit = match self.stop {
            SortedStop::Inside => f32::INFINITY,
            SortedStop::Cheaper => p.isect_cost * n as f32,
        };
        let (lo, hi) = (ordered(cell.lo[axis]), ordered(cell.hi[axis]));
        let mut best: Option<IndexSplit> = None;
        for (i, &k) in list.iter().enumerate().skip(1) {
            let pk = (k >> 32) as u32;
            if pk <= lo || pk >= hi {
                continue;
            }
            let pos = key_pos(k);
            let (pl, pr) = sah.fractions(pos);
            let cost = p.trav_cost + scale * (pl * i as f32 + pr * (n - i) as f32);
            if cost < limit && best.is_none_or(|b| cost < b.cost) {
                best = Some(IndexSplit { axis, index: i, pos, cost });
            }
        }
        best
    }

    /// The children's lists: the split axis's list cut at the index, the others filtered stably.
    fn partition(&self, mut lists: [Vec<u64>; 3], s: IndexSplit) -> ([Vec<u64>; 3], [Vec<u64>; 3]) {
        let mut right_k = lists[s.axis].split_off(s.index);
        let left_k = std::mem::take(&mut lists[s.axis]);
        for &k in &left_k {
            self.left[key_id(k) as usize].store(true, Ordering::Relaxed);
        }
        for &k in &right_k {
            self.left[key_id(k) as usize].store(false, Ordering::Relaxed);
        }
        let mut below: [Vec<u64>; 3] = Default::default();
        let mut above: [Vec<u64>; 3] = Default::default();
        for j in 0..3 {
            if j == s.axis {
                continue;
            }
            let src = std::mem::take(&mut lists[j]);
            let (mut l, mut r) = (Vec::with_capacity(left_k.len()), Vec::with_capacity(right_k.len()));
            for k in src {
                if self.left[key_id(k) as usize].load(Ordering::Relaxed) {
                    l.push(k);
                } else {
                    r.push(k);
                }
            }
            below[j] = l;
            above[j] = r;
        }
        right_k.shrink_to_fit();
        below[s.axis] = left_k;
        above[s.axis] = right_k;
        (below, above)
    }
}

/// The thesis's tree over `items` (a primitive and its box, clipped to `cell`) inside `cell`: the shape
/// from the boxes' centres, the leaves filled with the items by the side rule.
pub(crate) fn build_filled<P: Primitives>(
    prims: &P,
    params: &BuildParams,
    max_depth: u32,
    cell: Aabb,
    items: Vec<(u32, Aabb)>,
) -> Output {
    let centres: Vec<glam::Vec3> = items.iter().map(|(_, b)| b.center()).collect();
    let mut out = build(&centres, params, max_depth, cell);
    drop(centres);
    out.prim_indices = super::side::fill_shape(&mut out.nodes, prims, cell, items);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kdtree::{KdTree, Points};
    use glam::Vec3;

    fn params(axes: SortedAxes, stop: SortedStop) -> BuildParams {
        BuildParams { builder: BuilderKind::Sorted { axes, stop }, ..BuildParams::thesis() }
    }

    fn cloud(n: usize, dups: usize) -> Vec<Vec3> {
        // A deterministic spread of points with every position repeated `dups` times (as corners are).
        (0..n)
            .flat_map(|i| {
                let f = i as f32;
                std::iter::repeat_n(
                    Vec3::new((f * 0.618).fract() * 4.0, (f * 0.414).fract(), (f * 0.732).fract() * 2.0),
                    dups,
                )
            })
            .collect()
    }

    fn bounds(pts: &[Vec3]) -> Aabb {
        Aabb::from_points(pts)
    }

    #[test]
    fn index_splits_never_leave_a_child_empty_and_stop_at_the_leaf_size() {
        for axes in [SortedAxes::Longest, SortedAxes::All] {
            for dups in [1, 6] {
                let pts = cloud(2000, dups);
                let out = build(&pts, &params(axes, SortedStop::Inside), 50, bounds(&pts));
                let leaves: Vec<u32> = out.nodes.iter().filter(|n| n.is_leaf()).map(|n| n.prim_count()).collect();
                assert!(leaves.iter().all(|&c| c >= 1), "an index split left a child empty");
                assert_eq!(leaves.iter().sum::<u32>() as usize, pts.len(), "every point in exactly one leaf");
                // Above 32 only where no plane lies strictly inside the cell (a cluster of duplicates).
                let big = leaves.iter().filter(|&&c| c > 32).count();
                assert!(big == 0 || dups > 1, "{big} leaves above 32 points without duplicates");
                let mut ids = out.prim_indices.clone();
                ids.sort_unstable();
                assert_eq!(ids, (0..pts.len() as u32).collect::<Vec<_>>());
            }
        }
    }

    #[test]
    fn ties_at_one_coordinate_split_by_index_and_land_left_in_the_refill() {
        // 40 points on the plane x = 1 inside a cell from x = 0 to 2: the only candidate plane is x = 1,
        // and the index split puts the first of them left, the rest right.
        let mut pts: Vec<Vec3> = (0..40).map(|i| Vec3::new(1.0, i as f32 / 40.0, 0.0)).collect();
        pts.push(Vec3::new(0.0, 0.0, 0.0));
        pts.push(Vec3::new(2.0, 1.0, 0.0));
        let p = params(SortedAxes::Longest, SortedStop::Inside);
        let out = build(&pts, &p, 50, bounds(&pts));
        let root = out.nodes[0];
        assert!(!root.is_leaf() && root.axis() == 0 && root.split() == 1.0 && root.planar_below());
        let below = out.nodes[1];
        let above = out.nodes[root.above_child() as usize];
        let count = |n: &KdNode| if n.is_leaf() { n.prim_count() } else { u32::MAX };
        assert!(count(&below) >= 1 && count(&above) >= 1, "both children hold points before the refill");
        // The refill sends every point on the plane into the closed left box.
        let tree = KdTree::build(&Points(&pts), &p);
        assert_eq!(crate::verify::verify_points(&tree, &pts), Vec::<usize>::new(), "every point in its leaf");
        let left = tree.leaf_prims(&tree.nodes()[1]).len();
        assert_eq!(left, 41, "the 40 points on the plane and the one left of it: {left}");
    }

    #[test]
    fn the_longest_axis_retries_the_others_when_it_has_no_plane_inside() {
        // x is the longest axis, but every point lies on the cell's x faces: the split is on y.
        let pts: Vec<Vec3> =
            (0..64).map(|i| Vec3::new(if i % 2 == 0 { 0.0 } else { 8.0 }, i as f32 / 64.0, 0.0)).collect();
        let out = build(&pts, &params(SortedAxes::Longest, SortedStop::Inside), 50, bounds(&pts));
        assert_eq!(out.nodes[0].axis(), 1);
    }

    #[test]
    fn every_split_pays_one_minus_eb_and_cheaper_stops_where_a_leaf_is_cheaper() {
        let pts = cloud(200, 1);
        let base = params(SortedAxes::All, SortedStop::Cheaper);
        // The cell is 4 x 1 x 2: halving x gives each child 4/7 of its area, so the best split of 200
        // spread points costs about 100 + (1 - eb) * 4/7 * 200 at isect 1, against a leaf's 200.
        let split = |eb: f32| {
            let p = BuildParams { trav_cost: 100.0, isect_cost: 1.0, empty_bonus: eb, ..base };
            !build(&pts, &p, 50, bounds(&pts)).nodes[0].is_leaf()
        };
        assert!(split(0.5), "100 + 0.5 * ~114 < 200: split");
        assert!(!split(0.0), "100 + ~114 >= 200 without the bonus: leaf");
        // `inside` splits whatever the costs.
        let p = BuildParams { trav_cost: 1e6, ..params(SortedAxes::All, SortedStop::Inside) };
        assert!(!build(&pts, &p, 50, bounds(&pts)).nodes[0].is_leaf());
    }
}
