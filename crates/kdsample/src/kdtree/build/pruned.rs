//! The pruned exact split search: the exact builder's split (the cheapest SAH plane among every
//! primitive boundary, the same ties broken the same way) in linear time per node, without the sorted
//! event lists that Wald-Havran carry through the tree.
//!
//! The node's boxes are counted into min-max bins over the items' own extent. Inside a bin the counts
//! on either side of any plane are at least the bin's outer counts and the child areas at least their
//! values at the bin's edges, so each bin has a lower bound on the cost of every candidate in it. The
//! bin with the least bound is swept exactly (its boundaries sorted), then every bin whose bound does not
//! exceed the best cost found; the rest cannot hold the optimum. Usually a few bins of each node are
//! swept, so a node costs two or three passes over its items and small sorts.

use glam::{IVec3, Vec3A};
use rayon::prelude::*;

use super::items::{CHUNK, Item, Node, partition};
use super::prims::Primitives;
use super::sah::{
    AxisSah, Builder, END, Output, PLANAR, START, Split, accept_split, consider, ev_pos, ev_type, event, ordered,
};
use crate::geometry::Aabb;
use crate::kdtree::node::{KdNode, MAX_LEAF_PRIMS};

/// A node's bins: at most the caller's maximum, about one per 16 items (one bin, a plain sort, for
/// small nodes).
fn bins_for(n: usize, max_bins: usize) -> usize {
    (n / 16).clamp(1, max_bins.max(1))
}

/// Fraction of a bin by which its edges are widened for the lower bound, far above the rounding of
/// the bin index (a few ulps of `bins`), so that every value counted in a bin lies between its edges.
const EDGE_MARGIN: f32 = 1.0 / 64.0;

/// 2^23: adding it to a float in [0, 2^22] leaves that float rounded to an integer in the mantissa.
const ROUNDER: f32 = 8_388_608.0;
const MANTISSA: u32 = (1 << 23) - 1;

/// The bin of coordinate `v` in bins of `1 / scale` from `lo` (`last` the last bin): its position in
/// bins, less a half, rounded to the nearest integer, so bin j holds positions j to j + 1 (ties either
/// way). NaN (a zero extent) gives bin 0. Monotone in `v`; `count_bins` computes the same three lanes at
/// a time, without the checks of a saturating float-to-int cast.
#[inline(always)]
fn bin_index(v: f32, lo: f32, scale: f32, last: usize) -> usize {
    let x = ((v - lo) * scale - 0.5).max(0.0).min(last as f32) + ROUNDER;
    (x.to_bits() & MANTISSA) as usize
}

/// Slack of the bin bounds, relative to the size of their terms: far above the rounding of a few f32
/// operations (about 1e-7 each).
const BOUND_SLACK: f32 = 1e-5;

/// Reused buffers of one depth-first task.
#[derive(Default)]
pub(crate) struct Scratch {
    events: Vec<u64>,
    /// Per axis and bin: items starting below the bin, and items ending in or above it.
    init: Vec<(u32, u32)>,
    selected: Vec<bool>,
    candidates: Vec<(f32, usize, usize)>,
}

/// The exact builder's decision for `node`: its split and the bad refines on the path including it,
/// or `None` for a leaf (the same stopping rules as `Builder::build_node`).
pub(crate) fn choose_split<P: Primitives>(
    b: &Builder<'_, P>,
    max_bins: usize,
    node: &Node,
    scratch: &mut Scratch,
) -> Option<(Split, u32)> {
    let n = node.items.len();
    let split = if n as u32 <= b.params.leaf_size || node.depth >= b.max_depth {
        None
    } else {
        find_split(b, bins_for(n, max_bins), node, scratch)
    };
    accept_split(&b.params, split, n, node.bad_refines)
}

/// Builds `node`'s subtree depth-first into `out` with the exact builder's splits and rules.
pub(crate) fn build_depth_first<P: Primitives>(
    b: &Builder<'_, P>,
    max_bins: usize,
    node: Node,
    scratch: &mut Scratch,
    out: &mut Output,
) {
    let Some((split, bad_refines)) = choose_split(b, max_bins, &node, scratch) else {
        let n = node.items.len();
        assert!(n <= MAX_LEAF_PRIMS);
        out.nodes.push(KdNode::leaf(n as u32, out.prim_indices.len() as u32));
        out.prim_indices.extend(node.items.iter().map(|it| it.prim));
        return;
    };
    let here = out.nodes.len();
    out.nodes.push(KdNode::leaf(0, 0)); // placeholder until the above child's index is known
    let (below, above) = partition(b, node, split, bad_refines);
    build_depth_first(b, max_bins, below, scratch, out);
    let above_index = out.nodes.len() as u32;
    build_depth_first(b, max_bins, above, scratch, out);
    out.nodes[here] = KdNode::inner(split.axis, split.pos, above_index, split.planar_below);
}

