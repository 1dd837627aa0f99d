//! The check of a sampled split against the full set: the full set's best binned split at that node, in
//! one pass, and the slack within which a sampled split counts as the full set's own.

use crate::geometry::Aabb;
use crate::kdtree::BuildParams;
use crate::kdtree::build::sah::split_cost;

/// Nodes of fewer primitives than this are not checked by [`trusted`]: the sample's error there costs
/// little, and rebuilding them is cheap anyway.
pub const TRUST_MIN_PRIMS: usize = 1024;

/// Bins per axis of [`binned_best_cost`].
const TRUST_BINS: usize = 32;

/// How much dearer than the full set's best binned split a sampled split may be and still be kept.
pub const TRUST_SLACK: f32 = 0.05;

/// The least SAH cost (the builder's [`split_cost`]) over the planes between 32 equal bins per axis of
/// `cell` and the items' extent ends (the empty-space cuts), with counts from min-max bins of the
/// items' boxes (inside `cell`): an upper bound on the best split of these items, in one pass. None
/// below [`TRUST_MIN_PRIMS`] items.
pub fn binned_best_cost(params: &BuildParams, cell: &Aabb, items: &[(u32, Aabb)]) -> Option<f32> {
    let n = items.len();
    if n < TRUST_MIN_PRIMS {
        return None;
    }
    let mut best = f32::INFINITY;
    for k in 0..3 {
        let (lo, hi) = (cell.lo[k], cell.hi[k]);
        if hi <= lo {
            continue;
        }
        let scale = TRUST_BINS as f32 / (hi - lo);
        let bin = |v: f32| (((v - lo) * scale) as usize).min(TRUST_BINS - 1);
        let (mut starts, mut ends) = ([0usize; TRUST_BINS], [0usize; TRUST_BINS]);
        let (mut emin, mut emax) = (f32::INFINITY, f32::NEG_INFINITY);
        for (_, b) in items {
            starts[bin(b.lo[k])] += 1;
            ends[bin(b.hi[k])] += 1;
            emin = emin.min(b.lo[k]);
            emax = emax.max(b.hi[k]);
        }
        // A plane at a bin's lower edge: boxes starting in the bins below are below it; boxes ending
        // in them end at or below it (those ending exactly on it counted above: an overcount).
        let (mut nl, mut ended) = (0usize, 0usize);
        for j in 1..TRUST_BINS {
            nl += starts[j - 1];
            ended += ends[j - 1];
            let pos = lo + j as f32 / scale;
            if pos > lo && pos < hi {
                best = best.min(split_cost(params, cell, k, pos, nl, n - ended));
            }
        }
        if emin > lo && emin < hi {
            best = best.min(split_cost(params, cell, k, emin, 0, n));
        }
        if emax < hi && emax > lo {
            best = best.min(split_cost(params, cell, k, emax, n, 0));
        }
    }
    best.is_finite().then_some(best)
}

/// Whether a sampled split whose cost with the full set's counts is `cost` is as good as the full set's
/// own: within [`TRUST_SLACK`] of `best` (from [`binned_best_cost`]; None: not checked, trusted). A
/// split the sample placed where the full set would not (`builtin:city:60` at 10% with the `pbrt`
/// preset: SAH 1.3-1.6x the full build's) fails, and refining builds the node from all its primitives
/// ([`KdTree::refill_for_refine`]).
pub fn trusted(cost: f32, best: Option<f32>) -> bool {
    best.is_none_or(|b| cost <= b * (1.0 + TRUST_SLACK))
}
