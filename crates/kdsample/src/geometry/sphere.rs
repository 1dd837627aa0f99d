//! Spheres: a point cloud's points as targets of radius `r`. The ray/sphere test runs in `f64` (the
//! `f32` inputs are exact there), with the roots taken the stable way (Haines et al., "Precision
//! Improvements for Ray/Sphere Intersection", Ray Tracing Gems, ch. 7), so that the only large error
//! left is the square root's near a grazing ray; [`Sphere::t_error`] bounds it for the tree walks.

use glam::{DVec3, Vec3};

use super::{Aabb, Ray};

/// A sphere: centre and radius (finite, > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center: Vec3,
    pub radius: f32,
}

/// Relative padding of a sphere's box: it holds every point the `f64` test may place on the sphere,
/// and the `f32` rounding of the box's own corners.
const PAD: f32 = 1e-6;

impl Sphere {
    pub fn new(center: Vec3, radius: f32) -> Self {
        Sphere { center, radius }
    }

    /// The box the tree files the sphere under: its bounding box, padded by `PAD` (1e-6) of its size and
    /// position (so that a point computed on the sphere is never outside it).
    #[inline]
    pub fn bounds(&self) -> Aabb {
        let pad = Vec3::splat(self.radius * (1.0 + PAD)) + self.center.abs() * PAD;
        Aabb::new(self.center - pad, self.center + pad)
    }

    /// The part of [`Self::bounds`] inside `cell`, or `None` when the (padded) sphere misses the cell.
    #[inline]
    pub fn clip(&self, cell: &Aabb) -> Option<Aabb> {
        let b = self.bounds();
        let lo = b.lo.max(cell.lo);
        let hi = b.hi.min(cell.hi);
        if lo.cmpgt(hi).any() {
            return None;
        }
        // The squared distance from the centre to the cell, against the padded radius.
        let gap = (cell.lo - self.center).max(self.center - cell.hi).max(Vec3::ZERO);
        let reach = (b.hi - self.center).x;
        (gap.length_squared() <= reach * reach).then_some(Aabb::new(lo, hi))
    }

    /// The ray's parameters where it enters and leaves the sphere, `t0 <= t1` (equal for a tangent
    /// ray), in `f64`; `None` when it misses or its direction is zero.
    #[inline]
    pub fn roots(&self, ray: &Ray) -> Option<(f64, f64)> {
        let f = ray.origin.as_dvec3() - self.center.as_dvec3();
        let d = ray.dir.as_dvec3();
        let a = d.length_squared();
        if a == 0.0 {
            return None;
        }
        let b = -f.dot(d);
        // r^2 minus the squared distance from the centre to the line: no cancellation of |f|^2 - b^2/a.
        let r = self.radius as f64;
        let foot = f + d * (b / a);
        let disc = r * r - foot.length_squared();
        if disc < 0.0 {
            return None;
        }
        let s = (a * disc).sqrt();
        let q = b + s.copysign(b);
        if q == 0.0 {
            return Some((0.0, 0.0));
        }
        let c = f.length_squared() - r * r;
        let (x, y) = (q / a, c / q);
        Some(if x <= y { (x, y) } else { (y, x) })
    }

    /// The first root within `[ray.t_min, ray.t_max]` (as `f32`): where the ray enters the sphere, or
    /// leaves it when it starts inside.
    #[inline]
    pub fn first_hit(&self, ray: &Ray) -> Option<f32> {
        let (t0, t1) = self.roots(ray)?;
        [f32_t(t0), f32_t(t1)].into_iter().find(|&t| t >= ray.t_min && t <= ray.t_max)
    }

    /// Both roots within the ray's range (one for a tangent ray, whose roots round to one `f32`).
    #[inline]
    pub fn crossings(&self, ray: &Ray) -> impl Iterator<Item = f32> {
        let roots = self.roots(ray).map(|(a, b)| (f32_t(a), f32_t(b)));
        let in_range = move |t: &f32| *t >= ray.t_min && *t <= ray.t_max;
        roots.into_iter().flat_map(|(t0, t1)| [Some(t0), (t1 != t0).then_some(t1)]).flatten().filter(in_range)
    }

    /// A bound on how far a reported `t` may lie from the exact root: the `f32` rounding of `t` and the
    /// `f64` square root's error near a grazing ray (about 1e-8 of the sphere's size and distance), with
    /// a wide margin. A walk that stops must go on this far past its best hit to stay exact.
    #[inline]
    pub fn t_error(&self, ray: &Ray, t: f32) -> f32 {
        let reach = (ray.origin - self.center).length() + self.radius;
        1e-6 * (t.abs() + reach / ray.dir.length())
    }

