//! The check of a sampled split against the full set: the full set's best binned split at that node, in
//! one pass, and the slack within which a sampled split counts as the full set's own.

use crate::geometry::Aabb;
use crate::kdtree::BuildParams;
use crate::kdtree::build::sah::AxisSah;

/// Nodes of fewer primitives than this are not checked by [`trusted`]: the sample's error there costs
/// little, and rebuilding them is cheap anyway.
pub const TRUST_MIN_PRIMS: usize = 1024;

/// Bins per axis of [`binned_best_cost`] and of the scatter's check.
pub const TRUST_BINS: usize = 32;

/// How much dearer than the full set's best binned split a sampled split may be and still be kept.
pub const TRUST_SLACK: f32 = 0.05;

/// Min-max bins of a node's boxes over its cell, as [`best_of_bins`] reads them: per axis `k`, the
/// boxes' minima at `[(2 k) * TRUST_BINS + bin]` and maxima at `[(2 k + 1) * TRUST_BINS + bin]`.
pub type CheckBins = [u32; 6 * TRUST_BINS];

/// The bin of coordinate `v` of a box inside `[lo, lo + TRUST_BINS / scale]`.
#[inline(always)]
pub fn check_bin(v: f32, lo: f32, scale: f32) -> usize {
    (((v - lo) * scale) as usize).min(TRUST_BINS - 1)
}

/// Per axis, the scale that [`check_bin`] takes for `cell` (0 on a flat axis: everything in bin 0).
pub fn check_scales(cell: &Aabb) -> glam::Vec3 {
    let e = cell.extent();
    glam::Vec3::from_array(std::array::from_fn(|k| if e[k] > 0.0 { TRUST_BINS as f32 / e[k] } else { 0.0 }))
}

/// The least SAH cost (the builder's [`split_cost`](crate::kdtree::build::split_cost) in `cell`) over
/// the planes between [`TRUST_BINS`] equal bins per axis of `frame` (the box the bins cover, holding
/// `cell`) and the extent ends of the `n` boxes (the empty-space cuts), with counts from the min-max bins
/// `bins` of `binned` of them (all, or a subsample whose counts are scaled to `n`): an upper bound on the
/// best split of these boxes. None if no plane lies strictly inside the cell.
pub fn best_of_bins(
    params: &BuildParams,
    frame: &Aabb,
    cell: &Aabb,
    n: usize,
    bins: &CheckBins,
    binned: u32,
    extent: &Aabb,
) -> Option<f32> {
    let w = n as f32 / binned.max(1) as f32;
    let cost = |k: usize, pos: f32, nl: f32, nr: f32| {
        let (pl, pr) = AxisSah::new(cell, k).fractions(pos);
        let eb = if nl == 0.0 || nr == 0.0 { params.empty_bonus } else { 0.0 };
        params.trav_cost + params.isect_cost * (1.0 - eb) * (pl * nl + pr * nr)
    };
    let mut best = f32::INFINITY;
    let scales = check_scales(frame);
    for k in 0..3 {
        let (lo, hi) = (cell.lo[k], cell.hi[k]);
        if hi <= lo || scales[k] == 0.0 {
            continue;
        }
        let starts = &bins[2 * k * TRUST_BINS..(2 * k + 1) * TRUST_BINS];
        let ends = &bins[(2 * k + 1) * TRUST_BINS..(2 * k + 2) * TRUST_BINS];
        // A plane at a bin's lower edge: boxes starting in the bins below are below it; boxes ending
        // in them end at or below it (those ending exactly on it counted above: an overcount).
        let (mut nl, mut ended) = (0usize, 0usize);
        for j in 1..TRUST_BINS {
            nl += starts[j - 1] as usize;
            ended += ends[j - 1] as usize;
            let pos = frame.lo[k] + j as f32 / scales[k];
            if pos > lo && pos < hi {
                let (l, r) = (nl as f32 * w, (binned as usize).saturating_sub(ended) as f32 * w);
                best = best.min(cost(k, pos, l, r));
            }
        }
        let (emin, emax) = (extent.lo[k], extent.hi[k]);
        if emin > lo && emin < hi {
            best = best.min(cost(k, emin, 0.0, n as f32));
        }
        if emax < hi && emax > lo {
            best = best.min(cost(k, emax, n as f32, 0.0));
        }
    }
    best.is_finite().then_some(best)
}

/// [`best_of_bins`] of `items` (primitive, box inside `cell`), binned in one pass. None below
/// [`TRUST_MIN_PRIMS`] items.
pub fn binned_best_cost(params: &BuildParams, cell: &Aabb, items: &[(u32, Aabb)]) -> Option<f32> {
    let n = items.len();
    if n < TRUST_MIN_PRIMS {
        return None;
    }
    let scales = check_scales(cell);
    let mut bins = [0u32; 6 * TRUST_BINS];
    let mut extent = Aabb::EMPTY;
    for (_, b) in items {
        for k in 0..3 {
            bins[2 * k * TRUST_BINS + check_bin(b.lo[k], cell.lo[k], scales[k])] += 1;
            bins[(2 * k + 1) * TRUST_BINS + check_bin(b.hi[k], cell.lo[k], scales[k])] += 1;
        }
        extent = extent.union(*b);
    }
    best_of_bins(params, cell, cell, n, &bins, n as u32, &extent)
}

/// Whether a sampled split whose cost with the full set's counts is `cost` is as good as the full set's
/// own: within [`TRUST_SLACK`] of `best` (from [`binned_best_cost`]; None: not checked, trusted). A
/// split the sample placed where the full set would not (`builtin:city:60` at 10% with the `pbrt`
/// preset: SAH 1.3-1.6x the full build's) fails, and refining builds the node from all its primitives
/// ([`KdTree::refill_for_refine`](crate::kdtree::KdTree::refill_for_refine)).
pub fn trusted(cost: f32, best: Option<f32>) -> bool {
    trusted_within(cost, best, TRUST_SLACK)
}

/// [`trusted`] with the slack `slack` (the guided build's check takes [`GUIDED_SLACK`]).
pub fn trusted_within(cost: f32, best: Option<f32>, slack: f32) -> bool {
    best.is_none_or(|b| cost <= b * (1.0 + slack))
}

/// The guided build's slack: its splits decide the whole top, so only 2% is allowed.
pub const GUIDED_SLACK: f32 = 0.02;
