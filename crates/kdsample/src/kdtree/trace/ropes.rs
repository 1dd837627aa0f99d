//! Ropes (Havran 2001, Popov et al. 2007): each leaf's cell and, per face, the smallest node whose
//! cell holds the whole face's other side. A ray that starts inside a known leaf (a shadow or bounce
//! ray from a hit found in it) walks leaf to leaf from there instead of descending from the root,
//! which on the dragon is about 32 of a shadow ray's 53 node visits.
//!
//! Exactness: every step is taken only when rounding cannot change it: the exit face must be
//! unique by more than the walk's rounding slack (no edge or corner exits), each plane on the way
//! down from a rope must lie clear of the entry point, and the start point must lie clear inside the
//! start cell. Anywhere else the walk hands the rest of the ray, from just before where it stands,
//! to the stack traversal from the root, which is exact for any range.

use std::marker::PhantomData;

use super::traverse::{Counters, LeafVisitor, RaySetup, traverse_in};
use crate::geometry::{Aabb, Ray};
use crate::kdtree::KdNode;
use crate::kdtree::node::{ChildOrder, DepthFirst};

/// No neighbour: the face lies on the root cell's boundary.
const NONE: u32 = u32::MAX;

/// One leaf's cell and its six ropes (`rope[2 * axis]` across the low face, `rope[2 * axis + 1]`
/// across the high face).
#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct LeafCell {
    lo: [f32; 3],
    hi: [f32; 3],
    rope: [u32; 6],
}

/// The ropes of a tree, for walks that start in a leaf.
#[derive(Clone, Debug)]
pub struct Ropes {
    /// Each leaf's cell at the leaf's node index (inner nodes hold an unused cell): a rope's leaf
    /// finds its cell with one load, not through a node-to-cell slot first (that second dependent load
    /// was the walk's costliest line; examples/trace_prof.rs, docs/WIDE.md).
    cells: Vec<LeafCell>,
}

/// What inner nodes' places in [`Ropes::cells`] hold (never read: walks only look up leaves).
const NO_CELL: LeafCell = LeafCell { lo: [f32::NAN; 3], hi: [f32::NAN; 3], rope: [NONE; 6] };

impl Ropes {
    /// Ropes of the tree `nodes` (the tree's depth-first order) with root cell `bounds`, each pushed
    /// down as far as the face allows.
    pub fn new(nodes: &[KdNode], bounds: &Aabb) -> Self {
        Self::new_in::<DepthFirst>(nodes, bounds)
    }

    /// [`Self::new`] for nodes whose children sit as `O` says.
    pub(crate) fn new_in<O: ChildOrder>(nodes: &[KdNode], bounds: &Aabb) -> Self {
        let mut cells = vec![NO_CELL; nodes.len()];
        if nodes.is_empty() {
            return Ropes { cells };
        }
        let mut stack = vec![(0usize, bounds.lo.to_array(), bounds.hi.to_array(), [NONE; 6])];
        while let Some((i, lo, hi, rope)) = stack.pop() {
            let n = nodes[i];
            if n.is_leaf() {
                let mut rope = rope;
                for (face, r) in rope.iter_mut().enumerate() {
                    *r = push_down::<O>(nodes, *r, face, &lo, &hi);
                }
                cells[i] = LeafCell { lo, hi, rope };
                continue;
            }
            let (axis, split) = (n.axis(), n.split());
            let (below, above) = O::children(i, &n);
            let (mut below_hi, mut above_lo) = (hi, lo);
            below_hi[axis] = split;
            above_lo[axis] = split;
            let (mut below_rope, mut above_rope) = (rope, rope);
            below_rope[2 * axis + 1] = above as u32;
            above_rope[2 * axis] = below as u32;
            stack.push((above, above_lo, hi, above_rope));
            stack.push((below, lo, below_hi, below_rope));
        }
        Ropes { cells }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.cells.len() * std::mem::size_of::<LeafCell>()
    }
}

/// Moves the rope across `face` of the cell `lo..hi` down to the child whose cell still holds the
/// whole face, while there is one: a split across the face's plane takes the child next to the face
/// if the split lies strictly beyond it; a split along another axis takes the side the face lies on.
fn push_down<O: ChildOrder>(nodes: &[KdNode], mut r: u32, face: usize, lo: &[f32; 3], hi: &[f32; 3]) -> u32 {
    let (fa, high) = (face / 2, face % 2 == 1);
    while r != NONE {
        let n = nodes[r as usize];
        if n.is_leaf() {
            break;
        }
        let (b, s) = (n.axis(), n.split());
        let (below, above) = O::children(r as usize, &n);
        let (below, above) = (below as u32, above as u32);
        r = if b == fa {
            match high {
                true if s > hi[fa] => below,
                false if s < lo[fa] => above,
                _ => break,
            }
        } else if s >= hi[b] {
            below
        } else if s <= lo[b] {
            above
        } else {
            break;
        };
    }
    r
}

/// Visits the leaves the ray passes through, front to back, like [`super::traverse::traverse_nodes`], starting in the
/// leaf `start` (a node index) when the ray's start lies clearly inside its cell, else from the root.
/// `start` is a hint only: any value gives the same leaves' hits, a good one in fewer steps.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the walk's inputs, like `traverse_nodes`'s plus ropes and start
pub fn traverse_from<C: Counters, V: LeafVisitor<C>>(
    nodes: &[KdNode],
    ropes: &Ropes,
    bounds: &Aabb,
    ray: &Ray,
    start: u32,
    t_best: &mut f32,
    counters: &mut C,
    leaf: V,
) {
    let rest = BinaryRest::<DepthFirst> { nodes, bounds, order: PhantomData };
    traverse_from_with::<DepthFirst, C, V>(nodes, ropes, bounds, ray, start, t_best, counters, leaf, rest)
}