/// Per axis and bin, the boxes' minima (`counts[(2 * axis) * bins + bin]`) and maxima
/// (`counts[(2 * axis + 1) * bins + bin]`), and per axis the flat boxes lying at the node's extent's
/// two ends.
struct Counts {
    counts: Vec<u32>,
    flat_lo: [u32; 3],
    flat_hi: [u32; 3],
}

/// Bins the node's items over its extent `frame` (in parallel chunks when large).
fn count_bins(items: &[Item], frame: &Aabb, bins: usize) -> Counts {
    let scale = glam::Vec3::splat(bins as f32) / frame.extent();
    let last = bins - 1;
    // The same arithmetic as `bin_index`, three lanes at a time.
    let (flo, fhi, sc) = (Vec3A::from(frame.lo), Vec3A::from(frame.hi), Vec3A::from(scale));
    let top = Vec3A::splat(last as f32);
    let lanes = |v: Vec3A| {
        let x = ((v - flo) * sc - Vec3A::splat(0.5)).max(Vec3A::ZERO).min(top) + Vec3A::splat(ROUNDER);
        x.to_array().map(|f| (f.to_bits() & MANTISSA) as usize)
    };
    let count = |chunk: &[Item]| {
        let mut c = Counts { counts: vec![0; 6 * bins], flat_lo: [0; 3], flat_hi: [0; 3] };
        let (mut fl, mut fh) = (IVec3::ZERO, IVec3::ZERO);
        for it in chunk {
            let (lo, hi) = (Vec3A::from(it.lo), Vec3A::from(it.hi));
            let (bl, bh) = (lanes(lo), lanes(hi));
            for k in 0..3 {
                c.counts[(2 * k) * bins + bl[k]] += 1;
                c.counts[(2 * k + 1) * bins + bh[k]] += 1;
            }
            let flat = lo.cmpeq(hi);
            let m_lo = (flat & lo.cmpeq(flo)).bitmask();
            let m_hi = (flat & hi.cmpeq(fhi)).bitmask();
            fl += IVec3::new((m_lo & 1) as i32, (m_lo >> 1 & 1) as i32, (m_lo >> 2 & 1) as i32);
            fh += IVec3::new((m_hi & 1) as i32, (m_hi >> 1 & 1) as i32, (m_hi >> 2 & 1) as i32);
        }
        c.flat_lo = fl.to_array().map(|v| v as u32);
        c.flat_hi = fh.to_array().map(|v| v as u32);
        c
    };
    if items.len() <= 2 * CHUNK {
        return count(items);
    }
    items.par_chunks(CHUNK).map(count).reduce(
        || Counts { counts: vec![0; 6 * bins], flat_lo: [0; 3], flat_hi: [0; 3] },
        |mut a, b| {
            a.counts.iter_mut().zip(&b.counts).for_each(|(x, y)| *x += y);
            (0..3).for_each(|k| {
                a.flat_lo[k] += b.flat_lo[k];
                a.flat_hi[k] += b.flat_hi[k];
            });
            a
        },
    )
}

