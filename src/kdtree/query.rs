//! Ray queries over triangles: closest hit and any hit through the tree, and brute force.
//!
//! `TriangleAccel` stores each leaf's triangles contiguously in leaf order, four to a SIMD pack
//! (one copy per reference), so a leaf's tests read one run of memory and test four at a time.

use glam::Vec3;

use super::traverse::{Counters, traverse_nodes};
use super::{KdNode, KdTree};
use crate::geometry::{Hit, Ray, TrianglePack, WatertightRay};

/// A k-d tree over triangles with the triangles laid out in leaf order, in packs of four.
#[derive(Clone, Debug)]
pub struct TriangleAccel {
    pub tree: KdTree,
    /// The tree's nodes with each leaf's offset pointing at its first pack instead of `prim_indices`,
    /// so a leaf's triangles are one load away.
    nodes: Vec<KdNode>,
    packs: Vec<TrianglePack>,
    /// The primitive in each pack lane (`u32::MAX` for padding).
    pack_prims: Vec<u32>,
}

impl TriangleAccel {
    /// Lays out `tris` (indexed by primitive) in the leaf order of `tree`.
    pub fn new(tree: KdTree, tris: &[[Vec3; 3]]) -> Self {
        let mut packs = Vec::new();
        let mut pack_prims = Vec::new();
        let mut nodes = tree.nodes.clone();
        for node in nodes.iter_mut() {
            if !node.is_leaf() {
                continue;
            }
            let prims = tree.leaf_prims(node);
            *node = KdNode::leaf(node.prim_count(), packs.len() as u32);
            for chunk in prims.chunks(4) {
                let t: Vec<[Vec3; 3]> = chunk.iter().map(|&p| tris[p as usize]).collect();
                packs.push(TrianglePack::new(&t));
                pack_prims.extend(chunk.iter().copied().chain(std::iter::repeat(u32::MAX)).take(4));
            }
        }
        TriangleAccel { tree, nodes, packs, pack_prims }
    }

    /// Bytes of the tree plus the packed triangles.
    pub fn memory_bytes(&self) -> usize {
        self.tree.memory_bytes()
            + self.packs.len() * std::mem::size_of::<TrianglePack>()
            + self.pack_prims.len() * 4
            + self.nodes.len() * std::mem::size_of::<KdNode>()
    }

    /// Traverses the accelerator's own nodes; `leaf` gets (first pack, triangle count).
    #[inline(always)]
    fn traverse<C: Counters>(
        &self,
        ray: &Ray,
        t_best: &mut f32,
        counters: &mut C,
        leaf: impl FnMut(usize, usize, &mut f32, &mut C) -> bool,
    ) {
        traverse_nodes(&self.nodes, &self.tree.bounds, ray, t_best, counters, leaf)
    }

    /// Closest triangle hit within `[ray.t_min, ray.t_max]`; ties in `t` go to the lower index.
    #[inline]
    pub fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.closest_hit_axis::<0, C>(ray, &wt, counters),
            1 => self.closest_hit_axis::<1, C>(ray, &wt, counters),
            _ => self.closest_hit_axis::<2, C>(ray, &wt, counters),
        }
    }

    /// Whether any triangle is hit within `[ray.t_min, ray.t_max]` (shadow rays); stops at the first.
    #[inline]
    pub fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.any_hit_axis::<0, C>(ray, &wt, counters),
            1 => self.any_hit_axis::<1, C>(ray, &wt, counters),
            _ => self.any_hit_axis::<2, C>(ray, &wt, counters),
        }
    }

    #[inline(always)]
    fn closest_hit_axis<const KZ: usize, C: Counters>(
        &self,
        ray: &Ray,
        wt: &WatertightRay,
        counters: &mut C,
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_best = ray.t_max;
        self.traverse(ray, &mut t_best, counters, |first, count, t_best, c| {
            c.tests(count);
            for k in first..first + count.div_ceil(4) {
                let h = wt.intersect4_axis::<KZ>(&self.packs[k], ray.t_min, *t_best);
                let mut mask = h.mask;
                while mask != 0 {
                    let lane = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let (t, prim) = (h.t[lane], self.pack_prims[4 * k + lane]);
                    if t <= *t_best && better(t, prim, &best) {
                        *t_best = t;
                        best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
                    }
                }
            }
            false
        });
        best
    }

    #[inline(always)]
    fn any_hit_axis<const KZ: usize, C: Counters>(&self, ray: &Ray, wt: &WatertightRay, counters: &mut C) -> bool {
        let mut hit = false;
        let mut t_best = ray.t_max;
        self.traverse(ray, &mut t_best, counters, |first, count, _, c| {
            for (i, k) in (first..first + count.div_ceil(4)).enumerate() {
                if wt.intersect4_axis::<KZ>(&self.packs[k], ray.t_min, ray.t_max).mask != 0 {
                    c.tests((4 * (i + 1)).min(count));
                    hit = true;
                    return true;
                }
            }
            c.tests(count);
            false
        });
        hit
    }
}

