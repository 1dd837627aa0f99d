//! Front-to-back traversal of the k-d tree: pbrt's stack traversal, made robust. It knows nothing
//! of the primitives; the caller's leaf function tests them (see `query.rs` for triangles).

use std::ops::Range;

use super::KdTree;
use crate::geometry::Ray;

/// Traversal counters; the no-op implementation compiles away, so uncounted queries pay nothing.
pub trait Counters {
    fn node(&mut self);
    fn tests(&mut self, n: usize);
}

/// Counts nothing.
pub struct NoCounters;

impl Counters for NoCounters {
    #[inline(always)]
    fn node(&mut self) {}
    #[inline(always)]
    fn tests(&mut self, _: usize) {}
}

/// Nodes visited and primitives tested, summed over the rays traced with it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCounters {
    pub nodes: u64,
    pub tests: u64,
}

impl Counters for RayCounters {
    #[inline(always)]
    fn node(&mut self) {
        self.nodes += 1;
    }
    #[inline(always)]
    fn tests(&mut self, n: usize) {
        self.tests += n as u64;
    }
}

impl std::ops::AddAssign for RayCounters {
    fn add_assign(&mut self, o: Self) {
        self.nodes += o.nodes;
        self.tests += o.tests;
    }
}

const STACK: usize = 64;
/// Relative slack on plane distances: a cell the ray passes within rounding error of is visited.
const TOL: f32 = 4.0 * f32::EPSILON;

impl KdTree {
    /// Visits the leaves the ray passes through, front to back, calling `leaf(node, refs, t_best)` with
    /// the leaf's node index and its positions in `prim_indices`.
    /// Stops when `leaf` returns true or when every remaining cell starts beyond `*t_best`.
    ///
    /// Robust by construction: rays parallel to a split plane (including lying in it) visit the
    /// correct side(s); plane distances within rounding error of a cell's range visit both children.
    #[inline(always)]
    pub fn traverse<C: Counters>(
        &self,
        ray: &Ray,
        t_best: &mut f32,
        counters: &mut C,
        mut leaf: impl FnMut(usize, Range<usize>, &mut f32, &mut C) -> bool,
    ) {
        let Some((t0, t1)) = self.bounds.clip_ray(ray) else { return };
        let inv = ray.dir.recip();
        let err = ray.origin.abs() * inv.abs();
        let mut stack = [(0u32, 0f32, 0f32); STACK];
        let mut sp = 0;
        let (mut node, mut tmin, mut tmax) = (0usize, t0, t1);
        let nodes = &self.nodes[..];
        loop {
            if *t_best < tmin {
                // Everything left starts beyond the closest hit so far.
                if sp == 0 {
                    return;
                }
                sp -= 1;
                (node, tmin, tmax) = (stack[sp].0 as usize, stack[sp].1, stack[sp].2);
                continue;
            }
            let n = &nodes[node];
            counters.node();
            if !n.is_leaf() {
                let axis = n.axis();
                let split = n.split();
                let o = ray.origin[axis];
                let t_split = (split - o) * inv[axis];
                let below_first = o < split || (o == split && ray.dir[axis] <= 0.0);
                let (above, below) = (n.above_child() as usize, node + 1);
                let (first, second, first_empty, second_empty) = if below_first {
                    (below, above, n.below_empty(), n.above_empty())
                } else {
                    (above, below, n.above_empty(), n.below_empty())
                };
                // Which children to visit, and over which parameter ranges.
                let tol = (t_split.abs() + err[axis]) * TOL;
                let (visit_first, visit_second, first_end, second_start) = if t_split.is_nan() {
                    (true, true, tmax, tmin) // the ray lies in the plane: both cells hold it
                } else if t_split < 0.0 || t_split > tmax + tol {
                    (true, false, tmax, tmin)
                } else if t_split == 0.0 {
                    // The origin is on the plane and the ray leaves into `first`; `second` holds only
                    // the origin itself.
                    (true, tmin <= 0.0, tmax, tmin)
                } else if t_split < tmin - tol {
                    (false, true, tmax, tmin)
                } else {
                    (true, true, (t_split + tol).min(tmax), (t_split - tol).max(tmin))
                };
                let visit_first = visit_first && !first_empty;
                let visit_second = visit_second && !second_empty;
                match (visit_first, visit_second) {
                    (true, true) => {
                        let second_end = if t_split == 0.0 { 0.0 } else { tmax };
                        stack[sp] = (second as u32, second_start, second_end);
                        sp += 1;
                        node = first;
                        tmax = first_end;
                    }
                    (true, false) => {
                        node = first;
                        tmax = first_end;
                    }
                    (false, true) => {
                        node = second;
                        tmin = second_start;
                        if t_split == 0.0 {
                            tmax = 0.0;
                        }
                    }
                    (false, false) => {
                        if sp == 0 {
                            return;
                        }
                        sp -= 1;
                        (node, tmin, tmax) = (stack[sp].0 as usize, stack[sp].1, stack[sp].2);
                    }
                }
            } else {
                if leaf(node, self.leaf_range(n), t_best, counters) {
                    return;
                }
                if sp == 0 {
                    return;
                }
                sp -= 1;
                (node, tmin, tmax) = (stack[sp].0 as usize, stack[sp].1, stack[sp].2);
            }
        }
    }
}
