//! The nearest triangle to a point: a walk down the tree, near child first, that drops every cell
//! farther than the best distance found so far (a shrinking ball). Exact: the answer is the one
//! testing every triangle gives, bit for bit.

use glam::Vec3;

use super::KdTree;
use crate::geometry::{Aabb, closest_point_on_triangle};

/// A triangle's point nearest a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nearest {
    /// The nearest point of the triangle.
    pub point: Vec3,
    /// The triangle's index (as the tree's primitives).
    pub prim: u32,
    /// Barycentric weights of the triangle's corners 1 and 2 at `point`.
    pub u: f32,
    pub v: f32,
    /// Squared distance from the query point to `point`.
    pub dist2: f32,
}

impl Nearest {
    /// Whether this beats `best`: nearer, or as near with a lower index (so ties are deterministic).
    #[inline]
    fn beats(&self, best: &Option<Nearest>) -> bool {
        match best {
            None => true,
            Some(b) => self.dist2 < b.dist2 || (self.dist2 == b.dist2 && self.prim < b.prim),
        }
    }
}

#[inline]
fn nearest_of(tris: &[[Vec3; 3]], prim: u32, p: Vec3) -> Nearest {
    let [a, b, c] = tris[prim as usize];
    let (point, u, v) = closest_point_on_triangle(p, a, b, c);
    Nearest { point, prim, u, v, dist2: (point - p).length_squared() }
}

/// Squared distance from `p` to the closed box `b` (0 inside).
#[inline]
fn box_dist2(b: &Aabb, p: Vec3) -> f32 {
    let d = (b.lo - p).max(p - b.hi).max(Vec3::ZERO);
    d.length_squared()
}

/// The triangle of `tris` (indexed as the tree's primitives) nearest `p`, None when there is none.
///
/// A cell is skipped only when its distance exceeds the best distance by more than a rounding slack
/// scaled to the coordinates' magnitude: the nearest point of the winning triangle lies in some leaf's
/// cell, so that leaf is never skipped, whatever the rounding of the two distances.
pub fn nearest_triangle(tree: &KdTree, tris: &[[Vec3; 3]], p: Vec3) -> Option<Nearest> {
    let nodes = tree.nodes();
    let prims = tree.prim_indices();
    let root = tree.bounds();
    if nodes.is_empty() || root.is_empty() || !p.is_finite() {
        return None;
    }
    let scale = p.abs().max_element().max(root.lo.abs().max(root.hi.abs()).max_element());
    let slack = 1e-5 * scale;
    let mut best: Option<Nearest> = None;
    let mut best_reach = f32::INFINITY; // (best distance + slack)^2
    let mut stack: Vec<(usize, Aabb, f32)> = Vec::with_capacity(64);
    let (mut node, mut cell) = (0usize, root);
    loop {
        let n = &nodes[node];
        if n.is_leaf() {
            let off = n.prim_offset() as usize;
            for &prim in &prims[off..off + n.prim_count() as usize] {
                let cand = nearest_of(tris, prim, p);
                if cand.beats(&best) {
                    let d = cand.dist2.sqrt() + slack;
                    best_reach = d * d;
                    best = Some(cand);
                }
            }
        } else {
            let (axis, split) = (n.axis(), n.split());
            let (below, above) = cell.split(axis, split);
            let (b_node, a_node) = (node + 1, n.above_child() as usize);
            let (near, far) = if p[axis] <= split {
                ((b_node, below, n.below_empty()), (a_node, above, n.above_empty()))
            } else {
                ((a_node, above, n.above_empty()), (b_node, below, n.below_empty()))
            };
            if !far.2 {
                let d = box_dist2(&far.1, p);
                if d <= best_reach {
                    stack.push((far.0, far.1, d));
                }
            }
            if !near.2 {
                (node, cell) = (near.0, near.1);
                continue;
            }
        }
        // Next cell still within reach of the best so far.
        loop {
            let Some((n, c, d)) = stack.pop() else { return best };
            if d <= best_reach {
                (node, cell) = (n, c);
                break;
            }
        }
    }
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
