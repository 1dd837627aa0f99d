//! Tree statistics and the bottom-up SAH cost, computed by walking the finished node array.

use serde::{Deserialize, Serialize};

use super::KdTree;
use crate::geometry::Aabb;

/// What `kdsample build` reports about a tree. Field names are a stable interface.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TreeStats {
    /// Primitives the tree was built over.
    pub primitives: usize,
    /// Zero-area triangles left out of the tree.
    pub degenerate_skipped: usize,
    pub nodes: usize,
    pub inner_nodes: usize,
    pub leaves: usize,
    pub leaves_one_prim: usize,
    pub empty_leaves: usize,
    /// Depth of the deepest leaf (the root is at depth 0).
    pub max_depth: u32,
    /// Total primitive references over all leaves.
    pub prim_refs: usize,
    /// Bottom-up SAH cost: leaf `isect * n`, inner `trav + SA_L/SA * C(L) + SA_R/SA * C(R)`.
    pub sah_cost: f64,
    pub memory_bytes: usize,
    pub build_seconds: f64,
}

impl KdTree {
    /// Counts the tree's nodes and computes its SAH cost.
    pub fn stats(&self, primitives: usize, degenerate_skipped: usize) -> TreeStats {
        let mut s = TreeStats {
            primitives,
            degenerate_skipped,
            nodes: self.nodes.len(),
            memory_bytes: self.memory_bytes(),
            build_seconds: self.build_seconds,
            ..Default::default()
        };
        s.sah_cost = self.walk(0, self.bounds, 0, &mut s);
        s
    }

    /// The SAH cost of the subtree at `node` with cell `cell`, counting its nodes into `s`.
    fn walk(&self, node: usize, cell: Aabb, depth: u32, s: &mut TreeStats) -> f64 {
        let n = &self.nodes[node];
        let (trav, isect) = (self.params.trav_cost as f64, self.params.isect_cost as f64);
        if n.is_leaf() {
            let count = n.prim_count() as usize;
            s.leaves += 1;
            s.leaves_one_prim += (count == 1) as usize;
            s.empty_leaves += (count == 0) as usize;
            s.prim_refs += count;
            s.max_depth = s.max_depth.max(depth);
            return isect * count as f64;
        }
        s.inner_nodes += 1;
        let (below, above) = cell.split(n.axis(), n.split());
        let cb = self.walk(node + 1, below, depth + 1, s);
        let ca = self.walk(n.above_child() as usize, above, depth + 1, s);
        let (pb, pa) = child_fractions(&cell, &below, &above, n.axis());
        trav + pb * cb + pa * ca
    }
}

/// `SA_child / SA` for both children; for a cell of zero area (a line), the length fractions.
pub fn child_fractions(cell: &Aabb, below: &Aabb, above: &Aabb, axis: usize) -> (f64, f64) {
    let area = cell.area() as f64;
    if area > 0.0 {
        (below.area() as f64 / area, above.area() as f64 / area)
    } else {
        let len = cell.extent()[axis] as f64;
        (below.extent()[axis] as f64 / len, above.extent()[axis] as f64 / len)
    }
}
