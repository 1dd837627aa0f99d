//! Refilling a built tree's leaves with a different primitive set (the sampled-construction step):
//! each primitive descends by the builder's own side rule, so refilling with the primitives the tree
//! was built on reproduces its leaves exactly. `refill` partitions index lists top-down in parallel;
//! `refill_by_descent` walks one primitive at a time, the simple reference the tests compare it with.

use rayon::prelude::*;

use super::check::{binned_best_cost, trusted};
use crate::geometry::Aabb;
use crate::kdtree::build::prims::Primitives;
use crate::kdtree::build::sah::{is_bad_refine, split_cost};
use crate::kdtree::build::side::{Side, clip_or_box, side, split_items};
use crate::kdtree::node::mark_empty_children;
use crate::kdtree::{BuildParams, KdNode, KdTree};

/// Nodes with more primitives than this have their children refilled as parallel tasks.
const PARALLEL_REFILL: usize = 16 * 1024;

impl KdTree {
    /// Empties the leaves and fills them with `prims`: a primitive enters every leaf its (clipped) box
    /// reaches, with the builder's rule for boxes touching a plane (end at the plane: below; start at
    /// it: above; lying in it: the side the builder chose for that plane). The root cell first grows to
    /// hold every primitive (a sample's box may be smaller than the full set's); the splits stay.
    ///
    /// Returns how many primitives reached each node (indexed like `nodes`), which refining needs.
    pub fn refill<P: Primitives>(&mut self, prims: &P) -> Vec<u32> {
        self.refill_with(prims, false, false, None).counts
    }

    /// [`Self::refill`], moving every split that cut off an empty child to the full set's extreme in
    /// that node, so the child is empty again. A sample cannot see where the full set ends: the plane
    /// it put just past its own primitives leaves the full set's outliers in the "empty" child, a large
    /// cell with a few primitives. The full builder cuts at the true extreme; so does this.
    ///
    /// Also returns each reference's box (clipped as the builder clips: at the last split that
    /// straddled it), which [`Self::refine`] builds from.
    pub fn refill_tightening<P: Primitives>(&mut self, prims: &P) -> Refilled {
        self.refill_with(prims, true, true, None)
    }

    /// [`Self::refill_tightening`] for [`Self::refine`] with the full set's depth limit `max_depth`:
    /// also checks each split of the tree (at nodes of [`TRUST_MIN_PRIMS`](super::check::TRUST_MIN_PRIMS)
    /// or more primitives) against the full set's own ([`trusted`]). A node whose
    /// split fails, and which the builder would still split, becomes a leaf holding all its primitives
    /// (its sampled subtree is dropped), so refining builds it from them as the full builder would.
    /// The thesis's sorted builder has no such check (its splits are not pbrt's SAH sweep's): nothing is
    /// cut.
    pub fn refill_for_refine<P: Primitives>(&mut self, prims: &P, max_depth: u32) -> Refilled {
        let check = (!self.params.builder.is_sorted()).then_some(Check { params: self.params, max_depth });
        self.refill_with(prims, true, true, check)
    }

    fn refill_with<P: Primitives>(
        &mut self,
        prims: &P,
        tighten: bool,
        keep_boxes: bool,
        check: Option<Check>,
    ) -> Refilled {
        self.grow_bounds(prims);
        let root = self.bounds;
        let items: Vec<(u32, Aabb)> = (0..prims.len() as u32)
            .into_par_iter()
            .with_min_len(4096)
            .filter_map(|p| prims.clip(p, &root).map(|b| (p, b)))
            .collect();
        let mut out = Filled { keep_boxes, check, ..Filled::default() };
        fill(&self.nodes, prims, tighten, (0, root, Path::default()), items, &mut out);
        for &(node, moved) in &out.moved {
            self.nodes[node as usize] = moved;
        }
        let mut offset = 0u32;
        for &(node, count) in &out.leaves {
            self.nodes[node as usize] = KdNode::leaf(count, offset);
            offset += count;
        }
        self.prim_indices = out.prims;
        let mut counts = vec![0u32; self.nodes.len()];
        for &(node, count) in &out.inner {
            counts[node as usize] = count;
        }
        for &(node, count) in &out.leaves {
            counts[node as usize] = count;
        }
        if out.cut {
            let kept = self.drop_unreachable();
            counts = kept.iter().map(|&old| counts[old as usize]).collect();
        }
        mark_empty_children(&mut self.nodes);
        Refilled { counts, boxes: out.boxes }
    }

