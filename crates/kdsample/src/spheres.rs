//! Point clouds as ray targets: each point a sphere of its radius, in a k-d tree over the spheres'
//! boxes (any builder, full or sampled). Closest hit, any hit and every hit are exact: they give what
//! testing every sphere with [`Sphere::roots`] gives (ties in `t` go to the lower index). The same
//! tree answers the point queries of [`PointTree`] over the centres.

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::RayHit;
use crate::geometry::{Ray, Sphere};
use crate::kdtree::traverse::NoCounters;
use crate::kdtree::{BuildParams, KdTree, Spheres};
use crate::neighbours::PointTree;
use crate::sample::{SampleSpec, sampled_spheres};
use crate::surface::Intersections;
use crate::{Error, Result};

/// Rays per parallel task.
const CHUNK: usize = 1024;

/// A k-d tree over spheres: a point cloud whose points rays hit as balls of a radius.
#[derive(Clone, Debug)]
pub struct SphereTree {
    /// The tree and the centres (point queries go through it as through any point tree).
    points: PointTree,
    spheres: Vec<Sphere>,
    /// The largest radius, for the walk's margin past its best hit ([`Self::margin`]).
    max_radius: f32,
}

impl SphereTree {
    /// The tree over `centers` with `radii` (one for all, or one per centre; finite and > 0), full or
    /// sampled as `spec` says.
    pub fn build(centers: &[Vec3], radii: &[f32], params: &BuildParams, spec: Option<&SampleSpec>) -> Result<Self> {
        if centers.is_empty() {
            return Err(Error::Input("no points".into()));
        }
        let spheres = spheres_from(centers, radii)?;
        params.validate().map_err(Error::Params)?;
        let (tree, stats, sample) = match spec {
            Some(spec) => {
                let b = sampled_spheres(&spheres, params, spec)?;
                (b.tree, b.stats, Some(b.info))
            }
            None => {
                let tree = KdTree::build(&Spheres(&spheres), params);
                let stats = tree.stats(spheres.len(), 0);
                (tree, stats, None)
            }
        };
        let max_radius = radii.iter().fold(0.0f32, |m, &r| m.max(r));
        Ok(SphereTree { points: PointTree::from_tree(tree, centers.to_vec(), stats, sample), spheres, max_radius })
    }

    /// The point tree over the centres (k nearest, within a radius).
    pub fn points(&self) -> &PointTree {
        &self.points
    }

    pub fn spheres(&self) -> &[Sphere] {
        &self.spheres
    }

    pub fn tree(&self) -> &KdTree {
        self.points.tree()
    }

    pub fn len(&self) -> usize {
        self.spheres.len()
    }

    pub fn is_empty(&self) -> bool {
        self.spheres.is_empty()
    }

    /// The first sphere `ray` meets within `[ray.t_min, ray.t_max]` (a ray starting inside one meets
    /// it where it leaves), as a [`RayHit`] whose `face` and `prim` are the point's index, `normal`
    /// the outward normal and (`u`, `v`) the spherical coordinates of [`Sphere::surface_at`].
    pub fn closest_hit(&self, ray: &Ray) -> Option<RayHit> {
        let tree = self.tree();
        let prims = tree.prim_indices();
        let mut best: Option<(f32, u32)> = None;
        let mut t_stop = ray.t_max;
        tree.traverse(ray, &mut t_stop, &mut NoCounters, |off: usize, count: usize, stop: &mut f32, _: &mut _| {
            for &i in &prims[off..off + count] {
                let s = &self.spheres[i as usize];
                if let Some(t) = s.first_hit(ray)
                    && best.is_none_or(|b| (t, i) < b)
                {
                    best = Some((t, i));
                    *stop = (t + self.margin(ray, t)).min(ray.t_max);
                }
            }
            false
        });
        best.map(|(t, i)| self.hit(ray, t, i))
    }

    /// Whether `ray` meets any sphere within `[ray.t_min, ray.t_max]`; stops at the first.
    pub fn any_hit(&self, ray: &Ray) -> bool {
        let tree = self.tree();
        let prims = tree.prim_indices();
        let mut hit = false;
        let mut t_stop = ray.t_max;
        tree.traverse(ray, &mut t_stop, &mut NoCounters, |off: usize, count: usize, _: &mut f32, _: &mut _| {
            hit = prims[off..off + count].iter().any(|&i| self.spheres[i as usize].first_hit(ray).is_some());
            hit
        });
        hit
    }

    /// Every crossing of a sphere's surface within `[ray.t_min, ray.t_max]`, sorted by `t` (then index):
    /// a ray through a sphere crosses it twice (entering and leaving), a tangent ray once.
    pub fn all_hits(&self, ray: &Ray) -> Vec<RayHit> {
        let mut found = Vec::new();
        self.crossings(ray, &mut found);
        found.into_iter().map(|(t, i)| self.hit(ray, t, i)).collect()
    }

