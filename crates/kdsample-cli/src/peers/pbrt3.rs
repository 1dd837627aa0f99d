//! pbrt-v3's `KdTreeAccel` construction re-implemented as a baseline (`--peers pbrt3-kd`), so the gain
//! of the O(N log N) event builder is measured against the algorithm it replaces, not claimed.
//!
//! Follows `KdTreeAccel::KdTreeAccel` and `KdTreeAccel::buildTree` of pbrt-v3
//! (`src/accelerators/kdtreeaccel.cpp`), step for step: per node, the edges of the node's primitives
//! along one axis are generated from the *unclipped* primitive bounds and sorted (O(N log^2 N) over the
//! tree); only the node's longest axis is swept, the other two only when it offers no split inside the
//! cell; leaves follow pbrt's stopping rules. One thread. The output is a [`KdTree`] in this crate's
//! node format, so it is traced by the same traversal: the comparison measures the build and its tree.

use std::time::Instant;

use kdsample::geometry::Aabb;
use kdsample::kdtree::node::{MAX_LEAF_PRIMS, MAX_NODES, mark_empty_children};
use kdsample::kdtree::{BuildParams, KdNode, KdTree, Primitives};

/// pbrt-v3's `buildTree` makes a leaf once this many refinements on the path cost more than a leaf
/// (`badRefines == 3`, a constant there, not a constructor argument).
const PBRT_BAD_REFINES: u32 = 3;

/// Builds the tree the way pbrt-v3's `KdTreeAccel` constructor does, over `prims`' bounding boxes.
///
/// From `params` it takes what pbrt's constructor takes (`isectCost`, `traversalCost`, `emptyBonus`,
/// `maxPrims` = `leaf_size`, `maxDepth`); the stopping rules are pbrt's own (3 bad refines, retries).
pub fn build<P: Primitives>(prims: &P, params: &BuildParams) -> KdTree {
    let t0 = Instant::now();
    let n = prims.len();
    assert!(n < 1 << 31, "at most 2^31 primitives are supported");
    // KdTreeAccel::KdTreeAccel: `if (maxDepth <= 0) maxDepth = std::round(8 + 1.3f *
    // Log2Int(int64_t(primitives.size())))` -- `max_depth_for` evaluates the same rule (MaxDepth::Pbrt).
    let max_depth = params.max_depth_for(n);
    // "Compute bounds for kd-tree construction": one world bound per primitive, and their union.
    let prim_bounds: Vec<Aabb> = (0..n as u32).map(|i| prims.bounds(i)).collect();
    let bounds = prim_bounds.iter().fold(Aabb::EMPTY, |b, p| b.union(*p));
    let mut b = Builder {
        prim_bounds,
        isect_cost: params.isect_cost,
        trav_cost: params.trav_cost,
        empty_bonus: params.empty_bonus,
        max_prims: params.leaf_size as usize,
        max_depth,
        edges: Vec::with_capacity(2 * n),
        nodes: Vec::new(),
        prim_indices: Vec::new(),
    };
    // "Initialize primNums for kd-tree construction" and start the recursion at the root.
    let prim_nums: Vec<u32> = (0..n as u32).collect();
    if n == 0 {
        b.nodes.push(KdNode::leaf(0, 0));
    } else {
        b.build_tree(&bounds, &prim_nums, 0, 0);
    }
    assert!(b.nodes.len() <= MAX_NODES, "tree exceeds {MAX_NODES} nodes");
    let mut nodes = b.nodes;
    mark_empty_children(&mut nodes);
    KdTree::from_parts(
        nodes,
        b.prim_indices,
        bounds,
        BuildParams { max_bad_refines: PBRT_BAD_REFINES, ..*params },
        max_depth,
        t0.elapsed().as_secs_f64(),
    )
    .expect("pbrt-v3's builder emits a depth-first tree")
}

/// pbrt-v3's `KdTreeAccel` state during construction.
struct Builder {
    /// `allPrimBounds`.
    prim_bounds: Vec<Aabb>,
    isect_cost: f32,
    trav_cost: f32,
    empty_bonus: f32,
    max_prims: usize,
    max_depth: u32,
    /// `edges[axis]`: one scratch array shared by every node, as in pbrt (a node is done with its edges
    /// before it recurses). pbrt keeps three, but only ever reads the one of the last axis it sorted.
    edges: Vec<u64>,
    nodes: Vec<KdNode>,
    prim_indices: Vec<u32>,
}

