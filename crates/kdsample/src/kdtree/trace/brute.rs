//! Brute force: every triangle tested, the reference every tree's answers must equal.

use glam::Vec3;

use super::kernels::better;
use crate::geometry::{Hit, Ray, TrianglePack, WatertightRay};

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

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.len == 0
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

    /// [`Self::closest_hit`] of every ray in `rays`, the same answers, with the triangles read in
    /// cache-sized blocks shared by all the rays (a large scene's packs do not fit in cache, so one ray
    /// at a time streams them all from memory). Each ray still tests the packs in order with its own
    /// shrinking `t_max`, so its answer is bit for bit [`Self::closest_hit`]'s.
    pub fn closest_hits(&self, rays: &[Ray]) -> Vec<Option<Hit>> {
        self.closest_hits_in_blocks(rays, 2048) // 2048 packs: 288 KiB
    }

    /// [`Self::closest_hits`] with `block` packs per block.
    pub fn closest_hits_in_blocks(&self, rays: &[Ray], block: usize) -> Vec<Option<Hit>> {
        assert!(block > 0, "blocks of at least one pack");
        let wts: Vec<WatertightRay> = rays.iter().map(WatertightRay::new).collect();
        let mut best: Vec<Option<Hit>> = vec![None; rays.len()];
        let mut t_best: Vec<f32> = rays.iter().map(|r| r.t_max).collect();
        for (b, packs) in self.packs.chunks(block).enumerate() {
            let base = b * block;
            for (r, ray) in rays.iter().enumerate() {
                let (wt, best, t_best) = (&wts[r], &mut best[r], &mut t_best[r]);
                match wt.dominant_axis() {
                    0 => self.closest_in::<0>(packs, base, ray, wt, best, t_best),
                    1 => self.closest_in::<1>(packs, base, ray, wt, best, t_best),
                    _ => self.closest_in::<2>(packs, base, ray, wt, best, t_best),
                }
            }
        }
        best
    }

    #[inline]
    fn closest_in<const KZ: usize>(
        &self,
        packs: &[TrianglePack],
        base: usize,
        ray: &Ray,
        wt: &WatertightRay,
        best: &mut Option<Hit>,
        t_best: &mut f32,
    ) {
        for (k, pack) in packs.iter().enumerate() {
            let h = wt.intersect4_axis::<KZ>(pack, ray.t_min, *t_best);
            let mut mask = h.mask;
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let (t, prim) = (h.t[lane], (4 * (base + k) + lane) as u32);
                if (prim as usize) < self.len && t <= *t_best && better(t, prim, best) {
                    *t_best = t;
                    *best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
                }
            }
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