    /// Drops the nodes no longer reachable from the root (below inner nodes the refill made leaves),
    /// keeping depth-first order; returns the old index of every node kept, in the new order.
    fn drop_unreachable(&mut self) -> Vec<u32> {
        fn keep(old: &[KdNode], i: usize, nodes: &mut Vec<KdNode>, kept: &mut Vec<u32>) {
            let n = old[i];
            let here = nodes.len();
            nodes.push(n);
            kept.push(i as u32);
            if !n.is_leaf() {
                keep(old, i + 1, nodes, kept);
                let above = nodes.len() as u32;
                keep(old, n.above_child() as usize, nodes, kept);
                nodes[here] = KdNode::inner(n.axis(), n.split(), above, n.planar_below());
            }
        }
        let (mut nodes, mut kept) = (Vec::with_capacity(self.nodes.len()), Vec::with_capacity(self.nodes.len()));
        keep(&self.nodes, 0, &mut nodes, &mut kept);
        self.nodes = nodes;
        kept
    }

    /// Grows the root cell to hold every primitive of `prims`.
    fn grow_bounds<P: Primitives>(&mut self, prims: &P) {
        let b = (0..prims.len() as u32)
            .into_par_iter()
            .fold(|| Aabb::EMPTY, |b, i| b.union(prims.bounds(i)))
            .reduce(|| Aabb::EMPTY, Aabb::union);
        self.bounds = self.bounds.union(b);
    }

    /// Same result as [`Self::refill`], one primitive descending at a time: simpler and slower, kept as
    /// the reference that `refill` is tested against.
    pub fn refill_by_descent<P: Primitives>(&mut self, prims: &P) {
        self.grow_bounds(prims);
        let n = prims.len() as u32;
        // Leaf ordinal of every leaf node, in node order.
        let mut leaf_of = vec![u32::MAX; self.nodes.len()];
        let mut leaves = 0u32;
        for (i, node) in self.nodes.iter().enumerate() {
            if node.is_leaf() {
                leaf_of[i] = leaves;
                leaves += 1;
            }
        }
        // (leaf ordinal, primitive) pairs, gathered in parallel chunks, then grouped by leaf.
        let mut pairs: Vec<(u32, u32)> = (0..n)
            .into_par_iter()
            .fold(Vec::new, |mut acc, p| {
                self.descend(prims, p, &leaf_of, &mut acc);
                acc
            })
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            });
        pairs.par_sort_unstable();
        let mut counts = vec![0u32; leaves as usize];
        for &(l, _) in &pairs {
            counts[l as usize] += 1;
        }
        let mut offsets = Vec::with_capacity(leaves as usize);
        let mut acc = 0u32;
        for &c in &counts {
            offsets.push(acc);
            acc += c;
        }
        self.prim_indices = pairs.into_iter().map(|(_, p)| p).collect();
        for (i, node) in self.nodes.iter_mut().enumerate() {
            if node.is_leaf() {
                let l = leaf_of[i] as usize;
                *node = KdNode::leaf(counts[l], offsets[l]);
            }
        }
        mark_empty_children(&mut self.nodes);
    }

    /// Pushes (leaf, prim) for every leaf primitive `p` descends to.
    fn descend<P: Primitives>(&self, prims: &P, p: u32, leaf_of: &[u32], out: &mut Vec<(u32, u32)>) {
        let root = self.bounds;
        let Some(b) = prims.clip(p, &root) else { return };
        let mut stack: Vec<(usize, Aabb, Aabb)> = vec![(0, root, b)];
        while let Some((i, cell, b)) = stack.pop() {
            let node = &self.nodes[i];
            if node.is_leaf() {
                out.push((leaf_of[i], p));
                continue;
            }
            let (axis, s) = (node.axis(), node.split());
            let (below, above) = (i + 1, node.above_child() as usize);
            let (bc, ac) = cell.split(axis, s);
            match side(node.planar_below(), axis, s, &b) {
                Side::Below => stack.push((below, bc, b)),
                Side::Above => stack.push((above, ac, b)),
                Side::Both => {
                    stack.push((above, ac, clip_or_box(prims, p, &ac)));
                    stack.push((below, bc, clip_or_box(prims, p, &bc)));
                }
            }
        }
    }
}

/// What a refill found: primitives per node (indexed like `nodes`) and, when asked for, each leaf
/// reference's box (parallel to `prim_indices`).
#[derive(Clone, Debug, Default)]
pub struct Refilled {
    pub counts: Vec<u32>,
    pub boxes: Vec<Aabb>,
}

/// The checking of the sampled splits in [`KdTree::refill_for_refine`]: the full set's parameters and
/// depth limit.
#[derive(Clone, Copy, Debug)]
struct Check {
    params: BuildParams,
    max_depth: u32,
}

/// A node's depth and the bad refines on its path (with the full counts), for the check.
#[derive(Clone, Copy, Debug, Default)]
struct Path {
    depth: u32,
    bad_refines: u32,
}

/// Leaves in node order (node index, count) and their primitives, concatenated.
#[derive(Default)]
struct Filled {
    keep_boxes: bool,
    check: Option<Check>,
    /// Whether an inner node became a leaf (its split failed the check).
    cut: bool,
    boxes: Vec<Aabb>,
    leaves: Vec<(u32, u32)>,
    prims: Vec<u32>,
    /// Inner nodes (node index, primitives that reached it).
    inner: Vec<(u32, u32)>,
    /// Inner nodes whose plane moved (node index, the node with its new plane).
    moved: Vec<(u32, KdNode)>,
}

