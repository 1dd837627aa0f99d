//! Where the accelerator's nodes sit in memory. The default is the tree's own depth-first order
//! ([`NodeOrder::Tree`]): the below child right after its parent, so the walk's predicted step below
//! needs no loaded index. The other orders lay the nodes out as [`Paired`](crate::kdtree::node::Paired) children (both at a stored
//! index), either in cache-line treelets (each 64- or 128-byte unit holds sibling pairs filled breadth
//! first from a subtree's top, the children of its bottom nodes in units of their own, which follow
//! depth first) or depth first. Treelets touch fewer lines per ray, but every step then waits on the
//! parent's child index before it can load a child, and on the 2-vCPU EPYC that costs more than the
//! lines save (docs/PERFORMANCE.md, "Node order"); they stay selectable (`$KDSAMPLE_LAYOUT`) for
//! machines whose misses cost more. Every order answers bit for bit alike.

use std::collections::VecDeque;

use crate::kdtree::KdNode;
use crate::kdtree::node::{ChildOrder, DepthFirst};

/// Evaluates `$body` with the type `$O` naming the child rule of node order `$order`: the tree's
/// order keeps the below child next to its parent ([`DepthFirst`]), every other order pairs siblings
/// ([`crate::kdtree::node::Paired`]). The one place an order turns into a walk's type parameter.
macro_rules! with_child_rule {
    ($order:expr, $O:ident => $body:expr) => {
        match $order {
            $crate::kdtree::layout::NodeOrder::Tree => {
                type $O = $crate::kdtree::node::DepthFirst;
                $body
            }
            _ => {
                type $O = $crate::kdtree::node::Paired;
                $body
            }
        }
    };
}
pub(crate) use with_child_rule;

/// Nodes per 64-byte cache line.
const LINE: usize = 64 / std::mem::size_of::<KdNode>();

/// How the accelerator orders its [`Paired`](crate::kdtree::node::Paired) nodes. Every order answers
/// bit for bit alike; they differ in cache lines touched per ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NodeOrder {
    /// The tree's own order: depth first, the below child right after its parent (no load waits on
    /// a child index on the way below).
    Tree,
    /// Sibling pairs packed into cache-line treelets.
    Treelets,
    /// Sibling pairs packed into treelets of two lines (128 bytes, the unit many L2 prefetchers fetch
    /// together): three levels per unit where one line holds two.
    Treelets128,
    /// Sibling pairs in depth-first order: the pairs of a path are spread as in the tree's own order.
    DepthFirst,
}

impl NodeOrder {
    pub const ALL: [NodeOrder; 4] =
        [NodeOrder::Tree, NodeOrder::Treelets, NodeOrder::Treelets128, NodeOrder::DepthFirst];

    /// The default: `$KDSAMPLE_LAYOUT` (`tree`, `treelets`, `treelets128`, `depth-first`) when set,
    /// else the tree's order, which measured fastest (docs/PERFORMANCE.md, "Node order").
    pub fn best() -> NodeOrder {
        let forced = std::env::var("KDSAMPLE_LAYOUT").ok();
        NodeOrder::ALL.into_iter().find(|o| forced.as_deref() == Some(o.name())).unwrap_or(NodeOrder::Tree)
    }

    pub fn name(self) -> &'static str {
        match self {
            NodeOrder::Tree => "tree",
            NodeOrder::Treelets => "treelets",
            NodeOrder::Treelets128 => "treelets128",
            NodeOrder::DepthFirst => "depth-first",
        }
    }
}

/// Items whose first sits at the start of a 128-byte block (two cache lines; a `Vec` only promises
/// the item's own alignment): the line a treelet or a leaf record was packed for is the line the CPU
/// loads.
#[derive(Debug)]
pub struct Aligned<T> {
    buf: Vec<T>,
    start: usize,
}