    /// The unit outward normal at `ray.at(t)` and pbrt's (u, v) there: `u` the angle around z over 2 pi,
    /// `v` the angle from +z over pi.
    pub fn surface_at(&self, ray: &Ray, t: f32) -> (Vec3, f32, f32) {
        let p = ray.origin.as_dvec3() + ray.dir.as_dvec3() * t as f64;
        let n = (p - self.center.as_dvec3()).normalize_or(DVec3::Z);
        let tau = std::f64::consts::TAU;
        let u = n.y.atan2(n.x).rem_euclid(tau) / tau;
        let v = n.z.clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
        (n.as_vec3(), u as f32, v as f32)
    }
}

/// A root as `f32`, -0 made +0 (so that a root at the origin orders with the others by value).
#[inline]
fn f32_t(t: f64) -> f32 {
    t as f32 + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roots_of_a_ray_through_the_centre_are_the_near_and_far_sides() {
        let s = Sphere::new(Vec3::new(0.0, 0.0, 5.0), 1.0);
        let ray = Ray::new(Vec3::ZERO, Vec3::Z);
        assert_eq!(s.roots(&ray), Some((4.0, 6.0)));
        assert_eq!(s.first_hit(&ray), Some(4.0));
        assert_eq!(s.crossings(&ray).collect::<Vec<_>>(), vec![4.0, 6.0]);
    }

    #[test]
    fn a_ray_from_inside_hits_where_it_leaves() {
        let s = Sphere::new(Vec3::ZERO, 2.0);
        let ray = Ray::new(Vec3::ZERO, Vec3::new(0.0, 0.0, -0.5));
        assert_eq!(s.first_hit(&ray), Some(4.0));
        assert_eq!(s.crossings(&ray).collect::<Vec<_>>(), vec![4.0]);
    }

    #[test]
    fn a_tangent_ray_crosses_once_and_a_near_miss_not_at_all() {
        let s = Sphere::new(Vec3::new(0.0, 1.0, 3.0), 1.0);
        let tangent = Ray::new(Vec3::ZERO, Vec3::Z);
        assert_eq!(s.crossings(&tangent).collect::<Vec<_>>(), vec![3.0]);
        let miss = Ray::new(Vec3::new(0.0, -1e-3, 0.0), Vec3::Z);
        assert_eq!(s.roots(&miss), None);
        assert_eq!(s.roots(&Ray::new(Vec3::ZERO, Vec3::ZERO)), None);
    }

    #[test]
    fn far_rays_keep_their_precision() {
        // The textbook |f|^2 - b^2 / a loses every digit here in f32; the stable form keeps the root.
        let s = Sphere::new(Vec3::new(0.0, 0.0, 1e6), 1.0);
        let ray = Ray::new(Vec3::new(0.5, 0.0, 0.0), Vec3::Z);
        let t = s.first_hit(&ray).unwrap();
        assert_eq!(t, (1e6 - 0.75f64.sqrt()) as f32);
        assert!(s.t_error(&ray, t) < 3.0);
    }

    #[test]
    fn clip_drops_cells_only_the_box_corner_reaches() {
        let s = Sphere::new(Vec3::ZERO, 1.0);
        let corner = Aabb::new(Vec3::splat(0.9), Vec3::splat(2.0));
        assert!(s.bounds().hi.cmpgt(corner.lo).all());
        assert_eq!(s.clip(&corner), None);
        let side = Aabb::new(Vec3::new(0.5, -2.0, -2.0), Vec3::splat(2.0));
        let c = s.clip(&side).unwrap();
        assert_eq!(c.lo.x, 0.5);
        assert!(c.hi.x > 1.0 && c.hi.x < 1.00001);
    }

    #[test]
    fn surface_normal_and_uv_follow_pbrt() {
        let s = Sphere::new(Vec3::ZERO, 2.0);
        let ray = Ray::new(Vec3::new(5.0, 0.0, 0.0), -Vec3::X);
        let (n, u, v) = s.surface_at(&ray, 3.0);
        assert_eq!(n, Vec3::X);
        assert_eq!(u, 0.0);
        assert!((v - 0.5).abs() < 1e-6);
    }
}
