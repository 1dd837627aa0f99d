//! Ray queries over triangles: closest hit and any hit through the tree, and brute force.
//!
//! `TriangleAccel` stores each leaf's triangles contiguously in leaf order (one copy per reference),
//! so a leaf's tests read one run of memory instead of chasing indices.

use glam::Vec3;

use super::KdTree;
use super::traverse::Counters;
use crate::geometry::{Hit, Ray, WatertightRay};

/// A k-d tree over triangles with the triangles laid out in leaf order.
#[derive(Clone, Debug)]
pub struct TriangleAccel {
    pub tree: KdTree,
    /// `leaf_tris[r]` holds the corners of primitive `tree.prim_indices[r]`.
    leaf_tris: Vec<[Vec3; 3]>,
}

impl TriangleAccel {
    /// Lays out `tris` (indexed by primitive) in the leaf order of `tree`.
    pub fn new(tree: KdTree, tris: &[[Vec3; 3]]) -> Self {
        let leaf_tris = tree.prim_indices.iter().map(|&p| tris[p as usize]).collect();
        TriangleAccel { tree, leaf_tris }
    }

    /// Bytes of the tree plus the leaf-ordered triangles.
    pub fn memory_bytes(&self) -> usize {
        self.tree.memory_bytes() + self.leaf_tris.len() * std::mem::size_of::<[Vec3; 3]>()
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
        let (tris, prims) = (&self.leaf_tris[..], &self.tree.prim_indices[..]);
        self.tree.traverse(ray, &mut t_best, counters, |refs, t_best, c| {
            c.tests(refs.len());
            for r in refs {
                let [a, b, d] = tris[r];
                if let Some((t, u, v)) = wt.intersect_axis::<KZ>(a, b, d, ray.t_min, *t_best)
                    && better(t, prims[r], &best)
                {
                    *t_best = t;
                    best = Some(Hit { t, prim: prims[r], u, v });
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
        let tris = &self.leaf_tris[..];
        self.tree.traverse(ray, &mut t_best, counters, |refs, _, c| {
            for (i, r) in refs.clone().enumerate() {
                let [a, b, d] = tris[r];
                if wt.intersect_axis::<KZ>(a, b, d, ray.t_min, ray.t_max).is_some() {
                    c.tests(i + 1);
                    hit = true;
                    return true;
                }
            }
            c.tests(refs.len());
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