impl<T: Copy> Aligned<T> {
    /// Copies `items` into a buffer where `items[0]` starts a 128-byte block (`pad` fills before it).
    pub fn new(items: &[T], pad: T) -> Self {
        let size = std::mem::size_of::<T>().max(1);
        let mut buf = Vec::with_capacity(items.len() + 128 / size);
        let addr = buf.as_ptr() as usize;
        let start = ((128 - addr % 128) % 128 / size).min(128 / size);
        buf.extend(std::iter::repeat_n(pad, start));
        buf.extend_from_slice(items);
        Aligned { buf, start }
    }

    #[inline(always)]
    pub fn as_slice(&self) -> &[T] {
        &self.buf[self.start..]
    }
}

impl<T: Copy> Clone for Aligned<T> {
    fn clone(&self) -> Self {
        match self.buf.first() {
            Some(&pad) => Aligned::new(self.as_slice(), pad),
            None => Aligned { buf: Vec::new(), start: 0 },
        }
    }
}

/// The tree `dfs` (the tree's depth-first order, root at 0) in `order` ([`Paired`](crate::kdtree::node::Paired) form for all but
/// [`NodeOrder::Tree`]), and for each old index its new one (inner nodes' children re-pointed;
/// leaves keep their data).
pub fn reorder(dfs: &[KdNode], order: NodeOrder) -> (Vec<KdNode>, Vec<u32>) {
    if order == NodeOrder::Tree {
        return (dfs.to_vec(), (0..dfs.len() as u32).collect());
    }
    let mut new_of = vec![u32::MAX; dfs.len()];
    if dfs.is_empty() {
        return (Vec::new(), new_of);
    }
    // Slot 0 the root, slot 1 unused, so that every pair starts at an even slot and never straddles
    // two lines.
    let mut out = vec![dfs[0], KdNode::leaf(0, 0)];
    new_of[0] = 0;
    // Gives the children of old inner node `old` a pair at the end of `out`.
    let place = |out: &mut Vec<KdNode>, new_of: &mut [u32], old: usize| -> (usize, usize) {
        let at = new_of[old] as usize;
        let (b, a) = DepthFirst::children(old, &dfs[old]);
        let c = out.len();
        out.extend([dfs[b], dfs[a]]);
        (new_of[b], new_of[a]) = (c as u32, c as u32 + 1);
        out[at] = out[at].with_child(c as u32);
        (b, a)
    };
    match order {
        NodeOrder::Tree => unreachable!("returned above"),
        NodeOrder::DepthFirst => {
            let mut stack = vec![0usize];
            while let Some(old) = stack.pop() {
                if dfs[old].is_leaf() {
                    continue;
                }
                let (b, a) = place(&mut out, &mut new_of, old);
                stack.extend([a, b]);
            }
        }
        NodeOrder::Treelets | NodeOrder::Treelets128 => {
            let unit = if order == NodeOrder::Treelets { LINE } else { 2 * LINE };
            // Treelet tops: old inner nodes whose children still need a place, taken depth first.
            let mut tops = vec![0usize];
            let mut level = VecDeque::new();
            while let Some(top) = tops.pop() {
                if dfs[top].is_leaf() {
                    continue;
                }
                // A treelet shares the current line when that has room for two pairs or more; else it
                // starts the next (one pair alone would cost a line for one level).
                if unit - out.len() % unit == 2 {
                    out.extend([KdNode::leaf(0, 0); 2]);
                }
                level.clear();
                level.push_back(top);
                let mut placed = false;
                while let Some(old) = level.pop_front() {
                    if placed && out.len() % unit == 0 {
                        level.push_front(old); // the line is full: the treelet ends here
                        break;
                    }
                    let (b, a) = place(&mut out, &mut new_of, old);
                    placed = true;
                    level.extend([b, a].into_iter().filter(|&c| !dfs[c].is_leaf()));
                }
                // The rest of the frontier starts treelets of its own, in depth-first order.
                tops.extend(level.drain(..).rev());
            }
        }
    }
    (out, new_of)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kdtree::node::Paired;

    /// A complete depth-first tree of `depth` levels of inner nodes, leaves numbered left to right.
    fn complete(depth: u32) -> Vec<KdNode> {
        fn emit(out: &mut Vec<KdNode>, d: u32, leaf: &mut u32) {
            if d == 0 {
                out.push(KdNode::leaf(1, *leaf));
                *leaf += 1;
                return;
            }
            let at = out.len();
            out.push(KdNode::inner((d % 3) as usize, d as f32, 0, false));
            emit(out, d - 1, leaf);
            out[at] = out[at].with_child(out.len() as u32);
            emit(out, d - 1, leaf);
        }
        let mut out = Vec::new();
        emit(&mut out, depth, &mut 0);
        out
    }

    /// The leaves' data in left-to-right order under the child rule `O`.
    fn leaves<O: ChildOrder>(nodes: &[KdNode]) -> Vec<(u32, f32)> {
        let mut out = Vec::new();
        let mut stack = vec![(0usize, f32::NAN)];
        while let Some((i, s)) = stack.pop() {
            let n = nodes[i];
            if n.is_leaf() {
                out.push((n.prim_offset(), s));
            } else {
                let (b, a) = O::children(i, &n);
                stack.extend([(a, n.split()), (b, n.split())]);
            }
        }
        out
    }

    #[test]
    fn every_order_keeps_the_tree_and_pairs_never_straddle_a_line() {
        let dfs = complete(9);
        assert_eq!(reorder(&dfs, NodeOrder::Tree).0, dfs);
        for order in NodeOrder::ALL.into_iter().filter(|&o| o != NodeOrder::Tree) {
            let (nodes, new_of) = reorder(&dfs, order);
            assert_eq!(leaves::<Paired>(&nodes), leaves::<DepthFirst>(&dfs), "{order:?}");
            for (old, &new) in new_of.iter().enumerate() {
                assert_eq!(nodes[new as usize], if dfs[old].is_leaf() { dfs[old] } else { nodes[new as usize] });
                assert_eq!(nodes[new as usize].is_leaf(), dfs[old].is_leaf());
            }
            for n in nodes.iter().filter(|n| !n.is_leaf()) {
                assert_eq!(n.above_child() % 2, 0, "{order:?}: a pair at an odd slot");
            }
        }
    }

    #[test]
    fn treelets_take_fewer_lines_per_path_than_depth_first_pairs() {
        let dfs = complete(12);
        // Distinct lines on every root-to-leaf path, summed.
        let lines = |nodes: &[KdNode]| {
            let mut total = 0;
            let mut stack = vec![(0usize, vec![0usize])];
            while let Some((i, path)) = stack.pop() {
                let n = nodes[i];
                if n.is_leaf() {
                    let mut l: Vec<usize> = path.iter().map(|&p| p / LINE).collect();
                    l.dedup();
                    total += l.len();
                    continue;
                }
                let (b, a) = Paired::children(i, &n);
                for c in [b, a] {
                    let mut p = path.clone();
                    p.push(c);
                    stack.push((c, p));
                }
            }
            total
        };
        let (t, _) = reorder(&dfs, NodeOrder::Treelets);
        let (d, _) = reorder(&dfs, NodeOrder::DepthFirst);
        // 13 levels: about 2.2 levels per line in treelets (a pair, its two child pairs, one more).
        assert!(lines(&t) * 10 < lines(&d) * 9, "treelets {} lines, depth-first pairs {}", lines(&t), lines(&d));
    }

    #[test]
    fn aligned_items_start_on_a_cache_line() {
        let dfs = complete(4);
        for _ in 0..8 {
            let l = Aligned::new(&dfs, KdNode::leaf(0, 0));
            assert_eq!(l.as_slice().as_ptr() as usize % 128, 0);
            assert_eq!(l.as_slice(), &dfs[..]);
            assert_eq!(l.clone().as_slice().as_ptr() as usize % 128, 0);
        }
    }
}
