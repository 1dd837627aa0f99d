//! The accelerator's leaves, each one record in one run of memory: its cell, its six ropes and its
//! triangle count in one 64-byte line, then its lane block (the triangles, strided SoA, see
//! [`crate::geometry::wide`]) and the primitive of each lane. A walk entering a leaf, from a rope or
//! from its parent, finds all of it at one address, which it can ask for before it needs it; where
//! the cell, the lanes and the lanes' primitives lay in three arrays, entering a leaf was three
//! misses (docs/PERFORMANCE.md). A rope that leads straight to a leaf holds the leaf's record address
//! ([`LEAF_BIT`]), so the walk skips the leaf's node too.

use glam::Vec3;

use super::layout::Aligned;
use super::ropes::{Cell, CellWords, NONE, RopeCells, each_leaf_cell, prefetch};
use crate::geometry::Aabb;
use crate::geometry::wide::push_lane_block;
use crate::kdtree::node::ChildOrder;
use crate::kdtree::{KdNode, KdTree};

/// Words of a record (one cache line, a leaf's [`CellWords`] with its own offset as the data).
const RECORD: usize = 16;
/// A rope with this bit leads to the leaf whose record starts at the low bits; without, to a node.
pub(crate) const LEAF_BIT: u32 = 1 << 31;

/// Every leaf's record, lanes and lane primitives, in the tree's leaf order; a leaf node's data is
/// the offset of its record here (in words).
#[derive(Clone, Debug)]
pub(crate) struct LeafRecords {
    words: Aligned<u32>,
}

impl LeafRecords {
    /// Lays out the leaves of `tree` over `tris`, returning the records (ropes not yet set: see
    /// [`Self::set_ropes`]) and the tree's nodes with each leaf's data its record's offset.
    pub fn lay_out(tree: &KdTree, tris: &[[Vec3; 3]]) -> (Vec<u32>, Vec<KdNode>) {
        let mut words = Vec::new();
        let mut lanes = Vec::new();
        let mut nodes = tree.nodes.clone();
        for node in nodes.iter_mut().filter(|n| n.is_leaf()) {
            let prims = tree.leaf_prims(node);
            let at = words.len();
            assert!(at < LEAF_BIT as usize, "leaf records fit in 31 bits");
            *node = KdNode::leaf(node.prim_count(), at as u32);
            words.resize(at + RECORD, 0);
            lanes.clear();
            let t: Vec<[Vec3; 3]> = prims.iter().map(|&p| tris[p as usize]).collect();
            let stride = push_lane_block(&t, &mut lanes);
            words.extend(lanes.iter().map(|x| x.to_bits()));
            words.extend(prims.iter().copied().chain(std::iter::repeat(u32::MAX)).take(stride));
        }
        (words, nodes)
    }

    /// Writes each leaf's cell and ropes into its record: `nodes` are the accelerator's (children as `O` says),
    /// a leaf's data its record's offset in `words`.
    pub fn set_ropes<O: ChildOrder>(mut words: Vec<u32>, nodes: &[KdNode], bounds: &Aabb) -> Self {
        // A rope to a leaf holds the leaf's record; one to an inner node (a face with several leaves
        // behind it) the node, from which the walk goes down.
        let target = |r: u32| match nodes.get(r as usize) {
            Some(n) if n.is_leaf() => LEAF_BIT | n.prim_offset(),
            _ => r,
        };
        each_leaf_cell::<O>(nodes, bounds, |_, n, lo, hi, rope| {
            let at = n.prim_offset() as usize;
            let rope = rope.map(|r| if r == NONE { NONE } else { target(r) });
            words[at..at + RECORD].copy_from_slice(&Cell::words(lo, hi, rope, at as u32, n.prim_count()));
        });
        LeafRecords { words: Aligned::new(&words, 0) }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.words.as_slice().len() * 4
    }

    /// The lane block of the leaf whose record is at `at` (`count` triangles), its stride and its
    /// lanes' primitives.
    #[inline(always)]
    pub fn block(&self, at: usize, count: usize) -> (&[f32], usize, &[u32]) {
        let stride = count.div_ceil(4) * 4;
        let lanes = at + RECORD;
        let w = self.words.as_slice();
        (bytemuck::cast_slice(&w[lanes..lanes + 9 * stride]), stride, &w[lanes + 9 * stride..lanes + 10 * stride])
    }
}

impl RopeCells for LeafRecords {
    #[inline(always)]
    fn covers(&self, _: &[KdNode]) -> bool {
        true // made with the nodes, in `TriangleAccel::new`
    }
    #[inline(always)]
    fn key(&self, _: usize, n: &KdNode) -> usize {
        n.prim_offset() as usize
    }
    #[inline(always)]
    fn cell(&self, at: usize) -> Cell<'_> {
        let w: &CellWords = self.words.as_slice()[at..at + RECORD].try_into().expect("a whole record");
        Cell(w)
    }
    #[inline(always)]
    fn leaf_key(&self, rope: u32) -> Option<usize> {
        (rope != NONE && rope & LEAF_BIT != 0).then_some((rope & !LEAF_BIT) as usize)
    }
    #[inline(always)]
    fn prefetch(&self, nodes: &[KdNode], rope: u32) {
        if rope != NONE && rope & LEAF_BIT != 0 {
            // The record and the start of its lanes: the next two lines.
            let p = self.words.as_slice().as_ptr().wrapping_add((rope & !LEAF_BIT) as usize);
            prefetch(p);
            prefetch(p.wrapping_add(RECORD));
        } else {
            prefetch(nodes.as_ptr().wrapping_add(rope as usize));
        }
    }
}
