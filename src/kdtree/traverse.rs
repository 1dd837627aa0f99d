//! Front-to-back traversal of the k-d tree: pbrt's stack traversal, made robust. It knows nothing
//! of the primitives; the caller's leaf function tests them (see `query.rs` for triangles).

use std::mem::MaybeUninit;

use super::{KdNode, KdTree};
use crate::geometry::{Aabb, Ray};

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

/// What traversal does at a leaf: `leaf(data, count, t_best, counters)` with the leaf's offset and
/// primitive count; returning true ends the walk. Closures implement it; the queries use structs
/// whose `#[inline(always)]` method is sure to be inlined into the traversal loop (a closure's body
/// may be left out of line, and then also misses the caller's `#[target_feature]`s).
pub trait LeafVisitor<C> {
    fn leaf(&mut self, data: usize, count: usize, t_best: &mut f32, counters: &mut C) -> bool;
}

impl<C, F: FnMut(usize, usize, &mut f32, &mut C) -> bool> LeafVisitor<C> for F {
    #[inline(always)]
    fn leaf(&mut self, data: usize, count: usize, t_best: &mut f32, counters: &mut C) -> bool {
        self(data, count, t_best, counters)
    }
}

const STACK: usize = 64;
/// Relative slack on plane distances: a cell the ray passes within rounding error of is visited.
const TOL: f32 = 4.0 * f32::EPSILON;

/// The traversal stack: (node, t_min, t_max) of cells still to visit.
///
/// Left uninitialised: zeroing 768 bytes per ray cost about 4% of shadow-ray throughput on the dragon
/// (`examples/trace_prof.rs`, 2.05 vs 2.13 Mrays/s).
struct Stack([MaybeUninit<(u32, f32, f32)>; STACK]);

impl Stack {
    #[inline(always)]
    fn new() -> Self {
        Stack([MaybeUninit::uninit(); STACK])
    }

    /// Writes slot `i` (bounds-checked: a too-deep tree panics instead of overflowing).
    #[inline(always)]
    fn set(&mut self, i: usize, node: usize, t0: f32, t1: f32) {
        self.0[i] = MaybeUninit::new((node as u32, t0, t1));
    }

    /// Reads slot `i`, which the caller wrote with `set` before.
    #[inline(always)]
    fn get(&self, i: usize) -> (usize, f32, f32) {
        // SAFETY: `traverse` keeps `sp` equal to the number of slots written since the walk began, and
        // only calls `get(sp)` after decrementing `sp` from a value > 0, so slot `sp` was written by
        // `set(sp, ..)` earlier in the same walk and holds an initialised tuple of plain numbers.
        let (n, t0, t1) = unsafe { self.0[i].assume_init() };
        (n as usize, t0, t1)
    }
}

impl KdTree {
    /// Visits the leaves the ray passes through, front to back, calling `leaf(offset, count, t_best)`
    /// with each leaf's range in `prim_indices`; see [`traverse_nodes`].
    #[inline(always)]
    pub fn traverse<C: Counters>(
        &self,
        ray: &Ray,
        t_best: &mut f32,
        counters: &mut C,
        leaf: impl FnMut(usize, usize, &mut f32, &mut C) -> bool,
    ) {
        traverse_nodes(&self.nodes, &self.bounds, ray, t_best, counters, leaf)
    }
}

