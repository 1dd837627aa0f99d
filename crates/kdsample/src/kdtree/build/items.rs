//! Nodes as lists of items (a primitive's box clipped to the node's cell, and its index), shared by
//! the binned and pruned builders: the item and node types and the partition of a node's items
//! between its children by the exact builder's side rule.

use glam::Vec3;
use rayon::prelude::*;

use super::prims::Primitives;
use super::sah::{Builder, Split};
use crate::geometry::Aabb;

/// A primitive reference of the binned and pruned builders: its bounds clipped to the node's cell, and
/// its global index.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Item {
    pub(crate) lo: Vec3,
    pub(crate) hi: Vec3,
    pub(crate) prim: u32,
}

impl Item {
    /// A placeholder, overwritten before it is read (buffers are allocated, then written).
    pub(crate) const ZERO: Item = Item { lo: Vec3::ZERO, hi: Vec3::ZERO, prim: 0 };

    pub(crate) fn bounds(&self) -> Aabb {
        Aabb::new(self.lo, self.hi)
    }
}

/// A node still to be decided: its cell, its items, and the items' own bounds (inside the cell).
pub(crate) struct Node {
    pub(crate) cell: Aabb,
    pub(crate) items: Vec<Item>,
    pub(crate) extent: Aabb,
    pub(crate) depth: u32,
    pub(crate) bad_refines: u32,
}

/// Every primitive as an item with its bounds, and their union (in parallel).
pub(crate) fn all_items<P: Primitives>(prims: &P) -> (Vec<Item>, Aabb) {
    let items: Vec<Item> = (0..prims.len() as u32)
        .into_par_iter()
        .with_min_len(CHUNK)
        .map(|i| {
            let b = prims.bounds(i);
            Item { lo: b.lo, hi: b.hi, prim: i }
        })
        .collect();
    let bounds = items
        .par_chunks(CHUNK)
        .map(|c| c.iter().fold(Aabb::EMPTY, |a, it| a.union(it.bounds())))
        .reduce(|| Aabb::EMPTY, Aabb::union);
    (items, bounds)
}

/// Primitives per parallel chunk of binning and partitioning.
pub(crate) const CHUNK: usize = 16 * 1024;

/// Splits a node's items between its children by the exact builder's side rule (a box ending at the
/// plane goes below, one starting there above, one lying in it by `planar_below`);
/// straddlers are clipped to each child. Parallel in chunks when large; the order of items is kept.
pub(crate) fn partition<P: Primitives>(b: &Builder<'_, P>, node: Node, s: Split, bad_refines: u32) -> (Node, Node) {
    let (below_cell, above_cell) = node.cell.split(s.axis, s.pos);
    let (k, pos) = (s.axis, s.pos);
    let side = |chunk: &[Item]| {
        let (mut bl, mut ab) = (Vec::with_capacity(chunk.len() / 2 + 16), Vec::with_capacity(chunk.len() / 2 + 16));
        let (mut be, mut ae) = (Aabb::EMPTY, Aabb::EMPTY);
        for it in chunk {
            let (lo, hi) = (it.lo[k], it.hi[k]);
            let below_only = if lo == hi { lo < pos || (lo == pos && s.planar_below) } else { hi <= pos };
            let above_only = if lo == hi { !below_only } else { lo >= pos };
            if below_only {
                bl.push(*it);
                be = be.union(it.bounds());
            } else if above_only {
                ab.push(*it);
                ae = ae.union(it.bounds());
            } else {
                // Never drop a straddler: if rounding makes a clip empty, keep its box cut to the cell
                // (as the exact builder does).
                let clip = |cell: &Aabb| {
                    let bb = b.prims.clip(it.prim, cell).unwrap_or_else(|| b.prims.bounds(it.prim).intersect(*cell));
                    Item { lo: bb.lo, hi: bb.hi, prim: it.prim }
                };
                let (x, y) = (clip(&below_cell), clip(&above_cell));
                be = be.union(x.bounds());
                ae = ae.union(y.bounds());
                bl.push(x);
                ab.push(y);
            }
        }
        (bl, ab, be, ae)
    };
    let (below, above, be, ae) = if node.items.len() <= 2 * CHUNK {
        side(&node.items)
    } else {
        let parts: Vec<(Vec<Item>, Vec<Item>, Aabb, Aabb)> = node.items.par_chunks(CHUNK).map(side).collect();
        // The parent's items are no longer needed, and each part is freed once copied: at most about
        // one node's items are held twice.
        drop(node.items);
        let (nb, na) = parts.iter().fold((0, 0), |(x, y), (b, a, _, _)| (x + b.len(), y + a.len()));
        let (mut below, mut above) = (Vec::with_capacity(nb), Vec::with_capacity(na));
        let (mut be, mut ae) = (Aabb::EMPTY, Aabb::EMPTY);
        for (b, a, x, y) in parts {
            below.extend_from_slice(&b);
            above.extend_from_slice(&a);
            be = be.union(x);
            ae = ae.union(y);
        }
        (below, above, be, ae)
    };
    let depth = node.depth + 1;
    (
        Node { cell: below_cell, items: below, extent: be, depth, bad_refines },
        Node { cell: above_cell, items: above, extent: ae, depth, bad_refines },
    )
}
