//! The 8-byte k-d tree node, packed as in pbrt-v4's `KdTreeNode`.

/// One node: a split plane (inner) or a primitive range (leaf), in 8 bytes.
///
/// `flags` bits 0-1: axis 0..2, or 3 for a leaf. Inner: bit 2 = planar primitives on the plane went
/// below, bits 3 and 4 = the below / above child is an empty leaf (so traversal can skip it), bits 5..
/// = index of the above child (the below child is the next node). Leaf: bits 2.. =
/// primitive count; `data` = the offset of its primitives in the tree's index array (always an offset, so leaf-ordered primitive data can follow it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct KdNode {
    data: u32,
    flags: u32,
}

const _: () = assert!(std::mem::size_of::<KdNode>() == 8);

/// Largest child index an inner node can hold.
pub const MAX_NODES: usize = (1 << 27) - 1;
const ABOVE_SHIFT: u32 = 5;
const BELOW_EMPTY: u32 = 1 << 3;
const ABOVE_EMPTY: u32 = 1 << 4;

/// Largest primitive count a leaf can hold.
pub const MAX_LEAF_PRIMS: usize = (1 << 30) - 1;

impl KdNode {
    /// The node's two words (data, flags), for saving ([`crate::persist`]).
    pub fn to_bits(self) -> (u32, u32) {
        (self.data, self.flags)
    }

    /// A node from [`Self::to_bits`]'s words (checked as a tree by [`super::KdTree::from_parts`]).
    pub fn from_bits(data: u32, flags: u32) -> Self {
        KdNode { data, flags }
    }

    pub fn inner(axis: usize, split: f32, above: u32, planar_below: bool) -> Self {
        debug_assert!(axis < 3 && (above as usize) <= MAX_NODES);
        KdNode { data: split.to_bits(), flags: axis as u32 | ((planar_below as u32) << 2) | (above << ABOVE_SHIFT) }
    }

    /// A leaf over `count` primitives starting at `offset` in the index array.
    pub fn leaf(count: u32, offset: u32) -> Self {
        KdNode { data: offset, flags: 3 | (count << 2) }
    }

    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.flags & 3 == 3
    }

    #[inline(always)]
    pub fn axis(&self) -> usize {
        (self.flags & 3) as usize
    }

    #[inline(always)]
    pub fn split(&self) -> f32 {
        f32::from_bits(self.data)
    }

    /// Whether primitives lying in the split plane went to the below child.
    #[inline(always)]
    pub fn planar_below(&self) -> bool {
        self.flags & 4 != 0
    }

    #[inline(always)]
    pub fn above_child(&self) -> u32 {
        self.flags >> ABOVE_SHIFT
    }

    /// The inner node with its stored child index replaced (the accelerator's reordering).
    pub(crate) fn with_child(self, child: u32) -> Self {
        debug_assert!(!self.is_leaf() && (child as usize) <= MAX_NODES);
        KdNode { flags: (self.flags & ((1 << ABOVE_SHIFT) - 1)) | (child << ABOVE_SHIFT), ..self }
    }

    /// Whether the below child is an empty leaf (set by [`mark_empty_children`]).
    #[inline(always)]
    pub fn below_empty(&self) -> bool {
        self.flags & BELOW_EMPTY != 0
    }

    /// Whether the above child is an empty leaf (set by [`mark_empty_children`]).
    #[inline(always)]
    pub fn above_empty(&self) -> bool {
        self.flags & ABOVE_EMPTY != 0
    }

    #[inline(always)]
    pub fn prim_count(&self) -> u32 {
        self.flags >> 2
    }

    /// Offset of a leaf's primitives in the index array.
    #[inline(always)]
    pub fn prim_offset(&self) -> u32 {
        self.data
    }

    /// Returns the node with its child index or primitive offset shifted (for merging subtrees).
    pub fn shifted(self, node_base: u32, prim_base: u32) -> Self {
        if self.is_leaf() {
            KdNode { data: self.data + prim_base, ..self }
        } else {
            KdNode { flags: self.flags + (node_base << ABOVE_SHIFT), ..self }
        }
    }
}

/// Where an inner node's children sit in its node array: the walks are written once over this, for the
/// tree's own depth-first order and for the accelerator's cache-line treelets ([`super::trace::layout`]).
pub trait ChildOrder {
    /// The (below, above) children of inner node `n`, which sits at `i`.
    fn children(i: usize, n: &KdNode) -> (usize, usize);
}

/// The tree's order ([`super::KdTree::nodes`]): depth first, the below child right after its parent,
/// the above child at the stored index.
pub struct DepthFirst;

impl ChildOrder for DepthFirst {
    #[inline(always)]
    fn children(i: usize, n: &KdNode) -> (usize, usize) {
        (i + 1, n.above_child() as usize)
    }
}

/// The accelerator's order: the two children side by side, below first, at the stored index (so that
/// a parent and its children can share a cache line wherever the parent sits).
pub struct Paired;

impl ChildOrder for Paired {
    #[inline(always)]
    fn children(_: usize, n: &KdNode) -> (usize, usize) {
        let c = n.above_child() as usize;
        (c, c + 1)
    }
}

/// Sets every inner node's empty-child bits from its children; call after leaves change.
pub fn mark_empty_children(nodes: &mut [KdNode]) {
    let empty = |n: &KdNode| n.is_leaf() && n.prim_count() == 0;
    for i in 0..nodes.len() {
        let n = nodes[i];
        if n.is_leaf() {
            continue;
        }
        let mut flags = n.flags & !(BELOW_EMPTY | ABOVE_EMPTY);
        if empty(&nodes[i + 1]) {
            flags |= BELOW_EMPTY;
        }
        if empty(&nodes[n.above_child() as usize]) {
            flags |= ABOVE_EMPTY;
        }
        nodes[i].flags = flags;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_round_trips_every_field() {
        let n = KdNode::inner(2, -3.5, 123_456, true);
        assert!(!n.is_leaf());
        assert_eq!((n.axis(), n.split(), n.above_child(), n.planar_below()), (2, -3.5, 123_456, true));
        let s = n.shifted(10, 99);
        assert_eq!(s.above_child(), 123_466);
        let mut tree = [KdNode::inner(0, 1.0, 2, false), KdNode::leaf(0, 0), KdNode::leaf(3, 0)];
        mark_empty_children(&mut tree);
        assert!(tree[0].below_empty() && !tree[0].above_empty());
        assert_eq!((tree[0].above_child(), tree[0].split(), tree[0].axis()), (2, 1.0, 0));
        let l = KdNode::leaf(7, 42);
        assert!(l.is_leaf());
        assert_eq!((l.prim_count(), l.prim_offset()), (7, 42));
        assert_eq!(l.shifted(5, 8).prim_offset(), 50);
    }
}
