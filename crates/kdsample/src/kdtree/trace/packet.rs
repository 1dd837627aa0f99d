//! Packet traversal: up to eight rays with the same direction signs walk the binary tree together,
//! one node load and one branch per step for all of them (Wald's coherent k-d tree traversal).
//!
//! Exact by construction: every lane keeps the binary walk's own range arithmetic (the same
//! `tol`, the same `_or_second` min/max), so a lane is active in exactly the cells its single-ray
//! walk visits, with the same ranges, in the same near-first order (the signs fix the near child
//! for every lane), and drops cells that start beyond its closest hit when they are popped, as the
//! single walk does. The leaf test is the single ray's, lane by lane, so the answers (and the leaf
//! a hit is tracked in) are bit for bit the single walk's.

use std::mem::MaybeUninit;

use super::traverse::{Counters, RaySetup};
use crate::geometry::{Aabb, Ray};
use crate::kdtree::KdNode;
use crate::kdtree::node::ChildOrder;

/// Rays per packet.
pub const LANES: usize = 8;

/// Eight f32 lanes: a portable array or an AVX2 register, with the few operations the walk needs.
pub(crate) trait Lanes: Copy {
    fn splat(x: f32) -> Self;
    fn load(a: &[f32; LANES]) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    /// Per lane `if a < b { a } else { b }` (`b` on NaN), the single walk's `min_or_second`.
    fn min2(self, o: Self) -> Self;
    /// Per lane `if a > b { a } else { b }` (`b` on NaN), the single walk's `max_or_second`.
    fn max2(self, o: Self) -> Self;
    /// Bit i set where lane i of `self > o` (false on NaN).
    fn gt(self, o: Self) -> u32;
    /// Bit i set where lane i of `self < o` (false on NaN).
    fn lt(self, o: Self) -> u32;
    /// Bit i set where lane i of `self <= o` (false on NaN).
    fn le(self, o: Self) -> u32;
}

/// The portable lanes: plain arrays, lane by lane.
#[derive(Clone, Copy)]
pub(crate) struct Scalar8([f32; LANES]);

impl Scalar8 {
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        Scalar8(std::array::from_fn(|i| f(self.0[i], o.0[i])))
    }
    #[inline(always)]
    fn bits(self, o: Self, f: impl Fn(f32, f32) -> bool) -> u32 {
        (0..LANES).fold(0, |m, i| m | (f(self.0[i], o.0[i]) as u32) << i)
    }
}