/// The exact builder's split of `node` (same cost, plane and planar side), or `None` if no plane lies
/// strictly inside the cell.
fn find_split<P: Primitives>(b: &Builder<'_, P>, bins: usize, node: &Node, scratch: &mut Scratch) -> Option<Split> {
    let n = node.items.len();
    if n == 0 {
        return None;
    }
    let cell = &node.cell;
    let ext = cell.extent();
    let frame = node.extent;
    let scale = glam::Vec3::splat(bins as f32) / frame.extent();
    let width = frame.extent() / bins as f32;
    let Counts { counts, flat_lo, flat_hi } = count_bins(&node.items, &frame, bins);
    let p = &b.params;
    let Scratch { events, init, selected, candidates } = scratch;
    init.clear();
    init.resize(3 * bins, (0, 0));
    candidates.clear();
    let mut best: Option<Split> = None;
    for k in 0..3 {
        if ext[k] <= 0.0 {
            continue;
        }
        let sah = AxisSah::new(cell, k);
        // The two ends of the extent, exactly: nothing starts below the lower one (the flat boxes
        // there lie in it) and nothing ends above the upper one. Only these planes can leave a side
        // empty, so only they earn the empty bonus.
        let (fl, fh) = (flat_lo[k] as usize, flat_hi[k] as usize);
        consider(p, &sah, k, ordered(frame.lo[k]), 0, n - fl, fl, &mut best);
        consider(p, &sah, k, ordered(frame.hi[k]), n - fh, 0, fh, &mut best);
        let mins = &counts[(2 * k) * bins..(2 * k + 1) * bins];
        let maxs = &counts[(2 * k + 1) * bins..(2 * k + 2) * bins];
        let (mut below, mut gone) = (0usize, 0usize);
        for j in 0..bins {
            let (m, x) = (mins[j] as usize, maxs[j] as usize);
            let above = n - gone - x;
            init[k * bins + j] = (below as u32, (above + x) as u32);
            if m + x > 0 {
                // Every other candidate in bin j lies between these edges with at least `below` (and
                // at least one) boxes on its lower side and `above` (at least one) on its upper side.
                // With those counts the cost is linear in the position, so its least value on the
                // interval is at an edge. The edges may lie a little outside the cell, where a child's
                // area term is negative: it must stay so (clamping it would bend the line and lift
                // the bound). The bound is lowered by a few ulps of its terms for rounding.
                let e_lo = frame.lo[k] + (j as f32 - EDGE_MARGIN) * width[k];
                let e_hi = frame.lo[k] + (j as f32 + 1.0 + EDGE_MARGIN) * width[k];
                let (l, r) = (below.max(1) as f32, above.max(1) as f32);
                let at = |pos: f32| {
                    let (pl, pr) = sah.fractions(pos);
                    (pl * l + pr * r, pl.abs() * l + pr.abs() * r)
                };
                let ((f_lo, m_lo), (f_hi, m_hi)) = (at(e_lo), at(e_hi));
                let least = f_lo.min(f_hi) - BOUND_SLACK * m_lo.max(m_hi);
                candidates.push((p.trav_cost + p.isect_cost * least, k, j));
            }
            below += m;
            gone += x;
        }
    }
    if candidates.is_empty() {
        return best;
    }
    // The bin with the least bound first (if it may beat the ends), then every other bin that may
    // still hold the optimum.
    selected.clear();
    selected.resize(3 * bins, false);
    let first = candidates.iter().enumerate().min_by(|a, b| a.1.0.total_cmp(&b.1.0)).map(|(i, _)| i).unwrap();
    if best.is_none_or(|s| candidates[first].0 <= s.cost) {
        let (_, k0, j0) = candidates.swap_remove(first);
        selected[k0 * bins + j0] = true;
        sweep_axis(b, node, k0, bins, scale[k0], &selected[k0 * bins..(k0 + 1) * bins], init, events, &mut best);
        selected[k0 * bins + j0] = false;
    }
    let mut any = [false; 3];
    for &(bound, k, j) in candidates.iter() {
        if best.is_none_or(|s| bound <= s.cost) {
            selected[k * bins + j] = true;
            any[k] = true;
        }
    }
    for k in 0..3 {
        if any[k] {
            sweep_axis(b, node, k, bins, scale[k], &selected[k * bins..(k + 1) * bins], init, events, &mut best);
        }
    }
    best
}

/// Sweeps, on axis `k`, the boundaries of the node's boxes that fall in the `selected` bins, sorted as
/// the exact builder's events, each bin starting from its outer counts `init`.
#[allow(clippy::too_many_arguments)]
fn sweep_axis<P: Primitives>(
    b: &Builder<'_, P>,
    node: &Node,
    k: usize,
    bins: usize,
    scale: f32,
    selected: &[bool],
    init: &[(u32, u32)],
    events: &mut Vec<u64>,
    best: &mut Option<Split>,
) {
    let frame_lo = node.extent.lo[k];
    let last = bins - 1;
    let collect = |items: &[Item], out: &mut Vec<u64>| {
        for it in items {
            let (lo, hi) = (it.lo[k], it.hi[k]);
            let jl = bin_index(lo, frame_lo, scale, last);
            if lo == hi {
                if selected[jl] {
                    out.push(event(lo, PLANAR, jl as u32));
                }
                continue;
            }
            if selected[jl] {
                out.push(event(lo, START, jl as u32));
            }
            let jh = bin_index(hi, frame_lo, scale, last);
            if selected[jh] {
                out.push(event(hi, END, jh as u32));
            }
        }
    };
    events.clear();
    if node.items.len() <= 2 * CHUNK {
        collect(&node.items, events);
        events.sort_unstable();
    } else {
        let parts: Vec<Vec<u64>> = node
            .items
            .par_chunks(CHUNK)
            .map(|c| {
                let mut v = Vec::new();
                collect(c, &mut v);
                v
            })
            .collect();
        parts.iter().for_each(|v| events.extend_from_slice(v));
        events.par_sort_unstable();
    }
    let sah = AxisSah::new(&node.cell, k);
    let p = &b.params;
    let init = &init[k * bins..(k + 1) * bins];
    let (mut nl, mut nr) = (0usize, 0usize);
    let mut bin = usize::MAX;
    let mut i = 0;
    let len = events.len();
    while i < len {
        let pk = ev_pos(events[i]);
        let j = (events[i] & ((1 << 30) - 1)) as usize;
        if j != bin {
            bin = j;
            (nl, nr) = (init[j].0 as usize, init[j].1 as usize);
        }
        let mut count = [0usize; 3];
        while i < len && ev_pos(events[i]) == pk {
            count[ev_type(events[i]) as usize] += 1;
            i += 1;
        }
        let [ne, np, ns] = [count[END as usize], count[PLANAR as usize], count[START as usize]];
        nr -= np + ne;
        consider(p, &sah, k, pk, nl, nr, np, best);
        nl += ns + np;
    }
}
