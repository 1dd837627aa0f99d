//! The upper levels decided breadth-first, for the binned and pruned builders: a level's nodes are
//! decided together (the binned search of `binned.rs` above its threshold, or the pruned exact search),
//! with their passes split over the threads, so both threads are busy from the root; the chosen plane
//! splits the items by the exact builder's side rule, straddlers clipped to each child ("perfect
//! splits"). The nodes left below (binned: the threshold; pruned: 32K items) become depth-first tasks of
//! the pruned builder, largest first, and the finished subtrees are spliced into one depth-first array.

use rayon::prelude::*;

use super::BuildStages;
use super::binned::find_split;
use super::items::{Item, Node, all_items, partition};
use super::prims::Primitives;
use super::pruned;
use super::sah::{Builder, Output, Split, is_bad_refine};
use crate::geometry::Aabb;
use crate::kdtree::node::KdNode;
use crate::kdtree::params::BuilderKind;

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
pub(crate) const PRUNED_TASK: usize = 32 * 1024;

/// How the levels from the root are split.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Mode {
    /// Min-max binning above `threshold` items, the exact split below.
    Binned { bins: usize, threshold: usize },
    /// The exact split everywhere, found by the pruned sweep with at most `bins` bins.
    Pruned { bins: usize },
}

impl Mode {
    /// The levels' mode of builder `kind`: binned, pruned, or the guided builder's reference (pruned with
    /// [`BuilderKind::PRUNED`]'s bins); `None` for the builders that do not work by levels (exact, sorted).
    pub(crate) fn of(kind: BuilderKind) -> Option<Mode> {
        match kind {
            BuilderKind::Binned { bins, threshold } => {
                Some(Mode::Binned { bins: bins as usize, threshold: threshold as usize })
            }
            BuilderKind::Pruned { bins } => Some(Mode::Pruned { bins: bins as usize }),
            BuilderKind::Guided { .. } => Mode::of(BuilderKind::PRUNED),
            BuilderKind::Exact | BuilderKind::Sorted { .. } => None,
        }
    }
}

/// Builds the whole tree from the root.
pub(crate) fn build<P: Primitives>(b: &Builder<'_, P>, mode: Mode) -> (Aabb, Output, BuildStages) {
    let t0 = std::time::Instant::now();
    let (items, bounds) = all_items(b.prims);
    let root = Node { cell: bounds, items, extent: bounds, depth: 0, bad_refines: 0 };
    let (out, stages) = run(b, mode, root, t0);
    (bounds, out, stages)
}

/// Builds the subtree of a node at `depth` in `cell` holding `items` (global index, clipped bounds).
pub(crate) fn build_in_cell<P: Primitives>(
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

pub(crate) fn run<P: Primitives>(
    b: &Builder<'_, P>,
    mode: Mode,
    root: Node,
    t0: std::time::Instant,
) -> (Output, BuildStages) {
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
    (out, BuildStages { top_seconds, bottom_seconds, ..BuildStages::default() })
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
