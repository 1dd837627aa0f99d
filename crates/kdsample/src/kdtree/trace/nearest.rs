//! The nearest triangle to a point: a walk down the tree, near child first, that drops every cell
//! farther than the best distance found so far (a shrinking ball). Exact: the answer is the one
//! testing every triangle gives, bit for bit. Each triangle's nearest point and distance are
//! evaluated in f64 ([`closest_point_on_triangle_f64`]) and candidates compared by the f64 distance;
//! the cells' and triangles' boxes are rejected in f32, with a slack.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use glam::Vec3;

use super::layout::with_child_rule;
use super::query::TriangleAccel;
use super::traverse::{Counters, NoCounters};
use crate::geometry::{Aabb, closest_point_on_triangle_f64};
use crate::kdtree::node::{ChildOrder, DepthFirst};
use crate::kdtree::{KdNode, KdTree};

/// A triangle's point nearest a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// The nearest point of the triangle (the f32 rounding of the f64 point).
    pub point: Vec3,
    /// The triangle's index (as the tree's primitives).
    pub prim: u32,
    /// Barycentric weights of the triangle's corners 1 and 2 at `point`.
    pub u: f32,
    pub v: f32,
    /// Squared distance from the query point to the triangle, rounded to f32 (`dist2_f64` rounded).
    pub dist2: f32,
    /// Squared distance from the query point to the triangle's f64 nearest point: what candidates are
    /// compared by.
    pub dist2_f64: f64,
}

impl Nearest {
    /// Whether this beats `best`: nearer, or as near with a lower index (so ties are deterministic).
    #[inline]
    fn beats(&self, best: &Option<Nearest>) -> bool {
        match best {
            None => true,
            Some(b) => self.dist2_f64 < b.dist2_f64 || (self.dist2_f64 == b.dist2_f64 && self.prim < b.prim),
        }
    }
}

/// The point of triangle `prim` nearest `p` (the brute-force reference's test).
#[inline]
fn nearest_of(tris: &[[Vec3; 3]], prim: u32, p: Vec3) -> Nearest {
    let [a, b, c] = tris[prim as usize];
    nearest_point(p, a, b, c, prim)
}

