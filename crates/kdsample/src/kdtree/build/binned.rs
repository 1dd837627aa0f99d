//! The binned split search (Wald 2007; Mitsuba's k-d builder above 65,536 primitives): per axis, each
//! item's clipped box minimum counted in one bin array and its maximum in another (one pass for all three
//! axes, in parallel chunks, merged); one sweep per axis then prices the bins' inner boundaries and the
//! two exact empty-space cuts with the builder's SAH. `levels.rs` runs it breadth-first above a threshold.

use glam::Vec3;
use rayon::prelude::*;

use super::items::{CHUNK, Item, Node};
use super::prims::Primitives;
use super::sah::{Builder, Split, split_cost};
use crate::geometry::Aabb;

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
pub(crate) fn find_split<P: Primitives>(b: &Builder<'_, P>, bins: usize, node: &Node) -> Option<Split> {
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
