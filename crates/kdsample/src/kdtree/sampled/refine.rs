//! Refining a refilled tree: every leaf that the stopping rules, applied to its full primitive count and
//! the full set's depth budget, would still split is handed to the builder, inside its cell, with the
//! depth left; the subtrees are built in parallel (largest first) and spliced in depth-first, so the
//! result is one flat tree like any other.

use rayon::prelude::*;

use super::refill::Refilled;
use crate::geometry::Aabb;
use crate::kdtree::build::prims::Primitives;
use crate::kdtree::build::sah::{is_bad_refine, split_cost};
use crate::kdtree::build::{NodePlace, Subtree, build_in_cell};
use crate::kdtree::node::{MAX_NODES, mark_empty_children};
use crate::kdtree::{BuildParams, KdNode, KdTree};

/// A node that [`KdTree::refine`] builds on: a leaf, or (`whole`) an inner node whose sampled subtree
/// is replaced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefinePlace {
    pub place: LeafCell,
    pub whole: bool,
}

/// A leaf of a tree with its cell and its place: depth (the root is at depth 0) and bad refines on its
/// path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeafCell {
    pub node: usize,
    pub cell: Aabb,
    pub depth: u32,
    pub bad_refines: u32,
}

impl KdTree {
    /// What [`Self::refine`] builds on, in depth-first order: every leaf that [`Self::would_split`], and
    /// every inner node whose split the builder would refuse with the full counts (it takes the path's
    /// bad refines to `max_bad_refines`) while it would still split the node. Below such a node the
    /// sample's splits cannot be trusted: with one bad refine allowed (the `fast` preset) its leaves
    /// would otherwise stay as filled, some with a large share of the scene (`builtin:city:60` at 10%,
    /// seed 3: SAH 39x the full build's). Such a node is built whole, from its primitives clipped to
    /// its cell (`whole` true). A tree the builder made itself has no such node, so cutting a full build
    /// and refining it still gives the full build.
    pub fn refine_places(&self, params: &BuildParams, counts: &[u32], max_depth: u32) -> Vec<RefinePlace> {
        let mut out = Vec::new();
        // The sorted builder (the thesis's) counts no bad refines: it stops by leaf size and depth.
        let sorted = params.builder.is_sorted();
        let mut stack = vec![(0usize, self.bounds, 0u32, 0u32)];
        while let Some((i, cell, depth, bad)) = stack.pop() {
            let n = self.nodes[i];
            let count = counts[i] as usize;
            let place = LeafCell { node: i, cell, depth, bad_refines: bad };
            if n.is_leaf() {
                if Self::would_split(params, count, depth, max_depth, bad) {
                    out.push(RefinePlace { place, whole: false });
                }
                continue;
            }
            let (below, above) = cell.split(n.axis(), n.split());
            let (bi, ai) = (i + 1, n.above_child() as usize);
            let cost = split_cost(params, &cell, n.axis(), n.split(), counts[bi] as usize, counts[ai] as usize);
            let after = bad + (!sorted && is_bad_refine(params, cost, count)) as u32;
            if after >= params.max_bad_refines && Self::would_split(params, count, depth, max_depth, bad) {
                out.push(RefinePlace { place, whole: true });
                continue;
            }
            stack.push((ai, above, depth + 1, after));
            stack.push((bi, below, depth + 1, after));
        }
        out
    }

    /// The distinct primitives of the leaves below `node`, each clipped to `cell` (ascending by index).
    pub fn subtree_items<P: Primitives>(&self, prims: &P, node: usize, cell: &Aabb) -> Vec<(u32, Aabb)> {
        let mut ids = Vec::new();
        let mut stack = vec![node];
        while let Some(i) = stack.pop() {
            let n = self.nodes[i];
            if n.is_leaf() {
                ids.extend_from_slice(self.leaf_prims(&n));
            } else {
                stack.push(n.above_child() as usize);
                stack.push(i + 1);
            }
        }
        // A node rebuilt whole may hold most of the scene: sort and clip in parallel.
        ids.par_sort_unstable();
        ids.dedup();
        ids.into_par_iter()
            .with_min_len(4096)
            .map(|g| (g, prims.clip(g, cell).unwrap_or_else(|| prims.bounds(g).intersect(*cell))))
            .collect()
    }