    /// The (t, index) pairs of [`Self::all_hits`], into `out` (cleared first).
    fn crossings(&self, ray: &Ray, out: &mut Vec<(f32, u32)>) {
        out.clear();
        let tree = self.tree();
        let prims = tree.prim_indices();
        let mut t_end = ray.t_max;
        tree.traverse(ray, &mut t_end, &mut NoCounters, |off: usize, count: usize, _: &mut f32, _: &mut _| {
            for &i in &prims[off..off + count] {
                out.extend(self.spheres[i as usize].crossings(ray).map(|t| (t, i)));
            }
            false
        });
        sort_unique(out);
    }

    /// [`Self::closest_hit`] of every ray, in parallel.
    pub fn closest_hits(&self, rays: &[Ray]) -> Vec<Option<RayHit>> {
        rays.par_iter().with_min_len(CHUNK).map(|r| self.closest_hit(r)).collect()
    }

    /// [`Self::any_hit`] of every ray, in parallel.
    pub fn occluded(&self, rays: &[Ray]) -> Vec<bool> {
        rays.par_iter().with_min_len(CHUNK).map(|r| self.any_hit(r)).collect()
    }

    /// The number of crossings [`Self::all_hits`] gives, for every ray, in parallel.
    pub fn count_intersections(&self, rays: &[Ray]) -> Vec<u32> {
        rays.par_chunks(CHUNK)
            .flat_map_iter(|c| {
                let mut buf = Vec::new();
                c.iter()
                    .map(|r| {
                        self.crossings(r, &mut buf);
                        buf.len() as u32
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// [`Self::all_hits`] of every ray, in parallel, in Open3D's flat layout.
    pub fn list_intersections(&self, rays: &[Ray]) -> Intersections {
        let parts = rays
            .par_chunks(CHUNK)
            .map(|c| {
                let (mut counts, mut hits, mut buf) = (Vec::with_capacity(c.len()), Vec::new(), Vec::new());
                for r in c {
                    self.crossings(r, &mut buf);
                    counts.push(buf.len() as u32);
                    hits.extend(buf.iter().map(|&(t, i)| self.hit(r, t, i)));
                }
                (counts, hits)
            })
            .collect();
        Intersections::from_parts(rays.len(), parts)
    }

    /// How far past its best hit `t` the closest-hit walk goes on. A sphere B not yet tested lies in
    /// cells beyond where the walk stops, so its exact root does, and its computed root falls short of
    /// that by at most B's [`Sphere::t_error`]: 1e-6 (t_B + (|o - c_B| + r_B) / |d|), which is at most
    /// 2e-6 (t_B + r_B / |d|) since |o - c_B| <= t_B |d| + r_B. Twice that, with the largest radius.
    #[inline]
    fn margin(&self, ray: &Ray, t: f32) -> f32 {
        4e-6 * (t.abs() + self.max_radius / ray.dir.length())
    }

    fn hit(&self, ray: &Ray, t: f32, i: u32) -> RayHit {
        sphere_hit(&self.spheres, ray, t, i)
    }
}

/// The spheres of `centers` with `radii` (one for all, or one per centre), checked: finite centres,
/// radii finite and > 0.
pub fn spheres_from(centers: &[Vec3], radii: &[f32]) -> Result<Vec<Sphere>> {
    if radii.len() != 1 && radii.len() != centers.len() {
        return Err(Error::Input(format!(
            "radius: expected one radius or one per point ({}), got {}",
            centers.len(),
            radii.len()
        )));
    }
    if let Some(i) = centers.iter().position(|p| !p.is_finite()) {
        return Err(Error::Input(format!("point {i} has a non-finite coordinate")));
    }
    if let Some(i) = radii.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(Error::Input(format!("radius {i}: must be finite and > 0, got {}", radii[i])));
    }
    Ok(centers.iter().enumerate().map(|(i, &c)| Sphere::new(c, radii[i.min(radii.len() - 1)])).collect())
}

fn sphere_hit(spheres: &[Sphere], ray: &Ray, t: f32, i: u32) -> RayHit {
    let (normal, u, v) = spheres[i as usize].surface_at(ray, t);
    RayHit { t, face: i, prim: i, u, v, normal }
}

/// Sorts by (t, index) and drops repeats (a sphere met in several leaves); a sphere's two crossings
/// have different `t` and both stay.
fn sort_unique(found: &mut Vec<(f32, u32)>) {
    found.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    found.dedup();
}

/// [`SphereTree::closest_hit`] by testing every sphere: the reference the tree must agree with.
pub fn brute_closest_sphere(spheres: &[Sphere], ray: &Ray) -> Option<RayHit> {
    let best = (0..spheres.len() as u32)
        .filter_map(|i| spheres[i as usize].first_hit(ray).map(|t| (t, i)))
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))?;
    Some(sphere_hit(spheres, ray, best.0, best.1))
}

/// [`SphereTree::all_hits`] by testing every sphere.
pub fn brute_all_spheres(spheres: &[Sphere], ray: &Ray) -> Vec<RayHit> {
    let mut found: Vec<(f32, u32)> =
        (0..spheres.len() as u32).flat_map(|i| spheres[i as usize].crossings(ray).map(move |t| (t, i))).collect();
    sort_unique(&mut found);
    found.into_iter().map(|(t, i)| sphere_hit(spheres, ray, t, i)).collect()
}