/// Distributes `items` (primitive, box clipped to `cell`) over the subtree at `node`, appending to `out`.
/// With `tighten`, splits that cut off an empty leaf move to the items' extreme (see `refill_tightening`).
fn fill<P: Primitives>(
    nodes: &[KdNode],
    prims: &P,
    tighten: bool,
    (node, cell, path): (usize, Aabb, Path),
    items: Vec<(u32, Aabb)>,
    out: &mut Filled,
) {
    let mut n = nodes[node];
    if n.is_leaf() {
        out.leaves.push((node as u32, items.len() as u32));
        out.prims.extend(items.iter().map(|&(p, _)| p));
        if out.keep_boxes {
            out.boxes.extend(items.iter().map(|&(_, b)| b));
        }
        return;
    }
    out.inner.push((node as u32, items.len() as u32));
    if tighten
        && n.below_empty() != n.above_empty()
        && let Some(m) = tightened(&n, &cell, &items)
    {
        n = m;
        out.moved.push((node as u32, m));
    }
    let n = &n;
    let (axis, s) = (n.axis(), n.split());
    let count = items.len();
    // Only nodes the check applies to (at least TRUST_MIN_PRIMS, for `binned_best_cost`) count their sides before
    // the partition; the others take the counts from it.
    let check = out.check.map(|c| (c, binned_best_cost(&c.params, &cell, &items)));
    if let Some((Check { params, max_depth }, best @ Some(_))) = check {
        let (mut nl, mut nr) = (0, 0);
        for (_, b) in &items {
            match side(n.planar_below(), axis, s, b) {
                Side::Below => nl += 1,
                Side::Above => nr += 1,
                Side::Both => (nl, nr) = (nl + 1, nr + 1),
            }
        }
        let cost = split_cost(&params, &cell, axis, s, nl, nr);
        if !trusted(cost, best) && KdTree::would_split(&params, count, path.depth, max_depth, path.bad_refines) {
            // Not the full set's split: a leaf of all the node's primitives, for refining to build on.
            out.cut = true;
            out.leaves.push((node as u32, count as u32));
            out.prims.extend(items.iter().map(|&(p, _)| p));
            out.boxes.extend(items.iter().map(|&(_, b)| b));
            return;
        }
    }
    let (bc, ac) = cell.split(axis, s);
    let (below, above) = split_items(prims, n, &cell, items);
    let mut child_path = Path { depth: path.depth + 1, bad_refines: path.bad_refines };
    if let Some((Check { params, .. }, _)) = check {
        let cost = split_cost(&params, &cell, axis, s, below.len(), above.len());
        child_path.bad_refines += is_bad_refine(&params, cost, count) as u32;
    }
    let (bi, ai) = (node + 1, n.above_child() as usize);
    if below.len() + above.len() >= PARALLEL_REFILL {
        let mut right = Filled { keep_boxes: out.keep_boxes, check: out.check, ..Filled::default() };
        rayon::join(
            || fill(nodes, prims, tighten, (bi, bc, child_path), below, out),
            || fill(nodes, prims, tighten, (ai, ac, child_path), above, &mut right),
        );
        out.leaves.append(&mut right.leaves);
        out.prims.append(&mut right.prims);
        out.inner.append(&mut right.inner);
        out.moved.append(&mut right.moved);
        out.boxes.append(&mut right.boxes);
        out.cut |= right.cut;
    } else {
        fill(nodes, prims, tighten, (bi, bc, child_path), below, out);
        fill(nodes, prims, tighten, (ai, ac, child_path), above, out);
    }
}

/// The node `n` (one child an empty leaf) with its plane moved to the items' extreme on the empty
/// side, so that every item goes to the other child; `None` when that extreme is not strictly inside
/// `cell` (the items reach the far face: no empty cut is possible) or there are no items.
fn tightened(n: &KdNode, cell: &Aabb, items: &[(u32, Aabb)]) -> Option<KdNode> {
    let axis = n.axis();
    let (lo, hi) = (cell.lo[axis], cell.hi[axis]);
    if items.is_empty() {
        return None;
    }
    let (pos, planar_below) = if n.above_empty() {
        // Everything ends at or below the plane; primitives lying in it go below.
        (items.iter().map(|(_, b)| b.hi[axis]).fold(f32::NEG_INFINITY, f32::max), true)
    } else {
        (items.iter().map(|(_, b)| b.lo[axis]).fold(f32::INFINITY, f32::min), false)
    };
    (pos > lo && pos < hi && pos != n.split()).then(|| KdNode::inner(axis, pos, n.above_child(), planar_below))
}
