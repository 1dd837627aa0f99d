//! What every SAH builder shares: the event encoding, the cost of a split, pbrt's stopping rules, the
//! candidate pricing with its tie rule, and the builder's context and output. No builder lives here.

use super::prims::Primitives;
use crate::geometry::Aabb;
use crate::kdtree::node::KdNode;
use crate::kdtree::params::BuildParams;

// Event encoding: one u64 per event, so that sorting the integers sorts by (position, type).
// Bits 63..32: position, mapped to an order-preserving u32; bits 31..30: type; bits 29..0: the
// primitive's index local to the node.
pub(crate) const END: u64 = 0;
pub(crate) const PLANAR: u64 = 1;
pub(crate) const START: u64 = 2;
pub(crate) const PRIM_MASK: u64 = (1 << 30) - 1;

#[inline(always)]
pub(crate) fn ordered(f: f32) -> u32 {
    let b = (f + 0.0).to_bits(); // -0.0 -> 0.0
    if b >> 31 == 1 { !b } else { b | 0x8000_0000 }
}

#[inline(always)]
pub(crate) fn unordered(u: u32) -> f32 {
    f32::from_bits(if u >> 31 == 1 { u & 0x7fff_ffff } else { !u })
}

#[inline(always)]
pub(crate) fn event(pos: f32, ty: u64, prim: u32) -> u64 {
    ((ordered(pos) as u64) << 32) | (ty << 30) | prim as u64
}

#[inline(always)]
pub(crate) fn ev_type(e: u64) -> u64 {
    (e >> 30) & 3
}

#[inline(always)]
pub(crate) fn ev_prim(e: u64) -> usize {
    (e & PRIM_MASK) as usize
}

#[inline(always)]
pub(crate) fn ev_pos(e: u64) -> u32 {
    (e >> 32) as u32
}

#[derive(Clone, Copy, Debug)]
pub(crate) struct Split {
    pub(crate) axis: usize,
    pub(crate) pos: f32,
    pub(crate) cost: f32,
    pub(crate) planar_below: bool,
}

/// The builder's SAH cost of splitting `cell` at `pos` on `axis` with `nl` primitives below and `nr`
/// above, in the sweep's own f32 arithmetic, so that other stages (refine's bad refines) decide
/// exactly as the builder does.
pub fn split_cost(params: &BuildParams, cell: &Aabb, axis: usize, pos: f32, nl: usize, nr: usize) -> f32 {
    let (pl, pr) = AxisSah::new(cell, axis).fractions(pos);
    sah_cost(params, pl, pr, nl, nr)
}

/// The SAH cost of a split whose children, with area fractions `pl` and `pr`, hold `l` and `r`
/// primitives (the empty bonus when one holds none): the one formula every builder and check prices with.
#[inline(always)]
pub(crate) fn sah_cost(p: &BuildParams, pl: f32, pr: f32, l: usize, r: usize) -> f32 {
    let eb = if l == 0 || r == 0 { p.empty_bonus } else { 0.0 };
    p.trav_cost + p.isect_cost * (1.0 - eb) * (pl * l as f32 + pr * r as f32)
}

/// pbrt's stopping rules for the cheapest split of a node of `n` primitives whose path holds
/// `bad_refines`: the split and the bad refines including it, or `None` for a leaf (a split dearer
/// than four leaves under 16 primitives, or the bad refines reaching the limit). Shared by the exact
/// and pruned builders, which must decide alike.
pub(crate) fn accept_split(
    params: &BuildParams,
    split: Option<Split>,
    n: usize,
    bad_refines: u32,
) -> Option<(Split, u32)> {
    let s = split?;
    let bad_refines = bad_refines + is_bad_refine(params, s.cost, n) as u32;
    let leaf_cost = params.isect_cost * n as f32;
    let refused = (s.cost > 4.0 * leaf_cost && n < 16) || bad_refines >= params.max_bad_refines;
    (!refused).then_some((s, bad_refines))
}

/// One axis's SAH terms of a cell: child areas are 2 (e1 e2 + w (e1 + e2)) for child width w (a
/// zero-area cell, a line, falls back to lengths).
pub(crate) struct AxisSah {
    pub(crate) lo: f32,
    pub(crate) hi: f32,
    pub(crate) face: f32,
    pub(crate) rim: f32,
    pub(crate) inv_area: f32,
}

impl AxisSah {
    pub(crate) fn new(cell: &Aabb, k: usize) -> AxisSah {
        let ext = cell.extent();
        let area = cell.area();
        let (e1, e2) = (ext[(k + 1) % 3], ext[(k + 2) % 3]);
        let (face, rim, inv_area) = if area > 0.0 { (e1 * e2, e1 + e2, 2.0 / area) } else { (0.0, 1.0, 0.5 / ext[k]) };
        AxisSah { lo: cell.lo[k], hi: cell.hi[k], face, rim, inv_area }
    }

    /// The children's areas as fractions of the cell's for a plane at `pos` (negative outside the cell).
    #[inline(always)]
    pub(crate) fn fractions(&self, pos: f32) -> (f32, f32) {
        (
            (self.face + (pos - self.lo) * self.rim) * self.inv_area,
            (self.face + (self.hi - pos) * self.rim) * self.inv_area,
        )
    }
}

/// Prices the candidate plane at position key `pk` on axis `k` with `nl` boxes starting below it, `nr`
/// ending above it and `np` lying in it, and keeps it in `best` if it is better: planar boxes go to the
/// cheaper side (below on a tie), and of equal costs the first in (axis, position) order wins. The
/// exact and pruned builders both price every candidate here, so they choose alike.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn consider(
    p: &BuildParams,
    sah: &AxisSah,
    k: usize,
    pk: u32,
    nl: usize,
    nr: usize,
    np: usize,
    best: &mut Option<Split>,
) {
    if !(pk > ordered(sah.lo) && pk < ordered(sah.hi)) {
        return;
    }
    let pos = unordered(pk);
    let (pl, pr) = sah.fractions(pos);
    let cost = |l: usize, r: usize| sah_cost(p, pl, pr, l, r);
    let c_below = cost(nl + np, nr);
    let (c, planar_below) = if np == 0 {
        (c_below, true)
    } else {
        let c_above = cost(nl, nr + np);
        if c_below <= c_above { (c_below, true) } else { (c_above, false) }
    };
    let better = match best {
        None => c < f32::INFINITY,
        Some(s) => c < s.cost || (c == s.cost && (k < s.axis || (k == s.axis && pos < s.pos))),
    };
    if better {
        *best = Some(Split { axis: k, pos, cost: c, planar_below });
    }
}

/// Whether the builder counts a split of `cost` at a node of `n` primitives as a bad refine.
pub fn is_bad_refine(params: &BuildParams, cost: f32, n: usize) -> bool {
    cost > params.isect_cost * n as f32
}

pub(crate) struct Builder<'a, P: Primitives> {
    pub(crate) prims: &'a P,
    pub(crate) params: BuildParams,
    pub(crate) max_depth: u32,
}

#[derive(Default)]
pub(crate) struct Output {
    pub(crate) nodes: Vec<KdNode>,
    pub(crate) prim_indices: Vec<u32>,
}

impl Output {
    /// Appends a subtree built in its own index space.
    pub(crate) fn append(&mut self, sub: Output) {
        let node_base = self.nodes.len() as u32;
        let prim_base = self.prim_indices.len() as u32;
        self.nodes.extend(sub.nodes.into_iter().map(|n| n.shifted(node_base, prim_base)));
        self.prim_indices.extend(sub.prim_indices);
    }
}
