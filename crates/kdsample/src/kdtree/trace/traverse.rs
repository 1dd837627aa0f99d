//! Front-to-back traversal of the k-d tree: pbrt's stack traversal, made robust. It knows nothing
//! of the primitives; the caller's leaf function tests them (see `query.rs` for triangles).

use std::mem::MaybeUninit;

use crate::geometry::{Aabb, Ray};
use crate::kdtree::node::{ChildOrder, DepthFirst};
use crate::kdtree::{KdNode, KdTree};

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
pub(crate) const TOL: f32 = 4.0 * f32::EPSILON;

/// The traversal stack: (node, t_min, t_max) of cells still to visit.
///
/// Left uninitialised: zeroing 768 bytes per ray cost about 4% of shadow-ray throughput on the dragon
/// (`crates/kdsample-cli/examples/trace_prof.rs`, 2.05 vs 2.13 Mrays/s).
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
/// Robust by construction: rays parallel to a split plane visit the side they are on (both when they
/// lie in it); plane distances within rounding error of a cell's range visit both children.
#[inline(always)]
pub fn traverse_nodes<C: Counters>(
    nodes: &[KdNode],
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    leaf: impl LeafVisitor<C>,
) {
    traverse_in::<DepthFirst, C>(nodes, bounds, ray, t_best, counters, leaf)
}

/// [`traverse_nodes`] over nodes whose children sit as `O` says.
#[inline(always)]
pub(crate) fn traverse_in<O: ChildOrder, C: Counters>(
    nodes: &[KdNode],
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    leaf: impl LeafVisitor<C>,
) {
    let mut unused = 0;
    traverse_tracked::<false, O, C>(nodes, bounds, ray, t_best, counters, leaf, &mut unused)
}

/// Per-ray constants of a walk: the ray's range in the root cell, reciprocal direction, sign bits
/// and the rounding slack `tol` on plane distances.
#[derive(Clone, Copy)]
pub(crate) struct RaySetup {
    pub t0: f32,
    pub t1: f32,
    pub tol: f32,
    pub inv: [f32; 3],
    pub origin: [f32; 3],
    pub neg: [bool; 3],
    /// `neg` as bits 0-2, kept in a register: the near child's index then waits on a shift, not on a
    /// second load indexed by the node's axis.
    pub neg_bits: u32,
}

impl RaySetup {
    /// The ray's constants, or `None` when it misses the root cell `bounds`.
    #[inline(always)]
    pub fn new(bounds: &Aabb, ray: &Ray) -> Option<Self> {
        // Plain arrays: indexing a glam vector by a run-time axis compiles to a branch per access.
        let inv_v = ray.dir.recip();
        // The root cell along the whole line first, clipped to the ray's range below, after the entry
        // is widened (see the end).
        let line = Ray { t_min: f32::NEG_INFINITY, t_max: f32::INFINITY, ..*ray };
        let (enter, leave) = bounds.clip_ray_inv(&line, inv_v)?;
        let (t0, t1) = (enter.max(ray.t_min), leave.min(ray.t_max));
        // The rounding bound of every plane distance that matters: those inside the clipped range
        // [t0, t1] (or within `tol` of it) have |t_split| <= max(|t0|, |t1|) + tol, and their error is
        // below `TOL` of that plus the origin's share |o| / |d|, largest over the axes the ray is not
        // parallel to (on those t_split is infinite or NaN and needs none). One constant per ray instead
        // of a bound per node measured 3-4% faster (examples/trace_prof.rs, dragon).
        let err = (ray.origin.abs() * inv_v.abs()).to_array();
        let err = (0..3).fold(0.0f32, |m, a| if inv_v[a].is_finite() && err[a] > m { err[a] } else { m });
        let tol = (max_or_second(t0.abs(), t1.abs()) + err) * TOL;
        // The root cell's entry gets the slack every split plane gets: a hit on the box's boundary
        // (every face of a mesh's bounding box, often a split plane's edge or vertex too) is rounded by
        // the watertight test as often below the entry `t` as computed here as above it. Unwidened, a
        // ray entering at a vertex found the hit of the first leaf an ulp below `t0`; every other
        // cell then started at `t0`, beyond that hit, and was skipped with the other triangles at the
        // vertex, whose rounded `t` could be an ulp lower still (brute force's answer); and a ray
        // whose `t_max` was such a hit's `t` missed the root cell altogether (any hit: false). The
        // ray's own `t_min` needs none: no hit is below it.
        let t0 = (enter - tol).max(ray.t_min);
        if t0 > t1 {
            return None;
        }
        // The child a ray meets first is fixed per axis by its direction's sign: `below` when it moves
        // up the axis. A sign bit, not `> 0`, so that a ray parallel to the plane (`dir` = +-0, `inv` =
        // +-inf) gets a `t_split` of the matching infinity: +inf (never reaches the plane) on the near
        // side, -inf on the far side, NaN in the plane (every comparison false: both children). This
        // leaves two data-dependent branches per node where testing the origin's side took four, and
        // measured 4% (primary), 9% (shadow) and 20% (bounce) faster on the dragon
        // (`crates/kdsample-cli/examples/trace_prof.rs`, fast preset).
        let neg = ray.dir.to_array().map(f32::is_sign_negative);
        let neg_bits = neg[0] as u32 | (neg[1] as u32) << 1 | (neg[2] as u32) << 2;
        Some(RaySetup { t0, t1, tol, inv: inv_v.to_array(), origin: ray.origin.to_array(), neg, neg_bits })
    }
}

