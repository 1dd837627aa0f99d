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
    /// Visits the leaves the ray passes through, front to back, calling `leaf(refs, t_best)` with the
    /// leaf's positions in `prim_indices`.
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
        mut leaf: impl FnMut(Range<usize>, &mut f32, &mut C) -> bool,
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
                let (first, second) = if below_first {
                    (node + 1, n.above_child() as usize)
                } else {
                    (n.above_child() as usize, node + 1)
                };
                if t_split.is_nan() {
                    // The ray lies in the plane: both cells hold it.
                    stack[sp] = (second as u32, tmin, tmax);
                    sp += 1;
                    node = first;
                    continue;
                }
                let tol = (t_split.abs() + err[axis]) * TOL;
                if t_split < 0.0 || t_split > tmax + tol {
                    node = first;
                } else if t_split == 0.0 {
                    // The origin is on the plane and the ray leaves into `first`; `second` holds only
                    // the origin itself.
                    if tmin <= 0.0 {
                        stack[sp] = (second as u32, tmin, 0.0);
                        sp += 1;
                    }
                    node = first;
                } else if t_split < tmin - tol {
                    node = second;
                } else {
                    stack[sp] = (second as u32, (t_split - tol).max(tmin), tmax);
                    sp += 1;
                    node = first;
                    tmax = (t_split + tol).min(tmax);
                }
            } else {
                if leaf(self.leaf_range(n), t_best, counters) {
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
