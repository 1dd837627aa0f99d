//! The binned builder's upper levels: min-max binning (Wald 2007; Mitsuba's k-d builder above 65,536
//! primitives), breadth-first and parallel over primitives, then the exact sweep of `build.rs` below a
//! threshold.
//!
//! A node above the threshold counts, per axis, each primitive's clipped box minimum in one bin array
//! and its maximum in another (one pass over the primitives for all three axes, in parallel chunks,
//! merged); one sweep per axis then prices the bins' inner boundaries with the builder's SAH. The chosen
//! plane splits the primitives by the exact builder's side rule, and the straddlers are clipped to each
//! child ("perfect splits"). A level's nodes are processed together, so both threads are busy from the
//! root; the nodes that fall to the threshold or below become tasks of the exact builder, largest first,
//! and the finished subtrees are spliced into one depth-first node array.

use glam::Vec3;
use rayon::prelude::*;

use super::build::{BuildStages, Builder, Output, Primitives, Split, is_bad_refine, split_cost};
use super::items::{CHUNK, Item, Node, partition};
use super::node::KdNode;
use super::pruned;
use crate::geometry::Aabb;

/// What a node of the upper levels became; indices point into the same list (inner nodes) or into
/// the list of exact subtrees.
enum Slot {
    Inner {
        split: Split,
        below: usize,
        above: usize,
    },
    Leaf(Vec<u32>),
    Exact(usize),
    /// Not decided yet (only while its level is processed).
    Pending,
}

/// Nodes of the pruned builder with at most this many items are built depth-first as one task.
const PRUNED_TASK: usize = 32 * 1024;

/// How the levels from the root are split.
#[derive(Clone, Copy, Debug)]
pub(super) enum Mode {
    /// Min-max binning above `threshold` items, the exact split below.
    Binned { bins: usize, threshold: usize },
    /// The exact split everywhere, found by the pruned sweep with at most `bins` bins.
    Pruned { bins: usize },
}

/// Builds the whole tree from the root.
pub(super) fn build<P: Primitives>(b: &Builder<'_, P>, mode: Mode) -> (Aabb, Output, BuildStages) {
    let t0 = std::time::Instant::now();
    let n = b.prims.len();
    let items: Vec<Item> = (0..n as u32)
        .into_par_iter()
        .with_min_len(CHUNK)
        .map(|i| {
            let bb = b.prims.bounds(i);
            Item { lo: bb.lo, hi: bb.hi, prim: i }
        })
        .collect();
    let bounds = items
        .par_chunks(CHUNK)
        .map(|c| c.iter().fold(Aabb::EMPTY, |a, it| a.union(it.bounds())))
        .reduce(|| Aabb::EMPTY, Aabb::union);
    let root = Node { cell: bounds, items, extent: bounds, depth: 0, bad_refines: 0 };
    let (out, stages) = run(b, mode, root, t0);
    (bounds, out, stages)
}

/// Builds the subtree of a node at `depth` in `cell` holding `items` (global index, clipped bounds).
pub(super) fn build_in_cell<P: Primitives>(
    b: &Builder<'_, P>,
    mode: Mode,
    cell: Aabb,
    items: &[(u32, Aabb)],
    depth: u32,
    bad_refines: u32,
) -> Output {
    let t0 = std::time::Instant::now();
    let extent = items.iter().fold(Aabb::EMPTY, |a, &(_, bb)| a.union(bb));
    let items = items.iter().map(|&(prim, bb)| Item { lo: bb.lo, hi: bb.hi, prim }).collect();
    run(b, mode, Node { cell, items, extent, depth, bad_refines }, t0).0
}