impl Lanes for Scalar8 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        Scalar8([x; LANES])
    }
    #[inline(always)]
    fn load(a: &[f32; LANES]) -> Self {
        Scalar8(*a)
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.zip(o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.zip(o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.zip(o, |a, b| a * b)
    }
    #[inline(always)]
    fn min2(self, o: Self) -> Self {
        self.zip(o, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn max2(self, o: Self) -> Self {
        self.zip(o, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn gt(self, o: Self) -> u32 {
        self.bits(o, |a, b| a > b)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> u32 {
        self.bits(o, |a, b| a < b)
    }
    #[inline(always)]
    fn le(self, o: Self) -> u32 {
        self.bits(o, |a, b| a <= b)
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::Avx8;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{LANES, Lanes};

    /// Eight lanes in one AVX2 register. Only used inside `#[target_feature(enable = "avx2")]`
    /// functions that are called once AVX2 was detected (`Kernel::is_available`).
    #[derive(Clone, Copy)]
    pub(crate) struct Avx8(__m256);

    // SAFETY (every method): the intrinsics need AVX (a subset of AVX2), which the callers guarantee
    // (see the type's doc); `load` reads exactly the eight floats of the array it borrows.
    impl Lanes for Avx8 {
        #[inline(always)]
        fn splat(x: f32) -> Self {
            Avx8(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        fn load(a: &[f32; LANES]) -> Self {
            Avx8(unsafe { _mm256_loadu_ps(a.as_ptr()) })
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn min2(self, o: Self) -> Self {
            // `vminps a, b` is `a < b ? a : b`: the second operand on NaN, as `min_or_second`.
            Avx8(unsafe { _mm256_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max2(self, o: Self) -> Self {
            Avx8(unsafe { _mm256_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> u32 {
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn lt(self, o: Self) -> u32 {
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn le(self, o: Self) -> u32 {
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(self.0, o.0)) as u32 }
        }
    }
}

/// What a packet walk does at a leaf: tests the leaf (offset `data`, `count` primitives) for the
/// lanes in `mask`, lowering their `t_best`; returns the lanes that are finished (any-hit queries).
pub(crate) trait PacketLeaf<C> {
    fn leaf(&mut self, data: usize, count: usize, mask: u32, t_best: &mut [f32; LANES], counters: &mut C) -> u32;
}

/// The per-lane constants of a packet (structure of arrays) and the lanes that enter the root cell.
pub(crate) struct Packet {
    t0: [f32; LANES],
    t1: [f32; LANES],
    tol: [f32; LANES],
    origin: [[f32; LANES]; 3],
    inv: [[f32; LANES]; 3],
    neg_bits: u32,
    /// Lanes that take part: asked for and entering the root cell.
    pub live: u32,
}

impl Packet {
    /// The packet of the rays `rays[i]` for the bits i of `lanes`, which must share their direction
    /// signs ([`neg_bits`]); lanes whose ray misses the root cell `bounds` are left out of `live`.
    #[inline(always)]
    pub fn new(bounds: &Aabb, rays: &[Ray], lanes: u32) -> Packet {
        let mut p = Packet {
            t0: [0.0; LANES],
            t1: [-1.0; LANES],
            tol: [0.0; LANES],
            origin: [[0.0; LANES]; 3],
            inv: [[0.0; LANES]; 3],
            neg_bits: 0,
            live: 0,
        };
        let mut m = lanes;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let Some(s) = RaySetup::new(bounds, &rays[i]) else { continue };
            debug_assert!(p.live == 0 || p.neg_bits == s.neg_bits, "a packet's rays share their signs");
            (p.t0[i], p.t1[i], p.tol[i], p.neg_bits) = (s.t0, s.t1, s.tol, s.neg_bits);
            for a in 0..3 {
                (p.origin[a][i], p.inv[a][i]) = (s.origin[a], s.inv[a]);
            }
            p.live |= 1 << i;
        }
        p
    }
}

/// The sign bits of a ray's direction as the single walk takes them (bit a: `dir[a]` is negative,
/// -0 included): rays with equal bits can share a packet.
#[inline(always)]
pub fn neg_bits(ray: &Ray) -> u32 {
    let d = ray.dir.to_array().map(f32::is_sign_negative);
    d[0] as u32 | (d[1] as u32) << 1 | (d[2] as u32) << 2
}

const STACK: usize = 64;

/// A cell still to visit: node, the lanes that visit it and their ranges, and the lanes whose
/// single walk pushed it too (and so checks it against the closest hit when popping it; the others
/// went there straight, unchecked, and must not be dropped where their own walk would not).
#[derive(Clone, Copy)]
struct Entry<L> {
    tmin: L,
    tmax: L,
    node: u32,
    mask: u32,
    check: u32,
}

/// Walks the tree `nodes` with the lanes `p.live` of a packet, front to back, calling
/// `leaf.leaf(..)` at each leaf some lane passes through; `t_best[i]` is lane i's closest hit so far
/// (its ray's `t_max` at the start). With `TRACK`, `leaf_at_best[i]` is set as the single walk's
/// `traverse_tracked` sets it.
#[inline(always)]
pub(crate) fn traverse_packet<const TRACK: bool, O: ChildOrder, L: Lanes, C: Counters, V: PacketLeaf<C>>(
    nodes: &[KdNode],
    p: &Packet,
    t_best: &mut [f32; LANES],
    counters: &mut C,
    mut leaf: V,
    leaf_at_best: &mut [u32; LANES],
) {
    let mut live = p.live;
    if live == 0 {
        return;
    }
    let org = [L::load(&p.origin[0]), L::load(&p.origin[1]), L::load(&p.origin[2])];
    let inv = [L::load(&p.inv[0]), L::load(&p.inv[1]), L::load(&p.inv[2])];
    let tol = L::load(&p.tol);
    let mut tb = L::load(t_best);
    let mut stack: [MaybeUninit<Entry<L>>; STACK] = [MaybeUninit::uninit(); STACK];
    let mut sp = 0usize;
    let (mut node, mut mask, mut tmin, mut tmax) = (0usize, live, L::load(&p.t0), L::load(&p.t1));
    // Pops the next cell, keeping its lanes that are still live and, of those the single walk pushed
    // it for, those whose range starts at or before their closest hit (its `tmin <= t_best` on pop);
    // returns when none is left.
    macro_rules! pop_or_return {
        () => {
            loop {
                if sp == 0 {
                    return;
                }
                sp -= 1;
                // SAFETY: slots below `sp` were all written by the push below in this walk (`sp`
                // counts the pushes not yet popped), so slot `sp` holds an initialised entry.
                let e = unsafe { stack[sp].assume_init() };
                mask = e.mask & live & (e.tmin.le(tb) | !e.check);
                if mask != 0 {
                    (node, tmin, tmax) = (e.node as usize, e.tmin, e.tmax);
                    break;
                }
            }
        };
    }
    loop {
        let n = &nodes[node];
        counters.node();
        if n.is_leaf() {
            let done = leaf.leaf(n.prim_offset() as usize, n.prim_count() as usize, mask, t_best, counters);
            tb = L::load(t_best);
            if TRACK {
                let mut at = mask & tmin.sub(tol).le(tb) & tb.le(tmax.add(tol));
                while at != 0 {
                    leaf_at_best[at.trailing_zeros() as usize] = node as u32;
                    at &= at - 1;
                }
            }
            live &= !done;
            pop_or_return!();
            continue;
        }
        let axis = n.axis();
        let t_split = L::splat(n.split()).sub(org[axis]).mul(inv[axis]);
        // Lanes whose cell ends before the plane (near child only) and that start past it (far only);
        // the rest, NaN included, visit both. The near child's end and the far child's start are the
        // single walk's for the lanes that visit both and leave the others' ranges as they are
        // (`t_split + tol > tmax` for near-only lanes, `t_split - tol < tmin` for far-only ones).
        let near_only = t_split.gt(tmax.add(tol));
        let far_only = t_split.lt(tmin.sub(tol));
        let (below, above) = O::children(node, n);
        let (near, far, near_empty, far_empty) = if (p.neg_bits >> axis) & 1 != 0 {
            (above, below, n.above_empty(), n.below_empty())
        } else {
            (below, above, n.below_empty(), n.above_empty())
        };
        let go_near = if near_empty { 0 } else { mask & !far_only };
        let go_far = if far_empty { 0 } else { mask & !near_only };
        if go_near != 0 {
            if go_far != 0 {
                let far_start = t_split.sub(tol).max2(tmin);
                let check = go_far & go_near;
                stack[sp] = MaybeUninit::new(Entry { tmin: far_start, tmax, node: far as u32, mask: go_far, check });
                sp += 1;
            }
            node = near;
            mask = go_near;
            tmax = t_split.add(tol).min2(tmax);
        } else if go_far != 0 {
            node = far;
            mask = go_far;
            tmin = t_split.sub(tol).max2(tmin);
        } else {
            pop_or_return!();
        }
    }
}