/// [`traverse_nodes`], and with `TRACK` also sets `*leaf_at_best` to the last leaf visited whose
/// range along the ray (widened by the rounding slack) holds `*t_best` after its test: the leaf that
/// holds the closest hit's point, which secondary rays from that point can start in.
#[inline(always)]
pub(crate) fn traverse_tracked<const TRACK: bool, O: ChildOrder, C: Counters>(
    nodes: &[KdNode],
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    mut leaf: impl LeafVisitor<C>,
    leaf_at_best: &mut u32,
) {
    let Some(RaySetup { t0, t1, tol, inv, origin, neg_bits, .. }) = RaySetup::new(bounds, ray) else { return };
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
        if n.is_leaf() {
            if leaf.leaf(n.prim_offset() as usize, n.prim_count() as usize, t_best, counters) {
                return;
            }
            if TRACK && *t_best >= tmin - tol && *t_best <= tmax + tol {
                *leaf_at_best = node as u32;
            }
            pop_or_return!();
            continue;
        }
        let axis = n.axis();
        let t_split = (n.split() - origin[axis]) * inv[axis];
        let (below, above) = O::children(node, n);
        // One step into the children, written out once per direction sign below: the sign is then a
        // branch, which the predictor resolves ahead, not a select whose result the next node's load
        // waits on. Measured A/B in one run (dragon, fast preset, examples/trace_prof.rs): primary
        // rays 1.16x, shadow rays 1.20x, bounce rays unchanged; mansion 1.20x / 1.25x.
        macro_rules! step {
            ($near:expr, $far:expr, $near_empty:expr, $far_empty:expr) => {{
                let (near, far, near_empty, far_empty) = ($near, $far, $near_empty, $far_empty);
                if t_split > tmax + tol {
                    // The cell ends before the plane: near child only.
                    if near_empty {
                        pop_or_return!();
                    } else {
                        node = near;
                    }
                } else if t_split < tmin - tol {
                    // The cell starts past the plane (or the plane is behind the origin): far child only.
                    if far_empty {
                        pop_or_return!();
                    } else {
                        node = far;
                    }
                } else {
                    // Both, split at `t_split` widened by `tol` (a NaN `t_split` leaves both ranges whole:
                    // the `_or_second` forms return the range end then, in one instruction each).
                    let far_start = max_or_second(t_split - tol, tmin);
                    if near_empty {
                        if far_empty {
                            pop_or_return!();
                        } else {
                            node = far;
                            tmin = far_start;
                        }
                    } else {
                        if !far_empty {
                            stack.set(sp, far, far_start, tmax);
                            sp += 1;
                        }
                        node = near;
                        tmax = min_or_second(t_split + tol, tmax);
                    }
                }
            }};
        }
        if (neg_bits >> axis) & 1 != 0 {
            step!(above, below, n.above_empty(), n.below_empty())
        } else {
            step!(below, above, n.below_empty(), n.above_empty())
        }
    }
}

/// `max(a, b)`, or `b` when either is NaN (one `maxss`, where `f32::max` also tests for NaN).
#[inline(always)]
fn max_or_second(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `min(a, b)`, or `b` when either is NaN (one `minss`).
#[inline(always)]
fn min_or_second(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
