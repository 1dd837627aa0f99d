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
    /// The same SAH under other renderers' cost models and ours (see [`COST_MODELS`]).
    #[serde(default)]
    pub sah_costs: SahCosts,
    pub memory_bytes: usize,
    pub build_seconds: f64,
}

/// A (traversal, intersection) cost pair under which a tree's SAH is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CostModel {
    /// The key in [`SahCosts`] and `build --json`'s `sah_costs`.
    pub name: &'static str,
    pub trav: f64,
    pub isect: f64,
}

/// pbrt-v3's KdTreeAccel defaults (`intersectcost` 80, `traversalcost` 1; accelerators/kdtreeaccel.cpp).
pub const PBRT_V3: CostModel = CostModel { name: "pbrt_v3", trav: 1.0, isect: 80.0 };
/// pbrt-v4's KdTreeAggregate defaults (`intersectcost` 5, `traversalcost` 1; src/pbrt/cpu/aggregates.cpp,
/// `KdTreeAggregate::Create`).
pub const PBRT_V4: CostModel = CostModel { name: "pbrt_v4", trav: 1.0, isect: 5.0 };
/// Mitsuba 0.6's k-d tree defaults (`m_traversalCost = 15`, `m_intersectionCost = 20` in the
/// `GenericKDTree` constructor, include/mitsuba/render/gkdtree.h).
pub const MITSUBA: CostModel = CostModel { name: "mitsuba", trav: 15.0, isect: 20.0 };
/// Our kernel, measured: nanoseconds per node visit and per triangle test from the no-intercept fit of
/// `kdsample calibrate` (the application crate's `calibrate` module), so this SAH reads as predicted nanoseconds per ray
/// through the root box. Run of 2026-12-14 on this project's 2-vCPU Xeon (4-wide leaf test), thread CPU
/// time, 66 samples, R^2 = 0.938 (with an intercept: c = -8.8 ns per ray, R^2 unchanged):
/// `kdsample calibrate builtin:mountain:8 ../shared/scenes/dragon_vrip_res4.ply.gz
/// ../shared/scenes/stk_ravenbridge_mansion.ply.gz --view 256`.
pub const CALIBRATED: CostModel =
    CostModel { name: "calibrated", trav: CALIBRATED_NS_PER_NODE, isect: CALIBRATED_NS_PER_TEST };
/// Nanoseconds per node visit measured by `kdsample calibrate` (see [`CALIBRATED`]).
pub const CALIBRATED_NS_PER_NODE: f64 = 10.66;
/// Nanoseconds per triangle test measured by `kdsample calibrate` (see [`CALIBRATED`]): trav:isect 1:0.22.
pub const CALIBRATED_NS_PER_TEST: f64 = 2.33;

/// The named cost models of [`SahCosts`], in its field order.
pub const COST_MODELS: [CostModel; 4] = [PBRT_V3, PBRT_V4, MITSUBA, CALIBRATED];

/// A tree's SAH cost under each of [`COST_MODELS`]. Field names are a stable interface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SahCosts {
    pub pbrt_v3: f64,
    pub pbrt_v4: f64,
    pub mitsuba: f64,
    pub calibrated: f64,
}

impl SahCosts {
    /// The cost under the model named `name` (a [`CostModel::name`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        match name {
            "pbrt_v3" => Some(self.pbrt_v3),
            "pbrt_v4" => Some(self.pbrt_v4),
            "mitsuba" => Some(self.mitsuba),
            "calibrated" => Some(self.calibrated),
            _ => None,
        }
    }
}

impl KdTree {
    /// Counts the tree's nodes and computes its SAH cost, under its own costs and every named model.
    pub fn stats(&self, primitives: usize, degenerate_skipped: usize) -> TreeStats {
        let mut s = TreeStats {
            primitives,
            degenerate_skipped,
            nodes: self.nodes.len(),
            memory_bytes: self.memory_bytes(),
            build_seconds: self.build_seconds,
            ..Default::default()
        };
        let [own, nodes, tests] = self.walk(0, self.bounds, 0, &mut s);
        let sah = |trav: f64, isect: f64| trav * nodes + isect * tests;
        s.sah_cost = own;
        s.sah_costs = SahCosts {
            pbrt_v3: sah(PBRT_V3.trav, PBRT_V3.isect),
            pbrt_v4: sah(PBRT_V4.trav, PBRT_V4.isect),
            mitsuba: sah(MITSUBA.trav, MITSUBA.isect),
            calibrated: sah(CALIBRATED.trav, CALIBRATED.isect),
        };
        s
    }

    /// The bottom-up SAH cost of the tree under traversal cost `trav` and intersection cost `isect`
    /// (what `sah_cost` is under the tree's own costs), for correlating cost models with measured time.
    pub fn sah_cost_under(&self, trav: f64, isect: f64) -> f64 {
        let [_, nodes, tests] = self.walk(0, self.bounds, 0, &mut TreeStats::default());
        trav * nodes + isect * tests
    }

    /// For the subtree at `node` with cell `cell`, counting its nodes into `s`: the SAH cost under the
    /// tree's own costs, and the SAH's two parts, expected inner nodes traversed and expected primitives
    /// tested per ray through the cell. The SAH is linear in the costs, so `trav * nodes + isect * tests`
    /// is the bottom-up cost under any model (the first entry is kept as its own sum, bit for bit as before).
    fn walk(&self, node: usize, cell: Aabb, depth: u32, s: &mut TreeStats) -> [f64; 3] {
        let n = &self.nodes[node];
        let (trav, isect) = (self.params.trav_cost as f64, self.params.isect_cost as f64);
        if n.is_leaf() {
            let count = n.prim_count() as usize;
            s.leaves += 1;
            s.leaves_one_prim += (count == 1) as usize;
            s.empty_leaves += (count == 0) as usize;
            s.prim_refs += count;
            s.max_depth = s.max_depth.max(depth);
            return [isect * count as f64, 0.0, count as f64];
        }
        s.inner_nodes += 1;
        let (below, above) = cell.split(n.axis(), n.split());
        let [cb, nb, tb] = self.walk(node + 1, below, depth + 1, s);
        let [ca, na, ta] = self.walk(n.above_child() as usize, above, depth + 1, s);
        let (pb, pa) = child_fractions(&cell, &below, &above, n.axis());
        [trav + pb * cb + pa * ca, 1.0 + pb * nb + pa * na, pb * tb + pa * ta]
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