// A `BoundEdge` (t, primNum, type) packed into one u64 so that sorting the integers sorts by pbrt's
// comparator: `t` first, then type with Start < End (pbrt's `enum class EdgeType { Start, End }`);
// the primitive number last only makes ties deterministic (std::sort leaves their order unspecified).
const END_BIT: u64 = 1 << 31;
const PRIM_MASK: u64 = END_BIT - 1;

/// Maps an f32 to a u32 with the same order (and -0.0 equal to 0.0, as `==` has it).
#[inline(always)]
fn ordered(f: f32) -> u32 {
    let b = (f + 0.0).to_bits();
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

#[inline(always)]
fn unordered(u: u32) -> f32 {
    f32::from_bits(if u >> 31 == 1 { u & 0x7fff_ffff } else { !u })
}

#[inline(always)]
fn edge(t: f32, prim: u32, start: bool) -> u64 {
    ((ordered(t) as u64) << 32) | if start { 0 } else { END_BIT } | prim as u64
}

#[inline(always)]
fn edge_t(e: u64) -> f32 {
    unordered((e >> 32) as u32)
}

#[inline(always)]
fn is_start(e: u64) -> bool {
    e & END_BIT == 0
}

#[inline(always)]
fn edge_prim(e: u64) -> u32 {
    (e & PRIM_MASK) as u32
}

/// pbrt-v3's `Bounds3::MaximumExtent` (ties go to the later axis, unlike `Aabb::longest_axis`).
fn maximum_extent(b: &Aabb) -> usize {
    let d = b.hi - b.lo;
    if d.x > d.y && d.x > d.z {
        0
    } else if d.y > d.z {
        1
    } else {
        2
    }
}

impl Builder {
    /// `KdTreeAccel::buildTree` for the node about to be appended; `depth` counts up from the root
    /// (pbrt counts `depth` down from `maxDepth`; a leaf at `depth == max_depth` is its `depth == 0`).
    fn build_tree(&mut self, node_bounds: &Aabb, prim_nums: &[u32], depth: u32, mut bad_refines: u32) {
        let n = prim_nums.len();
        // "Initialize leaf node if termination criteria met"
        if n <= self.max_prims || depth >= self.max_depth {
            self.make_leaf(prim_nums);
            return;
        }
        // "Choose split axis position for interior node"
        let mut best_axis: Option<usize> = None;
        let mut best_offset = 0usize;
        let mut best_cost = f32::INFINITY;
        let old_cost = self.isect_cost * n as f32;
        let d = node_bounds.hi - node_bounds.lo;
        // Bounds3::SurfaceArea: 2 * (d.x * d.y + d.x * d.z + d.y * d.z).
        let total_sa = 2.0 * (d.x * d.y + d.x * d.z + d.y * d.z);
        let inv_total_sa = 1.0 / total_sa;
        // "Choose which axis to split along": the longest; `retrySplit` takes the next one.
        let mut axis = maximum_extent(node_bounds);
        let mut retries = 0;
        loop {
            // "Initialize edges for axis": from the unclipped primitive bounds.
            self.edges.clear();
            for &pn in prim_nums {
                let b = &self.prim_bounds[pn as usize];
                self.edges.push(edge(b.lo[axis], pn, true));
                self.edges.push(edge(b.hi[axis], pn, false));
            }
            // "Sort edges for axis": a full comparison sort of this node's 2n edges.
            self.edges.sort_unstable();
            // "Compute cost of all splits for axis to find best"
            let (lo, hi) = (node_bounds.lo[axis], node_bounds.hi[axis]);
            let (other0, other1) = ((axis + 1) % 3, (axis + 2) % 3);
            let (mut n_below, mut n_above) = (0usize, n);
            for (i, &e) in self.edges.iter().enumerate() {
                if !is_start(e) {
                    n_above -= 1;
                }
                let edge_t = edge_t(e);
                if edge_t > lo && edge_t < hi {
                    // "Compute child surface areas for split at edgeT"
                    let below_sa = 2.0 * (d[other0] * d[other1] + (edge_t - lo) * (d[other0] + d[other1]));
                    let above_sa = 2.0 * (d[other0] * d[other1] + (hi - edge_t) * (d[other0] + d[other1]));
                    let p_below = below_sa * inv_total_sa;
                    let p_above = above_sa * inv_total_sa;
                    let eb = if n_above == 0 || n_below == 0 { self.empty_bonus } else { 0.0 };
                    let cost = self.trav_cost
                        + self.isect_cost * (1.0 - eb) * (p_below * n_below as f32 + p_above * n_above as f32);
                    // "Update best split if this is lowest cost so far"
                    if cost < best_cost {
                        best_cost = cost;
                        best_axis = Some(axis);
                        best_offset = i;
                    }
                }
                if is_start(e) {
                    n_below += 1;
                }
            }
            debug_assert!(n_below == n && n_above == 0);
            // "Create leaf if no good splits were found": `if (bestAxis == -1 && retries < 2)` retry.
            if best_axis.is_none() && retries < 2 {
                retries += 1;
                axis = (axis + 1) % 3;
                continue;
            }
            break;
        }
        if best_cost > old_cost {
            bad_refines += 1;
        }
        let Some(best_axis) = best_axis else {
            self.make_leaf(prim_nums);
            return;
        };
        if (best_cost > 4.0 * old_cost && n < 16) || bad_refines == PBRT_BAD_REFINES {
            self.make_leaf(prim_nums);
            return;
        }
        // "Classify primitives with respect to split": starts before the chosen edge go below, ends
        // after it go above (a primitive spanning the plane goes to both). `edges` holds best_axis's
        // edges: a retry only happens while no axis has a split.
        let mut prims0 = Vec::with_capacity(n / 2 + 1);
        let mut prims1 = Vec::with_capacity(n / 2 + 1);
        for &e in &self.edges[..best_offset] {
            if is_start(e) {
                prims0.push(edge_prim(e));
            }
        }
        for &e in &self.edges[best_offset + 1..] {
            if !is_start(e) {
                prims1.push(edge_prim(e));
            }
        }
        let split_edge = self.edges[best_offset];
        let t_split = edge_t(split_edge);
        // Planar primitives on the plane: at an End edge they went below or to both sides, at a Start
        // edge above or to both (Start sorts before End at equal t), so the flag records the side.
        let planar_below = !is_start(split_edge);
        // "Recursively initialize children nodes": below child next, then the above child.
        let (bounds0, bounds1) = node_bounds.split(best_axis, t_split);
        let here = self.nodes.len();
        self.nodes.push(KdNode::leaf(0, 0)); // placeholder until the above child's index is known
        self.build_tree(&bounds0, &prims0, depth + 1, bad_refines);
        drop(prims0);
        let above_child = self.nodes.len();
        assert!(above_child <= MAX_NODES, "tree exceeds {MAX_NODES} nodes");
        self.nodes[here] = KdNode::inner(best_axis, t_split, above_child as u32, planar_below);
        self.build_tree(&bounds1, &prims1, depth + 1, bad_refines);
    }

    /// `KdAccelNode::InitLeaf`: pbrt stores one primitive inline; here every leaf is a range.
    fn make_leaf(&mut self, prim_nums: &[u32]) {
        assert!(prim_nums.len() <= MAX_LEAF_PRIMS);
        self.nodes.push(KdNode::leaf(prim_nums.len() as u32, self.prim_indices.len() as u32));
        self.prim_indices.extend_from_slice(prim_nums);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_sort_by_position_then_start_before_end() {
        let mut v = [edge(1.0, 0, false), edge(1.0, 1, true), edge(-2.0, 2, false), edge(0.5, 3, true)];
        v.sort_unstable();
        let order: Vec<u32> = v.iter().map(|&e| edge_prim(e)).collect();
        assert_eq!(order, vec![2, 3, 1, 0]);
        for f in [-3.5f32, -0.0, 0.0, 1e-30, 7.25, f32::MAX] {
            assert_eq!(edge_t(edge(f, 5, true)), f + 0.0);
        }
    }

    #[test]
    fn maximum_extent_breaks_ties_like_pbrt() {
        use glam::Vec3;
        assert_eq!(maximum_extent(&Aabb::new(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.5))), 1);
        assert_eq!(maximum_extent(&Aabb::new(Vec3::ZERO, Vec3::new(1.0, 1.0, 1.0))), 2);
        assert_eq!(maximum_extent(&Aabb::new(Vec3::ZERO, Vec3::new(2.0, 1.0, 1.0))), 0);
    }
}
