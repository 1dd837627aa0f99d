//! The side rule every builder, refill and scatter applies: which child of a plane a box goes to (end at
//! the plane: below; start at it: above; lying in it: the side the builder chose for that plane), and a
//! straddler's box in a child cell; and filling a finished tree shape's leaves by it (the sorted builder).

use super::prims::Primitives;
use crate::geometry::Aabb;
use crate::kdtree::node::KdNode;

/// Which child of a plane a box goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Below,
    Above,
    Both,
}

/// The builder's side rule for a primitive with (clipped) box `b` at plane `s` on `axis`.
#[inline]
pub fn side(planar_below: bool, axis: usize, s: f32, b: &Aabb) -> Side {
    if b.lo[axis] == b.hi[axis] && b.lo[axis] == s {
        if planar_below { Side::Below } else { Side::Above }
    } else if b.hi[axis] <= s {
        Side::Below
    } else if b.lo[axis] >= s {
        Side::Above
    } else {
        Side::Both
    }
}

/// A straddler's box in a child cell; never dropped (as the builder does when rounding empties a clip).
#[inline]
pub fn clip_or_box<P: Primitives>(prims: &P, p: u32, cell: &Aabb) -> Aabb {
    prims.clip(p, cell).unwrap_or_else(|| prims.bounds(p).intersect(*cell))
}

/// Primitives with their boxes clipped to a cell, as refill and the sorted builder's fill carry them.
pub type BoxedPrims = Vec<(u32, Aabb)>;

/// Splits `items` (primitive, box inside `cell`) at inner node `n`'s plane by the side rule, straddlers
/// clipped to each child's cell.
pub fn split_items<P: Primitives>(prims: &P, n: &KdNode, cell: &Aabb, items: BoxedPrims) -> (BoxedPrims, BoxedPrims) {
    let (axis, s) = (n.axis(), n.split());
    let (bc, ac) = cell.split(axis, s);
    let (mut below, mut above) = (Vec::with_capacity(items.len()), Vec::with_capacity(items.len()));
    for (p, b) in items {
        match side(n.planar_below(), axis, s, &b) {
            Side::Below => below.push((p, b)),
            Side::Above => above.push((p, b)),
            Side::Both => {
                below.push((p, clip_or_box(prims, p, &bc)));
                above.push((p, clip_or_box(prims, p, &ac)));
            }
        }
    }
    (below, above)
}

/// Fills the leaves of the tree shape `nodes` (its root cell `cell`) with `items` (primitive, box
/// clipped to `cell`) by the side rule, leaves in node order; returns the leaves' primitives.
pub(crate) fn fill_shape<P: Primitives>(
    nodes: &mut [KdNode],
    prims: &P,
    cell: Aabb,
    items: Vec<(u32, Aabb)>,
) -> Vec<u32> {
    let mut leaves = Vec::new();
    let mut out = Vec::with_capacity(items.len());
    let mut stack = vec![(0usize, cell, items)];
    while let Some((i, cell, items)) = stack.pop() {
        let n = nodes[i];
        if n.is_leaf() {
            leaves.push((i, items.len() as u32, out.len() as u32));
            out.extend(items.iter().map(|&(p, _)| p));
            continue;
        }
        let (bc, ac) = cell.split(n.axis(), n.split());
        let (below, above) = split_items(prims, &n, &cell, items);
        // Below first: the stack pops it first, so leaves come in node (depth-first) order.
        stack.push((n.above_child() as usize, ac, above));
        stack.push((i + 1, bc, below));
    }
    for (i, count, offset) in leaves {
        nodes[i] = KdNode::leaf(count, offset);
    }
    out
}