/// The point of triangle `(a, b, c)` (index `prim`) nearest `p`, evaluated in f64: the one test of
/// brute force and the tree.
#[inline(always)]
fn nearest_point(p: Vec3, a: Vec3, b: Vec3, c: Vec3, prim: u32) -> Nearest {
    let p64 = p.as_dvec3();
    let (q, u, v) = closest_point_on_triangle_f64(p64, a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    let dist2_f64 = (q - p64).length_squared();
    Nearest { point: q.as_vec3(), prim, u: u as f32, v: v as f32, dist2: dist2_f64 as f32, dist2_f64 }
}

/// Squared distance from `p` to the closed box `b` (0 inside).
#[inline]
fn box_dist2(b: &Aabb, p: Vec3) -> f32 {
    let d = (b.lo - p).max(p - b.hi).max(Vec3::ZERO);
    d.length_squared()
}

/// The triangle of `tris` (indexed as the tree's primitives) nearest `p`, None when there is none.
///
/// A cell is skipped only when its f32 distance exceeds the best (f64) distance by more than a
/// rounding slack scaled to the coordinates' magnitude M (1e-5 M): the nearest point of the winning
/// triangle lies in some leaf's cell, whose exact distance is at most the winner's, and the cell's
/// f32 distance errs by a few ulps of M (the box's differences, squares and sum), the reach's
/// rounding to f32 by an ulp of the reach (at most about 2M), the f64 distance by far less; so that
/// leaf is never skipped. The same holds for a triangle's own box, tested before the triangle.
pub fn nearest_triangle(tree: &KdTree, tris: &[[Vec3; 3]], p: Vec3) -> Option<Nearest> {
    let prims = tree.prim_indices();
    let (mut best, mut reach) = (None, (f32::INFINITY, slack(&tree.bounds(), p)));
    walk::<DepthFirst, _>(tree.nodes(), &tree.bounds(), p, &mut NoCounters, |off, count| {
        for &prim in &prims[off..off + count] {
            let [a, b, c] = tris[prim as usize];
            consider(p, a, b, c, prim, &mut best, &mut reach);
        }
        reach.0
    });
    best
}

/// The rounding slack on distances near `p` in a tree of root cell `root`.
fn slack(root: &Aabb, p: Vec3) -> f32 {
    1e-5 * p.abs().max_element().max(root.lo.abs().max(root.hi.abs()).max_element())
}

impl TriangleAccel {
    /// [`nearest_triangle`] over the accelerator's leaf-ordered triangles (a leaf's corners are
    /// neighbours in memory, where the tree's primitive indices scatter them), counting the nodes
    /// visited and triangles tested in `counters`. The same answer, bit for bit.
    pub fn nearest<C: Counters>(&self, p: Vec3, counters: &mut C) -> Option<Nearest> {
        let root = self.tree().bounds();
        let (mut best, mut reach) = (None, (f32::INFINITY, slack(&root, p)));
        let tests = |first: usize, count: usize| {
            let (block, stride, prims) = self.leaf_block(first, count);
            let at = |lane: usize, corner: usize| {
                let k = 3 * corner * stride + lane;
                Vec3::new(block[k], block[k + stride], block[k + 2 * stride])
            };
            for (lane, &prim) in prims.iter().enumerate().take(count) {
                consider(p, at(lane, 0), at(lane, 1), at(lane, 2), prim, &mut best, &mut reach);
            }
            reach.0
        };
        with_child_rule!(self.node_order(), O => walk::<O, C>(self.lane_nodes(), &root, p, counters, tests));
        best
    }
}

/// Tests triangle `prim` against the best so far; `reach` is (best distance + slack)^2 in f32 (for
/// the f32 box distances) and the slack.
#[inline(always)]
fn consider(p: Vec3, a: Vec3, b: Vec3, c: Vec3, prim: u32, best: &mut Option<Nearest>, reach: &mut (f32, f32)) {
    // The triangle's box is nearer than the triangle: skip it when that is out of reach.
    if box_dist2(&Aabb::new(a.min(b).min(c), a.max(b).max(c)), p) > reach.0 {
        return;
    }
    let cand = nearest_point(p, a, b, c, prim);
    if cand.beats(best) {
        let d = cand.dist2_f64.sqrt() + reach.1 as f64;
        reach.0 = (d * d) as f32;
        *best = Some(cand);
    }
}

/// The nearest-first walk over `nodes` (root cell `root`) from `p`: `leaf(data, count)` tests a
/// leaf's primitives and returns the squared reach (the squared distance, slack included, beyond
/// which nothing can improve the answer; infinite until one is known). Cells farther than the reach
/// are never visited.
#[inline(always)]
pub(crate) fn walk<O: ChildOrder, C: Counters>(
    nodes: &[KdNode],
    root: &Aabb,
    p: Vec3,
    counters: &mut C,
    mut leaf: impl FnMut(usize, usize) -> f32,
) {
    if nodes.is_empty() || root.is_empty() || !p.is_finite() {
        return;
    }
    let mut reach = f32::INFINITY;
    // Cells to visit, nearest first: the first leaves tested are near `p`, so the ball shrinks early
    // and few cells are left within it. Keys are squared distances' bits (non-negative floats order
    // as their bits do).
    let mut heap: BinaryHeap<Reverse<(u32, u32, [u32; 6])>> = BinaryHeap::with_capacity(64);
    let (mut node, mut cell) = (0usize, *root);
    loop {
        let n = &nodes[node];
        counters.node();
        if n.is_leaf() {
            counters.tests(n.prim_count() as usize);
            reach = leaf(n.prim_offset() as usize, n.prim_count() as usize);
        } else {
            let (near, far) = children::<O>(n, node, &cell, p);
            if !far.2 {
                let d = box_dist2(&far.1, p);
                if d <= reach {
                    heap.push(Reverse((d.to_bits(), far.0 as u32, pack(&far.1))));
                }
            }
            if !near.2 {
                (node, cell) = (near.0, near.1);
                continue;
            }
        }
        // The nearest cell left, if it is within reach of the best so far.
        let Some(Reverse((d, n, c))) = heap.pop() else { return };
        if f32::from_bits(d) > reach {
            return;
        }
        (node, cell) = (n as usize, unpack(&c));
    }
}

/// An inner node's children as (node, cell, empty), the one on `p`'s side first.
#[inline(always)]
fn children<O: ChildOrder>(
    n: &KdNode,
    node: usize,
    cell: &Aabb,
    p: Vec3,
) -> ((usize, Aabb, bool), (usize, Aabb, bool)) {
    let (axis, split) = (n.axis(), n.split());
    let (below, above) = cell.split(axis, split);
    let (bi, ai) = O::children(node, n);
    let below = (bi, below, n.below_empty());
    let above = (ai, above, n.above_empty());
    if p[axis] <= split { (below, above) } else { (above, below) }
}

/// A cell still to visit in [`walk_depth_first`]: node, squared distance from the query point, cell.
pub(crate) type Pending = (u32, f32, Aabb);

/// [`walk`] depth first, near child first, with a stack of the far cells (`stack`, the caller's,
/// reused between queries) in place of the heap: for point queries, whose leaves are cheap to test,
/// the heap's ordering costs more than the few extra cells it saves. The same contract and answers:
/// a cell farther than the reach is skipped, and distances round monotonically (a point in a cell is
/// never computed nearer than the cell), so nothing within the reach is missed.
#[inline(always)]
pub(crate) fn walk_depth_first(
    nodes: &[KdNode],
    root: &Aabb,
    p: Vec3,
    stack: &mut Vec<Pending>,
    mut leaf: impl FnMut(usize, usize) -> f32,
) {
    stack.clear();
    if nodes.is_empty() || root.is_empty() || !p.is_finite() {
        return;
    }
    let mut reach = f32::INFINITY;
    let (mut node, mut cell) = (0usize, *root);
    loop {
        let n = &nodes[node];
        if n.is_leaf() {
            reach = leaf(n.prim_offset() as usize, n.prim_count() as usize);
        } else {
            let (near, far) = children::<DepthFirst>(n, node, &cell, p);
            if !far.2 {
                let d = box_dist2(&far.1, p);
                if d <= reach {
                    stack.push((far.0 as u32, d, far.1));
                }
            }
            if !near.2 {
                (node, cell) = (near.0, near.1);
                continue;
            }
        }
        // The last far cell pushed that is still within reach (the ball may have shrunk since).
        loop {
            let Some((n, d, c)) = stack.pop() else { return };
            if d <= reach {
                (node, cell) = (n as usize, c);
                break;
            }
        }
    }
}

/// A box as bits, so that heap entries are totally ordered (only the distance key is compared first;
/// ties fall through to these, any order is fine).
fn pack(b: &Aabb) -> [u32; 6] {
    [b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z].map(f32::to_bits)
}

fn unpack(c: &[u32; 6]) -> Aabb {
    let f = c.map(f32::from_bits);
    Aabb::new(Vec3::new(f[0], f[1], f[2]), Vec3::new(f[3], f[4], f[5]))
}

/// [`nearest_triangle`] by testing every triangle.
pub fn brute_nearest_triangle(tris: &[[Vec3; 3]], p: Vec3) -> Option<Nearest> {
    let mut best = None;
    for prim in 0..tris.len() as u32 {
        let cand = nearest_of(tris, prim, p);
        if cand.beats(&best) {
            best = Some(cand);
        }
    }
    best
}
