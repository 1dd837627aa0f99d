//! The SAH k-d tree: its nodes, parameters and statistics here; the builders in `build/`, building from a
//! sample in `sampled/`, tracing rays in `trace/`.

pub mod build;
pub mod node;
pub mod params;
pub mod sampled;
pub mod stats;
pub mod trace;

// The traversal modules keep their paths of before the folders (`kdtree::query`, `kdtree::traverse`, ...).
pub use trace::{crossings, layout, nearest, packet, query, ropes, traverse, wide};

use std::time::Instant;

pub use build::{BuildStages, NodePlace, Points, Primitives, Spheres, Subtree, Triangles, build_in_cell};
pub use node::KdNode;
pub use params::{BuildParams, BuilderKind, MaxDepth, Preset, SortedAxes, SortedStop};
pub use query::{StartLeaf, TriangleAccel};
pub use sampled::refill::Refilled;
pub use stats::TreeStats;
pub use wide::Traversal;

use crate::geometry::Aabb;

/// A built k-d tree: flat nodes (root at 0, below child next to its parent) and leaf primitive indices.
#[derive(Clone, Debug)]
pub struct KdTree {
    pub(crate) nodes: Vec<KdNode>,
    pub(crate) prim_indices: Vec<u32>,
    /// The root cell.
    pub(crate) bounds: Aabb,
    pub(crate) params: BuildParams,
    /// The depth limit that was applied to this build.
    pub(crate) max_depth_limit: u32,
    /// Wall time of the build, from primitives to finished tree.
    pub(crate) build_seconds: f64,
    /// The builder's phases (binned top, exact bottom).
    pub(crate) build_stages: BuildStages,
}

impl KdTree {
    /// Builds a tree over `prims` with the depth rule evaluated for `prims.len()` primitives.
    pub fn build<P: Primitives>(prims: &P, params: &BuildParams) -> KdTree {
        Self::build_with_depth_n(prims, params, prims.len())
    }

    /// Builds a tree whose depth rule is evaluated for `depth_n` primitives (sampled builds may use the
    /// full count).
    pub fn build_with_depth_n<P: Primitives>(prims: &P, params: &BuildParams, depth_n: usize) -> KdTree {
        Self::build_with_max_depth(prims, params, params.max_depth_for(depth_n))
    }

    /// Builds a tree whose nodes at depth `max_depth` become leaves.
    pub fn build_with_max_depth<P: Primitives>(prims: &P, params: &BuildParams, max_depth: u32) -> KdTree {
        Self::build_in_root(prims, params, max_depth, None)
    }

    /// [`Self::build_with_max_depth`] with root cell `root` for the sorted builder (the thesis builds a
    /// sample's tree in the whole scene's box; see [`build::build_staged_in`]).
    pub fn build_in_root<P: Primitives>(prims: &P, params: &BuildParams, max_depth: u32, root: Option<Aabb>) -> KdTree {
        let t0 = Instant::now();
        let (b, build_stages) = match params.builder {
            BuilderKind::Guided { .. } => {
                let (b, stages, _) = sampled::guided::build(prims, params, max_depth);
                (b, stages)
            }
            _ => build::build_staged_in(prims, params, max_depth, root),
        };
        Self::from_built(b, params, t0.elapsed().as_secs_f64(), build_stages)
    }

    /// A tree from a build's output, with the wall time and stages it took.
    pub(crate) fn from_built(
        b: build::BuiltTree,
        params: &BuildParams,
        build_seconds: f64,
        build_stages: BuildStages,
    ) -> KdTree {
        KdTree {
            nodes: b.nodes,
            prim_indices: b.prim_indices,
            bounds: b.bounds,
            params: *params,
            max_depth_limit: b.max_depth_limit,
            build_seconds,
            build_stages,
        }
    }

    /// A tree from its parts, for builders outside this crate (e.g. a peer's builder emitting our node
    /// format). Checks that the nodes form a depth-first tree whose leaves index `prim_indices`.
    pub fn from_parts(
        nodes: Vec<KdNode>,
        prim_indices: Vec<u32>,
        bounds: Aabb,
        params: BuildParams,
        max_depth_limit: u32,
        build_seconds: f64,
    ) -> crate::Result<KdTree> {
        let bad = |m: String| Err(crate::Error::Input(format!("KdTree::from_parts: {m}")));
        if nodes.is_empty() {
            return bad("no nodes".into());
        }
        for (i, n) in nodes.iter().enumerate() {
            if n.is_leaf() {
                let end = n.prim_offset() as usize + n.prim_count() as usize;
                if end > prim_indices.len() {
                    return bad(format!("leaf {i} indexes past the {} primitive indices", prim_indices.len()));
                }
            } else if n.above_child() as usize <= i + 1 || n.above_child() as usize >= nodes.len() {
                return bad(format!("inner node {i} has above child {} out of order", n.above_child()));
            }
        }
        let build_stages = BuildStages { bottom_seconds: build_seconds, ..BuildStages::default() };
        Ok(KdTree { nodes, prim_indices, bounds, params, max_depth_limit, build_seconds, build_stages })
    }

    /// The flat node array, depth first: the root at 0, an inner node's below child right after it.
    pub fn nodes(&self) -> &[KdNode] {
        &self.nodes
    }

    /// The primitive indices the leaves point into ([`Self::leaf_prims`]).
    pub fn prim_indices(&self) -> &[u32] {
        &self.prim_indices
    }

    /// The root cell (the primitives' bounding box).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Sets the root cell: the sampled pipeline widens a sample's tree to the full set's box before the
    /// refill. A cell smaller than the primitives' box would cut them off: only widen it.
    pub fn set_bounds(&mut self, bounds: Aabb) {
        self.bounds = bounds;
    }

    /// The parameters the tree was built with.
    pub fn params(&self) -> &BuildParams {
        &self.params
    }

    /// The depth limit that was applied to this build.
    pub fn max_depth_limit(&self) -> u32 {
        self.max_depth_limit
    }

    /// Wall time of the build, from primitives to finished tree (for a sampled build: the sample's
    /// build; the pipeline's stages are in [`crate::sample::SampleInfo`]).
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// The builder's phases: binned upper levels and exact subtrees (for a sampled build: the sample's).
    pub fn build_stages(&self) -> BuildStages {
        self.build_stages
    }

    /// Sets the recorded build time (the sampled pipeline records its own stages).
    pub fn set_build_seconds(&mut self, seconds: f64) {
        self.build_seconds = seconds;
    }

    /// Positions of leaf `node`'s primitives in `prim_indices`.
    #[inline(always)]
    pub fn leaf_range(&self, node: &KdNode) -> std::ops::Range<usize> {
        let o = node.prim_offset() as usize;
        o..o + node.prim_count() as usize
    }

    /// The primitives of leaf `node`.
    #[inline(always)]
    pub fn leaf_prims(&self, node: &KdNode) -> &[u32] {
        &self.prim_indices[self.leaf_range(node)]
    }

    /// Every leaf's node index with its cell, in depth-first order.
    pub fn leaf_cells(&self) -> Vec<(usize, Aabb)> {
        let mut out = Vec::new();
        let mut stack = vec![(0usize, self.bounds)];
        while let Some((i, cell)) = stack.pop() {
            let n = self.nodes[i];
            if n.is_leaf() {
                out.push((i, cell));
            } else {
                let (below, above) = cell.split(n.axis(), n.split());
                stack.push((n.above_child() as usize, above));
                stack.push((i + 1, below));
            }
        }
        out
    }

    /// Bytes held by the node and index arrays.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<KdNode>() + self.prim_indices.len() * 4
    }
}