    /// Whether the builder, with `params` and depth limit `max_depth`, would try to split a node of
    /// `count` primitives at `depth` after `bad_refines` bad refines (rather than stop at once).
    pub fn would_split(params: &BuildParams, count: usize, depth: u32, max_depth: u32, bad_refines: u32) -> bool {
        count > params.leaf_size as usize && depth < max_depth && bad_refines < params.max_bad_refines
    }

    /// Builds on every leaf that [`Self::would_split`] with `params` and the depth limit `max_depth`,
    /// from the leaf's primitives (of `prims`, the set the tree was refilled with) and their boxes as the
    /// refill left them (`filled`, from [`Self::refill_tightening`]), so that the builder continues
    /// exactly as it would have from that node. Sets `params` and `max_depth_limit` to the ones
    /// applied; returns the number of leaves built on.
    pub fn refine<P: Primitives>(
        &mut self,
        prims: &P,
        params: &BuildParams,
        max_depth: u32,
        filled: &Refilled,
    ) -> usize {
        assert_eq!(filled.boxes.len(), self.prim_indices.len(), "refine needs the refill's boxes");
        let mut todo = self.refine_places(params, &filled.counts, max_depth);
        // Largest first, one task each, so the big leaves start early and the small ones fill the gaps.
        todo.sort_by_key(|r| std::cmp::Reverse(filled.counts[r.place.node]));
        let built: Vec<(usize, Subtree)> = todo
            .par_iter()
            .with_max_len(1)
            .map(|r| {
                let l = &r.place;
                let items = if r.whole {
                    self.subtree_items(prims, l.node, &l.cell)
                } else {
                    self.leaf_items(&filled.boxes, l)
                };
                let place = NodePlace { depth: l.depth, max_depth, bad_refines: l.bad_refines };
                (l.node, build_in_cell(prims, params, l.cell, &items, place))
            })
            .collect();
        let refined = built.len();
        let mut subtrees: Vec<Option<Subtree>> = (0..self.nodes.len()).map(|_| None).collect();
        for (node, sub) in built {
            subtrees[node] = Some(sub);
        }
        let mut nodes = Vec::with_capacity(self.nodes.len());
        let mut prim_indices = Vec::with_capacity(self.prim_indices.len());
        self.splice(0, &mut subtrees, &mut nodes, &mut prim_indices);
        assert!(nodes.len() <= MAX_NODES, "tree exceeds {MAX_NODES} nodes");
        mark_empty_children(&mut nodes);
        self.nodes = nodes;
        self.prim_indices = prim_indices;
        self.params = *params;
        self.max_depth_limit = max_depth;
        refined
    }

    /// A leaf's primitives with their boxes.
    pub fn leaf_items(&self, boxes: &[Aabb], l: &LeafCell) -> Vec<(u32, Aabb)> {
        let range = self.leaf_range(&self.nodes[l.node]);
        self.prim_indices[range.clone()].iter().copied().zip(boxes[range].iter().copied()).collect()
    }

    /// Appends the subtree at `node` to `nodes` depth-first, with refined places replaced by their subtrees.
    fn splice(&self, node: usize, subtrees: &mut [Option<Subtree>], nodes: &mut Vec<KdNode>, prims: &mut Vec<u32>) {
        let n = self.nodes[node];
        if let Some(sub) = subtrees[node].take() {
            let (node_base, prim_base) = (nodes.len() as u32, prims.len() as u32);
            nodes.extend(sub.nodes.into_iter().map(|s| s.shifted(node_base, prim_base)));
            prims.extend(sub.prim_indices);
            return;
        }
        if n.is_leaf() {
            nodes.push(KdNode::leaf(n.prim_count(), prims.len() as u32));
            prims.extend_from_slice(self.leaf_prims(&n));
            return;
        }
        let here = nodes.len();
        nodes.push(n);
        self.splice(node + 1, subtrees, nodes, prims);
        let above = nodes.len() as u32;
        self.splice(n.above_child() as usize, subtrees, nodes, prims);
        nodes[here] = KdNode::inner(n.axis(), n.split(), above, n.planar_below());
    }
}