fn run<P: Primitives>(b: &Builder<'_, P>, mode: Mode, root: Node, t0: std::time::Instant) -> (Output, BuildStages) {
    let mut slots: Vec<Slot> = vec![Slot::Pending];
    let mut exact: Vec<Node> = Vec::new();
    let mut level: Vec<(usize, Node)> = vec![(0, root)];
    while !level.is_empty() {
        let decided: Vec<(usize, Decision)> =
            level.into_par_iter().map(|(slot, node)| (slot, decide(b, mode, node))).collect();
        let mut next = Vec::new();
        for (slot, d) in decided {
            slots[slot] = match d {
                Decision::Leaf(prims) => Slot::Leaf(prims),
                Decision::Exact(node) => {
                    exact.push(node);
                    Slot::Exact(exact.len() - 1)
                }
                Decision::Split(split, below, above) => {
                    let (bi, ai) = (slots.len(), slots.len() + 1);
                    slots.push(Slot::Pending);
                    slots.push(Slot::Pending);
                    next.push((bi, below));
                    next.push((ai, above));
                    Slot::Inner { split, below: bi, above: ai }
                }
            };
        }
        level = next;
    }
    let top_seconds = t0.elapsed().as_secs_f64();
    // The exact subtrees, largest first so that the last task to start is a small one.
    let mut jobs: Vec<(usize, Node)> = exact.into_iter().enumerate().collect();
    jobs.sort_by_key(|(_, node)| std::cmp::Reverse(node.items.len()));
    let max_bins = match mode {
        Mode::Binned { bins, .. } | Mode::Pruned { bins } => bins,
    };
    let mut built: Vec<(usize, Output)> = jobs
        .into_par_iter()
        .with_max_len(1)
        .map(|(i, node)| {
            let mut o = Output::default();
            let mut scratch = pruned::Scratch::default();
            pruned::build_depth_first(b, max_bins, node, &mut scratch, &mut o);
            (i, o)
        })
        .collect();
    built.sort_by_key(|&(i, _)| i);
    let mut subtrees: Vec<Option<Output>> = built.into_iter().map(|(_, o)| Some(o)).collect();
    let mut out = Output::default();
    emit(&slots, 0, &mut subtrees, &mut out);
    let bottom_seconds = t0.elapsed().as_secs_f64() - top_seconds;
    (out, BuildStages { top_seconds, bottom_seconds })
}

/// Appends slot `i`'s subtree depth-first.
fn emit(slots: &[Slot], i: usize, subtrees: &mut [Option<Output>], out: &mut Output) {
    match &slots[i] {
        Slot::Inner { split, below, above } => {
            let here = out.nodes.len();
            out.nodes.push(KdNode::leaf(0, 0));
            emit(slots, *below, subtrees, out);
            let above_index = out.nodes.len() as u32;
            emit(slots, *above, subtrees, out);
            out.nodes[here] = KdNode::inner(split.axis, split.pos, above_index, split.planar_below);
        }
        Slot::Leaf(prims) => {
            out.nodes.push(KdNode::leaf(prims.len() as u32, out.prim_indices.len() as u32));
            out.prim_indices.extend_from_slice(prims);
        }
        Slot::Exact(j) => out.append(subtrees[*j].take().expect("each subtree once")),
        Slot::Pending => unreachable!("every slot is decided before the tree is emitted"),
    }
}

enum Decision {
    Leaf(Vec<u32>),
    Exact(Node),
    Split(Split, Node, Node),
}

/// Decides one node of the upper levels. Binned: small nodes and nodes whose binned split the
/// stopping rules refuse go to the exact builder (which may still find a split the bins missed), nodes
/// at the depth limit become leaves, the rest are split. Pruned: the exact builder's own rules (its
/// split search and stopping rules), with nodes of up to [`PRUNED_TASK`] items left to depth-first tasks.
fn decide<P: Primitives>(b: &Builder<'_, P>, mode: Mode, node: Node) -> Decision {
    let n = node.items.len();
    match mode {
        Mode::Binned { bins, threshold } => {
            if n <= threshold || n as u32 <= b.params.leaf_size {
                return Decision::Exact(node);
            }
            if node.depth >= b.max_depth {
                return Decision::Leaf(node.items.iter().map(|it| it.prim).collect());
            }
            let Some(split) = find_split(b, bins, &node) else { return Decision::Exact(node) };
            let mut bad_refines = node.bad_refines;
            if is_bad_refine(&b.params, split.cost, n) {
                bad_refines += 1;
            }
            if bad_refines >= b.params.max_bad_refines {
                return Decision::Exact(node);
            }
            let (below, above) = partition(b, node, split, bad_refines);
            Decision::Split(split, below, above)
        }
        Mode::Pruned { bins } => {
            if n <= PRUNED_TASK {
                return Decision::Exact(node);
            }
            let mut scratch = pruned::Scratch::default();
            match pruned::choose_split(b, bins, &node, &mut scratch) {
                None => Decision::Leaf(node.items.iter().map(|it| it.prim).collect()),
                Some((split, bad_refines)) => {
                    let (below, above) = partition(b, node, split, bad_refines);
                    Decision::Split(split, below, above)
                }
            }
        }
    }
}