/// The walk from the root that a ropes walk hands the rest of its ray to.
pub(crate) trait RestWalk<C, V> {
    fn rest(self, ray: &Ray, t_best: &mut f32, counters: &mut C, leaf: V);
}

/// The binary stack traversal, [`super::traverse::traverse_nodes`], over nodes ordered as `O` says.
pub(crate) struct BinaryRest<'a, O> {
    pub nodes: &'a [KdNode],
    pub bounds: &'a Aabb,
    pub order: PhantomData<O>,
}

impl<O: ChildOrder, C: Counters, V: LeafVisitor<C>> RestWalk<C, V> for BinaryRest<'_, O> {
    #[inline(always)]
    fn rest(self, ray: &Ray, t_best: &mut f32, counters: &mut C, leaf: V) {
        traverse_in::<O, C>(self.nodes, self.bounds, ray, t_best, counters, leaf)
    }
}

/// [`traverse_from`] with the rest of the ray, wherever the walk hands over, traced by `rest` (a
/// walk from the root: the binary or the wide traversal). A trait, not a closure, so that it is
/// sure to be inlined with the caller's target features.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // `traverse_from`'s inputs and the walk to hand over to
pub(crate) fn traverse_from_with<O: ChildOrder, C: Counters, V: LeafVisitor<C>>(
    nodes: &[KdNode],
    ropes: &Ropes,
    bounds: &Aabb,
    ray: &Ray,
    start: u32,
    t_best: &mut f32,
    counters: &mut C,
    mut leaf: V,
    rest: impl RestWalk<C, V>,
) {
    let Some(RaySetup { t0, tol, inv, origin, neg, neg_bits, .. }) = RaySetup::new(bounds, ray) else { return };
    // The rest of the ray, from just before `t`, by the stack traversal.
    macro_rules! rest_from {
        ($t:expr, $leaf:expr) => {{
            let rest_ray = Ray { t_min: ray.t_min.max($t - tol), ..*ray };
            return rest.rest(&rest_ray, t_best, counters, $leaf);
        }};
    }
    if !nodes.get(start as usize).is_some_and(KdNode::is_leaf) || ropes.cells.len() != nodes.len() {
        rest_from!(t0, leaf);
    }
    let mut cell = &ropes.cells[start as usize];
    // The start must lie clearly inside the cell: entered more than `tol` before `t0` and left more
    // than `tol` after it on every axis the ray crosses, strictly inside the slab of any it runs along.
    for a in 0..3 {
        let (lo, hi) = (cell.lo[a], cell.hi[a]);
        if inv[a].is_finite() {
            let (tl, th) = ((lo - origin[a]) * inv[a], (hi - origin[a]) * inv[a]);
            let (t_in, t_out) = if neg[a] { (th, tl) } else { (tl, th) };
            if !(t_in < t0 - tol && t_out > t0 + tol) {
                rest_from!(t0, leaf);
            }
        } else if !(lo < origin[a] && origin[a] < hi) {
            rest_from!(t0, leaf);
        }
    }
    let mut node = start as usize;
    loop {
        let n = nodes[node];
        counters.node();
        // The exit face: the nearest of the three planes the ray moves towards (+inf on an axis it
        // runs along, whose slab it stays strictly inside). Found before the leaf's test, so that the
        // node its rope leads to is fetched while the triangles are tested.
        let mut t_exit = [0f32; 3];
        for a in 0..3 {
            let plane = if neg[a] { cell.lo[a] } else { cell.hi[a] };
            t_exit[a] = (plane - origin[a]) * inv[a];
        }
        let ax = if t_exit[0] < t_exit[1] {
            if t_exit[0] < t_exit[2] { 0 } else { 2 }
        } else if t_exit[1] < t_exit[2] {
            1
        } else {
            2
        };
        let r = cell.rope[2 * ax + (!neg[ax]) as usize];
        prefetch(nodes.as_ptr().wrapping_add(r as usize));
        if leaf.leaf(n.prim_offset() as usize, n.prim_count() as usize, t_best, counters) {
            return;
        }
        let t = t_exit[ax];
        if t - tol > *t_best {
            return; // every cell further on starts beyond the closest hit
        }
        let (o1, o2) = ((ax + 1) % 3, (ax + 2) % 3);
        if !(t_exit[o1] > t + tol && t_exit[o2] > t + tol) {
            rest_from!(t, leaf); // an edge or corner exit (or NaN): not decided by one face
        }
        if r == NONE {
            return; // out of the root cell
        }
        // Down from the rope to the leaf the ray enters at `t`: the near child if the ray reaches
        // the plane clearly after `t`, the far child if clearly before; else hand over.
        node = r as usize;
        loop {
            let n = nodes[node];
            if n.is_leaf() {
                break;
            }
            counters.node();
            let b = n.axis();
            let t_split = (n.split() - origin[b]) * inv[b];
            let (below, above) = O::children(node, &n);
            // Written out per direction sign, so that the sign is a predicted branch, not a select
            // that the next node's load waits on (as in `traverse_tracked`).
            macro_rules! step {
                ($near:expr, $far:expr) => {
                    if t_split > t + tol {
                        $near
                    } else if t_split < t - tol {
                        $far
                    } else {
                        rest_from!(t, leaf);
                    }
                };
            }
            node = if (neg_bits >> b) & 1 != 0 { step!(above, below) } else { step!(below, above) };
        }
        cell = &ropes.cells[node];
    }
}

/// Asks for the cache line at `p` (a hint: any address is allowed, none is read).
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch reads no memory and cannot fault, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast())
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}
