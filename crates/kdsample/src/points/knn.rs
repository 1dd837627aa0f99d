//! The k nearest points of a query: a depth-first walk, nearer child first, keeping the k best sorted by
//! (reduced distance, index); a node is skipped only when its box is strictly farther than the worst
//! kept (with `eps`, farther than it divided by `(1 + eps)`), so a tie, which the lower index wins, is
//! never skipped.

use super::metric::{Kernel, Space, with_space};
use super::{LEAF, Metric, PointIndex};

/// A query's reusable space: the walk's stack, the best answers so far, the query moved into the box.
#[derive(Default)]
pub struct Scratch {
    stack: Vec<(usize, f64)>,
    best: Vec<(f64, u32)>,
    wrapped: Vec<f64>,
}

impl PointIndex {
    /// The `k` points nearest `q` with a distance below `upper` (infinity: no bound), as (distance,
    /// index), nearest first, ties to the lower index; into `out` (cleared first). Fewer when fewer
    /// points qualify.
    pub fn nearest(&self, q: &[f64], k: usize, m: Metric, upper: f64, out: &mut Vec<(f64, u32)>) {
        self.nearest_with(q, k, m, upper, 0.0, &mut Scratch::default(), out);
    }

    /// [`Self::nearest`] with the walk's space given (reused across queries, no allocation per query)
    /// and an approximation `eps >= 0`: the i-th answer is then at most `(1 + eps)` times farther than
    /// the true i-th nearest (scipy's `eps`); 0 gives the exact answer.
    #[allow(clippy::too_many_arguments)]
    pub fn nearest_with(
        &self,
        q: &[f64],
        k: usize,
        m: Metric,
        upper: f64,
        eps: f64,
        s: &mut Scratch,
        out: &mut Vec<(f64, u32)>,
    ) {
        assert_eq!(q.len(), self.dim, "a query point has {} coordinates, the tree's points {}", q.len(), self.dim);
        out.clear();
        if k == 0 || self.nodes.is_empty() {
            return;
        }
        let ub = m.reduce(upper);
        let f = m.eps_factor(eps);
        let mut wrapped = std::mem::take(&mut s.wrapped);
        self.wrap(q, &mut wrapped);
        with_space!(m, self.dim, self.period.as_deref(), |sp| self.walk(&wrapped, k, sp, ub, f, s));
        s.wrapped = wrapped;
        out.extend(s.best.iter().map(|&(d, i)| (m.distance(d), i)));
    }

    /// Where a descent by `q` ends: the leaf-order position of its leaf's first point. Queries sorted by
    /// it are answered along the tree (neighbours after neighbours, their nodes still in cache).
    pub fn locate(&self, q: &[f64]) -> u32 {
        let mut n = 0;
        while let Some(node) = self.nodes.get(n) {
            if node.axis == LEAF {
                return node.a;
            }
            n = if q[node.axis as usize] < node.split { n + 1 } else { node.right as usize };
        }
        0
    }

    /// The walk of [`Self::nearest_with`] for one space; `s.best` holds the answers.
    fn walk<K: Kernel, const D: usize, const P: bool>(
        &self,
        q: &[f64],
        k: usize,
        sp: Space<'_, K, D, P>,
        ub: f64,
        f: f64,
        s: &mut Scratch,
    ) {
        let dim = self.dim;
        let near_of = |n: usize| {
            let b = &self.boxes[2 * dim * n..2 * dim * (n + 1)];
            sp.box_near(q, &b[..dim], &b[dim..])
        };
        // The best so far, sorted by (reduced distance, index): the last is the worst.
        let best = &mut s.best;
        best.clear();
        let stack = &mut s.stack;
        stack.clear();
        stack.push((0, near_of(0)));
        let mut worst = f64::INFINITY;
        while let Some((n, near)) = stack.pop() {
            if near * f > worst || near >= ub {
                continue;
            }
            let node = self.nodes[n];
            if node.axis == LEAF {
                for j in node.a as usize..node.b as usize {
                    let d = sp.point(q, &self.sorted[j * dim..(j + 1) * dim]);
                    if d >= ub || d > worst {
                        continue;
                    }
                    let kept = (d, self.perm[j]);
                    // (reduced distance, index) order: nearer, or as near with a lower index.
                    let before = |b: &(f64, u32)| b.0 < kept.0 || (b.0 == kept.0 && b.1 < kept.1);
                    if best.len() == k {
                        if before(&best[k - 1]) {
                            continue;
                        }
                        best.pop();
                    }
                    let at = best.partition_point(before);
                    best.insert(at, kept);
                    if best.len() == k {
                        worst = best[k - 1].0;
                    }
                }
                continue;
            }
            let (left, right) = (n + 1, node.right as usize);
            let (first, second) = if q[node.axis as usize] < node.split { (left, right) } else { (right, left) };
            // The far child is pushed first, so the near one is walked first.
            stack.push((second, near_of(second)));
            stack.push((first, near));
        }
    }
}