/// Min and max counts per bin for the three axes (`counts[(2 * axis + {0 min, 1 max}) * bins + bin]`),
/// and the items' own bounds (the exact extremes for empty-space cuts).
struct Bins {
    counts: Vec<u32>,
    extent: Aabb,
}

impl Bins {
    fn empty(bins: usize) -> Bins {
        Bins { counts: vec![0; 6 * bins], extent: Aabb::EMPTY }
    }

    fn merge(mut self, o: Bins) -> Bins {
        self.counts.iter_mut().zip(&o.counts).for_each(|(x, y)| *x += y);
        self.extent = self.extent.union(o.extent);
        self
    }
}

/// The bin of coordinate `v` in bins of `1 / scale` from `lo` (`last` is the last bin). `as` saturates
/// (NaN, from a zero extent, gives 0), the clamp keeps the last boundary in.
#[inline(always)]
fn bin_of(v: f32, lo: f32, scale: f32, last: usize) -> usize {
    (((v - lo) * scale) as i32).clamp(0, last as i32) as usize
}

/// Bins `items` over the box `frame` (the node's cell, or the items' extent) in parallel chunks when
/// large.
fn bin_counts(items: &[Item], frame: &Aabb, bins: usize) -> Bins {
    let scale = Vec3::splat(bins as f32) / frame.extent();
    let last = bins - 1;
    let count = |chunk: &[Item]| {
        let mut b = Bins::empty(bins);
        let (mut lo_min, mut hi_max) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for it in chunk {
            lo_min = lo_min.min(it.lo);
            hi_max = hi_max.max(it.hi);
            for k in 0..3 {
                let bl = bin_of(it.lo[k], frame.lo[k], scale[k], last);
                let bh = bin_of(it.hi[k], frame.lo[k], scale[k], last);
                b.counts[(2 * k) * bins + bl] += 1;
                b.counts[(2 * k + 1) * bins + bh] += 1;
            }
        }
        b.extent = Aabb::new(lo_min, hi_max);
        b
    };
    if items.len() <= 2 * CHUNK {
        return count(items);
    }
    items.par_chunks(CHUNK).map(count).reduce(|| Bins::empty(bins), Bins::merge)
}

/// The cheapest split strictly inside the cell under the builder's SAH among the bins' inner
/// boundaries and, per axis, the two exact empty-space cuts at the items' extremes (which bins would
/// only approximate, leaving slivers of empty space that cost levels of the depth budget).
fn find_split<P: Primitives>(b: &Builder<'_, P>, bins: usize, node: &Node) -> Option<Split> {
    let n = node.items.len();
    let cell = &node.cell;
    let ext = cell.extent();
    let Bins { counts, extent } = bin_counts(&node.items, cell, bins);
    let mut best: Option<Split> = None;
    let mut consider = |k: usize, pos: f32, nl: usize, nr: usize, planar_below: bool| {
        if !(pos > cell.lo[k] && pos < cell.hi[k]) {
            return;
        }
        let cost = split_cost(&b.params, cell, k, pos, nl, nr);
        if best.is_none_or(|s| cost < s.cost) {
            best = Some(Split { axis: k, pos, cost, planar_below });
        }
    };
    for k in 0..3 {
        if ext[k] <= 0.0 {
            continue;
        }
        // Everything starts at or above extent.lo (lying there goes above) and ends at or below
        // extent.hi (lying there goes below).
        consider(k, extent.lo[k], 0, n, false);
        consider(k, extent.hi[k], n, 0, true);
        let mins = &counts[(2 * k) * bins..(2 * k + 1) * bins];
        let maxs = &counts[(2 * k + 1) * bins..(2 * k + 2) * bins];
        let (mut nl, mut gone) = (0usize, 0usize);
        for j in 1..bins {
            nl += mins[j - 1] as usize;
            gone += maxs[j - 1] as usize;
            let pos = cell.lo[k] + ext[k] * (j as f32 / bins as f32);
            consider(k, pos, nl, n - gone, false);
        }
    }
    best
}
