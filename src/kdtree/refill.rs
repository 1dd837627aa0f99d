//! Refilling a built tree's leaves with a different primitive set (the sampled-construction step):
//! each primitive descends by the builder's own side rule, so refilling with the primitives the tree
//! was built on reproduces its leaves exactly.

use rayon::prelude::*;

use super::build::Primitives;
use super::node::mark_empty_children;
use super::{KdNode, KdTree};
use crate::geometry::Aabb;

impl KdTree {
    /// Empties the leaves and fills them with `prims`: a primitive enters every leaf its (clipped) box
    /// reaches, with the builder's rule for boxes touching a plane (end at the plane: below; start at
    /// it: above; lying in it: the side the builder chose for that plane).
    pub fn refill<P: Primitives>(&mut self, prims: &P) {
        let n = prims.len() as u32;
        // Leaf ordinal of every leaf node, in node order.
        let mut leaf_of = vec![u32::MAX; self.nodes.len()];
        let mut leaves = 0u32;
        for (i, node) in self.nodes.iter().enumerate() {
            if node.is_leaf() {
                leaf_of[i] = leaves;
                leaves += 1;
            }
        }
        // (leaf ordinal, primitive) pairs, gathered in parallel chunks, then grouped by leaf.
        let mut pairs: Vec<(u32, u32)> = (0..n)
            .into_par_iter()
            .fold(Vec::new, |mut acc, p| {
                self.descend(prims, p, &leaf_of, &mut acc);
                acc
            })
            .reduce(Vec::new, |mut a, mut b| {
                a.append(&mut b);
                a
            });
        pairs.par_sort_unstable();
        let mut counts = vec![0u32; leaves as usize];
        for &(l, _) in &pairs {
            counts[l as usize] += 1;
        }
        let mut offsets = Vec::with_capacity(leaves as usize);
        let mut acc = 0u32;
        for &c in &counts {
            offsets.push(acc);
            acc += c;
        }
        self.prim_indices = pairs.into_iter().map(|(_, p)| p).collect();
        for (i, node) in self.nodes.iter_mut().enumerate() {
            if node.is_leaf() {
                let l = leaf_of[i] as usize;
                *node = KdNode::leaf(counts[l], offsets[l]);
            }
        }
        mark_empty_children(&mut self.nodes);
    }

    /// Pushes (leaf, prim) for every leaf primitive `p` descends to.
    fn descend<P: Primitives>(&self, prims: &P, p: u32, leaf_of: &[u32], out: &mut Vec<(u32, u32)>) {
        let root = self.bounds;
        let Some(b) = prims.clip(p, &root) else { return };
        let mut stack: Vec<(usize, Aabb, Aabb)> = vec![(0, root, b)];
        while let Some((i, cell, b)) = stack.pop() {
            let node = &self.nodes[i];
            if node.is_leaf() {
                out.push((leaf_of[i], p));
                continue;
            }
            let (axis, s) = (node.axis(), node.split());
            let (below, above) = (i + 1, node.above_child() as usize);
            if b.lo[axis] == b.hi[axis] && b.lo[axis] == s {
                stack.push((if node.planar_below() { below } else { above }, cell, b));
                continue;
            }
            let (bc, ac) = cell.split(axis, s);
            if b.hi[axis] <= s {
                stack.push((below, bc, b));
            } else if b.lo[axis] >= s {
                stack.push((above, ac, b));
            } else {
                // Straddling: clip to each child, never dropping it (as the builder does).
                let fb = |c: &Aabb| prims.clip(p, c).unwrap_or_else(|| prims.bounds(p).intersect(*c));
                stack.push((above, ac, fb(&ac)));
                stack.push((below, bc, fb(&bc)));
            }
        }
    }
}
