//! The SAH builders, one file each (`exact`, `pruned`, `binned` with the breadth-first `levels` both use,
//! `sorted`), beside what they share (`prims`, `sah`, `items`, `side`); this file picks one by
//! [`BuilderKind`] and builds a whole tree or the subtree of one node.

pub mod binned;
pub mod exact;
pub mod items;
pub mod levels;
pub mod prims;
pub mod pruned;
pub mod sah;
pub mod side;
pub mod sorted;

use levels::Mode;
pub use prims::{Points, Primitives, Spheres, Triangles};
use sah::{Builder, Output, PRIM_MASK};
pub use sah::{is_bad_refine, split_cost};

use crate::geometry::Aabb;
use crate::kdtree::node::{KdNode, MAX_NODES, mark_empty_children};
use crate::kdtree::params::{BuildParams, BuilderKind};

/// Output of a build: nodes in depth-first order (root first) and the leaves' primitive indices.
pub struct BuiltTree {
    pub nodes: Vec<KdNode>,
    pub prim_indices: Vec<u32>,
    pub bounds: Aabb,
    /// The depth limit that was applied.
    pub max_depth_limit: u32,
}

/// Wall time of a build's phases: the upper levels decided breadth-first with parallel passes (binned,
/// or the pruned builder's nodes above 32K primitives; 0 for the exact builder; for the guided build,
/// the sample and its top), and the subtrees built depth-first below them (for the exact builder: the
/// whole build); for the guided build also the scatter and the check.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BuildStages {
    pub top_seconds: f64,
    pub bottom_seconds: f64,
    /// The guided build's passes routing every primitive through the sample's top (0 for the others).
    pub scatter_seconds: f64,
    /// The guided build's checks of the top's splits against the full counts, with their recounts.
    pub check_seconds: f64,
}

/// Builds an SAH k-d tree over `prims` whose nodes at depth `max_depth` become leaves.
pub fn build<P: Primitives>(prims: &P, params: &BuildParams, max_depth: u32) -> BuiltTree {
    build_staged(prims, params, max_depth).0
}

/// [`build`], also returning the phases' times.
pub fn build_staged<P: Primitives>(prims: &P, params: &BuildParams, max_depth: u32) -> (BuiltTree, BuildStages) {
    build_staged_in(prims, params, max_depth, None)
}

/// [`build_staged`] with the root cell `root` for the sorted builder (the thesis builds every sample's
/// tree in the whole scene's box; it must hold the primitives); the other builders take the primitives'
/// box.
pub fn build_staged_in<P: Primitives>(
    prims: &P,
    params: &BuildParams,
    max_depth: u32,
    root: Option<Aabb>,
) -> (BuiltTree, BuildStages) {
    let n = prims.len();
    assert!(n <= PRIM_MASK as usize, "at most 2^30 primitives are supported");
    let max_depth = max_depth.min(crate::kdtree::params::MAX_SUPPORTED_DEPTH);
    let builder = Builder { prims, params: *params, max_depth };
    let t0 = std::time::Instant::now();
    // `KdTree::build` runs the guided build (`sampled/guided.rs`); here it is its reference builder.
    let (bounds, mut out, stages) = match (Mode::of(params.builder), params.builder) {
        (Some(mode), _) => levels::build(&builder, mode),
        (None, BuilderKind::Exact) => {
            let (bounds, out) = exact::build_root(&builder);
            (bounds, out, BuildStages { bottom_seconds: t0.elapsed().as_secs_f64(), ..BuildStages::default() })
        }
        (None, _) => {
            // The sorted builder (every other works by levels, above, or is exact).
            let own = (0..n as u32).fold(Aabb::EMPTY, |b, i| b.union(prims.bounds(i)));
            let bounds = root.map_or(own, |r| r.union(own));
            let items: Vec<(u32, Aabb)> =
                (0..n as u32).filter_map(|i| prims.clip(i, &bounds).map(|b| (i, b))).collect();
            let out = sorted::build_filled(prims, params, max_depth, bounds, items);
            (bounds, out, BuildStages { bottom_seconds: t0.elapsed().as_secs_f64(), ..BuildStages::default() })
        }
    };
    assert!(out.nodes.len() <= MAX_NODES, "tree exceeds {MAX_NODES} nodes");
    mark_empty_children(&mut out.nodes);
    (BuiltTree { nodes: out.nodes, prim_indices: out.prim_indices, bounds, max_depth_limit: max_depth }, stages)
}

/// A subtree built inside one cell: nodes depth-first from its root, and its leaves' primitives
/// (global indices). Child and primitive offsets are local to the subtree (see [`KdNode::shifted`]).
pub struct Subtree {
    pub nodes: Vec<KdNode>,
    pub prim_indices: Vec<u32>,
}

/// Where a node sits in the tree being built: its depth, the depth limit, and the splits on its path
/// that cost more than a leaf (pbrt's bad refines).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NodePlace {
    pub depth: u32,
    pub max_depth: u32,
    pub bad_refines: u32,
}

/// Builds the subtree that the builder makes for a node at `place` with cell `cell` holding primitives
/// `items`: (global index, bounds clipped to `cell`). This is how a leaf of a sampled tree is refined,
/// exactly as the full builder would continue from it. Empty-child bits are left unset: the caller
/// marks them once the tree is whole.
pub fn build_in_cell<P: Primitives>(
    prims: &P,
    params: &BuildParams,
    cell: Aabb,
    items: &[(u32, Aabb)],
    place: NodePlace,
) -> Subtree {
    let NodePlace { depth, max_depth, bad_refines } = place;
    assert!(items.len() <= PRIM_MASK as usize, "at most 2^30 primitives are supported");
    let builder = Builder { prims, params: *params, max_depth };
    // A node of a guided tree is built by its reference builder.
    let out = match (Mode::of(params.builder), params.builder) {
        (Some(mode), _) => levels::build_in_cell(&builder, mode, cell, items, depth, bad_refines),
        (None, BuilderKind::Exact) => {
            let mut out = Output::default();
            builder.build_node(exact::Work::new(cell, items, depth, bad_refines), &mut out);
            out
        }
        (None, _) => {
            // The sorted builder. The depth left below this node; it has no bad refines.
            let left = max_depth.saturating_sub(depth);
            sorted::build_filled(prims, params, left, cell, items.to_vec())
        }
    };
    Subtree { nodes: out.nodes, prim_indices: out.prim_indices }
}