#[inline(always)]
fn better(t: f32, prim: u32, best: &Option<Hit>) -> bool {
    match best {
        None => true,
        Some(h) => t < h.t || (t == h.t && prim < h.prim),
    }
}

/// Closest hit by testing every triangle: the reference the tree must agree with.
pub fn brute_closest_hit(tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit> {
    let wt = WatertightRay::new(ray);
    let mut best: Option<Hit> = None;
    for (p, [a, b, c]) in tris.iter().enumerate() {
        let t_max = best.map_or(ray.t_max, |h| h.t);
        if let Some((t, u, v)) = wt.intersect(*a, *b, *c, ray.t_min, t_max)
            && better(t, p as u32, &best)
        {
            best = Some(Hit { t, prim: p as u32, u, v });
        }
    }
    best
}

/// Any hit by testing every triangle.
pub fn brute_any_hit(tris: &[[Vec3; 3]], ray: &Ray) -> bool {
    let wt = WatertightRay::new(ray);
    tris.iter().any(|[a, b, c]| wt.intersect(*a, *b, *c, ray.t_min, ray.t_max).is_some())
}

/// Brute force over four-wide packs: tests every triangle like [`brute_closest_hit`] (lane-for-lane the
/// same arithmetic), about three times faster, so that verification can afford large scenes.
pub struct BruteForce {
    packs: Vec<TrianglePack>,
    len: usize,
}

impl BruteForce {
    pub fn new(tris: &[[Vec3; 3]]) -> Self {
        BruteForce { packs: tris.chunks(4).map(TrianglePack::new).collect(), len: tris.len() }
    }

    /// Same answer as [`brute_closest_hit`].
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.closest_axis::<0>(ray, &wt),
            1 => self.closest_axis::<1>(ray, &wt),
            _ => self.closest_axis::<2>(ray, &wt),
        }
    }

    /// Same answer as [`brute_any_hit`].
    pub fn any_hit(&self, ray: &Ray) -> bool {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.packs.iter().any(|p| wt.intersect4_axis::<0>(p, ray.t_min, ray.t_max).mask != 0),
            1 => self.packs.iter().any(|p| wt.intersect4_axis::<1>(p, ray.t_min, ray.t_max).mask != 0),
            _ => self.packs.iter().any(|p| wt.intersect4_axis::<2>(p, ray.t_min, ray.t_max).mask != 0),
        }
    }

    fn closest_axis<const KZ: usize>(&self, ray: &Ray, wt: &WatertightRay) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_best = ray.t_max;
        for (k, pack) in self.packs.iter().enumerate() {
            let h = wt.intersect4_axis::<KZ>(pack, ray.t_min, t_best);
            let mut mask = h.mask;
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let (t, prim) = (h.t[lane], (4 * k + lane) as u32);
                if (prim as usize) < self.len && t <= t_best && better(t, prim, &best) {
                    t_best = t;
                    best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
                }
            }
        }
        best
    }
}