/// Visits the leaves of the tree `nodes` (root cell `bounds`) that the ray passes through, front to
/// back, calling `leaf(data, count, t_best)` with each leaf's offset and primitive count. Stops when
/// `leaf` returns true or when every remaining cell starts beyond `*t_best`.
///
/// The near child of each split is fixed per ray by the sign of the direction on its axis (the sign
/// bit, so that -0 goes with its reciprocal -inf), and the parameter ranges decide which children to
/// visit. Robust by construction: a ray lying in a split plane (`t_split` NaN) visits both children
/// over the whole range, an axis-parallel ray off the plane (`t_split` infinite) only its own side,
/// and a plane distance within rounding error of the cell's range visits both children.
#[inline(always)]
pub fn traverse_nodes<C: Counters>(
    nodes: &[KdNode],
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    mut leaf: impl LeafVisitor<C>,
) {
    let Some((t0, t1)) = bounds.clip_ray(ray) else { return };
    // Plain arrays: indexing a glam vector by a run-time axis compiles to a branch per access.
    let inv_v = ray.dir.recip();
    let (inv, origin) = (inv_v.to_array(), ray.origin.to_array());
    // The origin's share of a plane distance's rounding error, largest over the axes the ray is not
    // parallel to (on those, t_split is infinite or NaN and needs no tolerance).
    let err = (ray.origin.abs() * inv_v.abs()).to_array();
    let err = (0..3).fold(0.0f32, |m, a| if inv[a].is_finite() && err[a] > m { err[a] } else { m });
    // 1 where the ray runs toward -axis (sign bit, so -0 goes with its reciprocal -inf): then the
    // above child is the near one.
    let neg = ray.dir.to_array().map(|d| d.is_sign_negative() as u32);
    let mut stack = Stack::new();
    let mut sp = 0;
    let (mut node, mut tmin, mut tmax) = (0usize, t0, t1);
    // Pops the next cell to visit, skipping cells that start beyond the closest hit so far (only a
    // leaf lowers `t_best`, so descending needs no such check); returns when none is left.
    macro_rules! pop_or_return {
        () => {
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                (node, tmin, tmax) = stack.get(sp);
                if tmin <= *t_best {
                    break;
                }
            }
        };
    }
    loop {
        // The rounding bound of any plane distance that matters in this cell: those within the range
        // [tmin, tmax] (or within `tol` of it) have |t_split| <= max(|tmin|, |tmax|) + tol, and their
        // error is below `TOL` of that. It depends only on the range, not on the node, so it is
        // computed while the node loads.
        let tol = (max_or_second(tmin.abs(), tmax.abs()) + err) * TOL;
        let (lo, hi) = (tmin - tol, tmax + tol);
        let n = nodes[node];
        counters.node();
        if n.is_leaf() {
            if leaf.leaf(n.prim_offset() as usize, n.prim_count() as usize, t_best, counters) {
                return;
            }
            pop_or_return!();
            continue;
        }
        let axis = n.axis();
        let t_split = (n.split() - origin[axis]) * inv[axis];
        let ng = neg[axis];
        let (below, above) = (node + 1, n.above_child() as usize);
        let (near, far) = if ng != 0 { (above, below) } else { (below, above) };
        let (near_empty, far_empty) = n.empty_children_ordered(ng);
        // Comparisons with a NaN t_split are false: a ray in the plane visits both children, over
        // the whole range (the min / max below then return their second operand).
        let visit_near = !(t_split < lo) && !near_empty;
        let visit_far = !(t_split > hi) && !far_empty;
        // Branches, not selects: a predicted branch lets the next node's load start before t_split
        // is known (conditional moves made the loop a third slower).
        if visit_near {
            if visit_far {
                stack.set(sp, far, max_or_second(t_split - tol, tmin), tmax);
                sp += 1;
            }
            node = near;
            tmax = min_or_second(t_split + tol, tmax);
        } else if visit_far {
            node = far;
            tmin = max_or_second(t_split - tol, tmin);
        } else {
            pop_or_return!();
        }
    }
}

/// `min(a, b)`, or `b` when either is NaN (one `minss`).
#[inline(always)]
fn min_or_second(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// `max(a, b)`, or `b` when either is NaN (one `maxss`).
#[inline(always)]
fn max_or_second(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// The previous traversal (origin-side child order), kept for A/B measurement. Visits the leaves of the tree `nodes` (root cell `bounds`) that the ray passes through, front to
/// back, calling `leaf(data, count, t_best)` with each leaf's offset and primitive count. Stops when
/// `leaf` returns true or when every remaining cell starts beyond `*t_best`.
///
/// Robust by construction: rays parallel to a split plane (including lying in it) visit the correct
/// side(s); plane distances within rounding error of a cell's range visit both children.
#[inline(always)]
pub fn traverse_nodes_legacy<C: Counters>(
    nodes: &[KdNode],
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    mut leaf: impl LeafVisitor<C>,
) {
    let Some((t0, t1)) = bounds.clip_ray(ray) else { return };
    // Plain arrays: indexing a glam vector by a run-time axis compiles to a branch per access.
    let inv_v = ray.dir.recip();
    let err = (ray.origin.abs() * inv_v.abs()).to_array();
    let (inv, origin, dir) = (inv_v.to_array(), ray.origin.to_array(), ray.dir.to_array());
    let mut stack = Stack::new();
    let mut sp = 0;
    let (mut node, mut tmin, mut tmax) = (0usize, t0, t1);
    // Pops the next cell to visit, skipping cells that start beyond the closest hit so far (only a
    // leaf lowers `t_best`, so descending needs no such check); returns when none is left.
    macro_rules! pop_or_return {
        () => {
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                (node, tmin, tmax) = stack.get(sp);
                if tmin <= *t_best {
                    break;
                }
            }
        };
    }
    loop {
        let n = &nodes[node];
        counters.node();
        if !n.is_leaf() {
            let axis = n.axis();
            let split = n.split();
            let o = origin[axis];
            let t_split = (split - o) * inv[axis];
            let below_first = o < split || (o == split && dir[axis] <= 0.0);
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
                    stack.set(sp, second, second_start, second_end);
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
                (false, false) => pop_or_return!(),
            }
        } else {
            if leaf.leaf(n.prim_offset() as usize, n.prim_count() as usize, t_best, counters) {
                return;
            }
            pop_or_return!();
        }
    }
}
