//! Geometric primitives: boxes, rays and the watertight ray/triangle test.
//!
//! Everything is `f32`, as in pbrt and Embree; robustness comes from the watertight test
//! (Woop, Benthin & Wald 2013) and conservative traversal, not from wider floats. The exception is the
//! closest point of a triangle ([`closest_point_on_triangle_f64`]), evaluated in f64 from the f32 corners.

use glam::{Vec3, Vec4};

pub mod closest;
pub mod sphere;
pub mod wide;

pub use closest::{closest_point_on_triangle, closest_point_on_triangle_f64};
pub use sphere::Sphere;

/// Axis-aligned bounding box, closed on both ends. `EMPTY` has `lo > hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub lo: Vec3,
    pub hi: Vec3,
}

impl Aabb {
    /// The empty box: the identity of `union`.
    pub const EMPTY: Aabb = Aabb { lo: Vec3::splat(f32::INFINITY), hi: Vec3::splat(f32::NEG_INFINITY) };

    pub fn new(lo: Vec3, hi: Vec3) -> Self {
        Aabb { lo, hi }
    }

    /// Smallest box holding all `points`.
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Vec3>) -> Self {
        points.into_iter().fold(Aabb::EMPTY, |b, p| b.grow(*p))
    }

    pub fn grow(self, p: Vec3) -> Self {
        Aabb { lo: self.lo.min(p), hi: self.hi.max(p) }
    }

    pub fn union(self, o: Aabb) -> Self {
        Aabb { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }

    /// Intersection; may be empty (`lo > hi` on some axis).
    pub fn intersect(self, o: Aabb) -> Self {
        Aabb { lo: self.lo.max(o.lo), hi: self.hi.min(o.hi) }
    }

    pub fn is_empty(&self) -> bool {
        self.lo.cmpgt(self.hi).any()
    }

    pub fn extent(&self) -> Vec3 {
        self.hi - self.lo
    }

    pub fn center(&self) -> Vec3 {
        (self.lo + self.hi) * 0.5
    }

    /// Surface area; 0 for an empty box.
    pub fn area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// Closed containment test.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.lo).all() && p.cmple(self.hi).all()
    }

    /// Axis (0, 1, 2) of largest extent.
    pub fn longest_axis(&self) -> usize {
        let e = self.extent();
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }

    /// Splits at `pos` along `axis` into (below, above).
    pub fn split(&self, axis: usize, pos: f32) -> (Aabb, Aabb) {
        let mut below = *self;
        let mut above = *self;
        below.hi[axis] = pos;
        above.lo[axis] = pos;
        (below, above)
    }

    /// Parametric interval `[t0, t1]` of `ray` inside the box, clipped to `[ray.t_min, ray.t_max]`.
    /// Exact for direction components of zero (no 0 * inf NaNs): such a ray is inside the slab iff its
    /// origin is. Returns `None` when the ray misses.
    pub fn clip_ray(&self, ray: &Ray) -> Option<(f32, f32)> {
        self.clip_ray_inv(ray, ray.dir.recip())
    }

    /// [`Self::clip_ray`] given the reciprocal direction `inv` (`1 / ray.dir` per component), which
    /// traversal computes anyway; the same result bit for bit.
    #[inline(always)]
    pub fn clip_ray_inv(&self, ray: &Ray, inv: Vec3) -> Option<(f32, f32)> {
        let mut t0 = ray.t_min;
        let mut t1 = ray.t_max;
        for a in 0..3 {
            let o = ray.origin[a];
            let d = ray.dir[a];
            if d == 0.0 {
                if o < self.lo[a] || o > self.hi[a] {
                    return None;
                }
                continue;
            }
            let inv = inv[a];
            let mut tn = (self.lo[a] - o) * inv;
            let mut tf = (self.hi[a] - o) * inv;
            if tn > tf {
                std::mem::swap(&mut tn, &mut tf);
            }
            // Widen by a few ulps so that rays grazing a face are never lost (pbrt-v3's gamma(3)).
            tf *= 1.0 + 2.0 * GAMMA3;
            t0 = t0.max(tn);
            t1 = t1.min(tf);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

/// pbrt's gamma(3) = 3u / (1 - 3u), u = f32 unit roundoff: the bound on error of three flops.
pub const GAMMA3: f32 = 3.0 * (f32::EPSILON * 0.5) / (1.0 - 3.0 * (f32::EPSILON * 0.5));

/// A ray segment `origin + t * dir`, `t` in `[t_min, t_max]`. `dir` need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t_min: f32,
    pub t_max: f32,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray { origin, dir, t_min: 0.0, t_max: f32::INFINITY }
    }

    pub fn segment(origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Self {
        Ray { origin, dir, t_min, t_max }
    }

    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// A closest hit: distance along the ray, primitive (triangle) index and barycentrics of vertices 1 and 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}

/// Per-ray constants of the watertight test: the dominant axis and the shear.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
    origin: Vec3,
}

impl WatertightRay {
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let kz = d.abs().max_position();
        let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
        let dz = d[kz];
        WatertightRay { kz, sx: d[kx] / dz, sy: d[ky] / dz, sz: 1.0 / dz, origin: ray.origin }
    }

    /// The ray's dominant axis: pass it as `KZ` to [`Self::intersect_axis`].
    #[inline(always)]
    pub fn dominant_axis(&self) -> usize {
        self.kz
    }

    /// [`Self::intersect_axis`] with the axis chosen at run time.
    #[inline(always)]
    pub fn intersect(&self, p0: Vec3, p1: Vec3, p2: Vec3, t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
        match self.kz {
            0 => self.intersect_axis::<0>(p0, p1, p2, t_min, t_max),
            1 => self.intersect_axis::<1>(p0, p1, p2, t_min, t_max),
            _ => self.intersect_axis::<2>(p0, p1, p2, t_min, t_max),
        }
    }

    /// Watertight ray/triangle test (Woop, Benthin & Wald 2013): no ray through a shared edge or vertex
    /// slips between two triangles. `KZ` must be [`Self::dominant_axis`]; making it a constant lets the
    /// permutation compile to plain field accesses. Returns `(t, u, v)` for a hit with
    /// `t_min <= t <= t_max` (`u`, `v`: weights of `p1`, `p2`). Triangles seen edge-on never hit.
    ///
    /// The paper swaps x and y when the ray runs toward -z to keep the winding; both windings are
    /// accepted here, and the swap only flips the signs of U, V, W, det and T together, so it is left out.
    #[inline(always)]
    pub fn intersect_axis<const KZ: usize>(
        &self,
        p0: Vec3,
        p1: Vec3,
        p2: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<(f32, f32, f32)> {
        debug_assert_eq!(KZ, self.kz);
        let (kx, ky, kz) = ((KZ + 1) % 3, (KZ + 2) % 3, KZ);
        let a = p0 - self.origin;
        let b = p1 - self.origin;
        let c = p2 - self.origin;
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            // Fall back to double precision on edges, as the paper prescribes.
            (u, v, w) = edge_uvw(ax, ay, bx, by, cx, cy);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let t_scaled = u * (self.sz * a[kz]) + v * (self.sz * b[kz]) + w * (self.sz * c[kz]);
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        if !(t >= t_min && t <= t_max) {
            return None;
        }
        // (u, v, w) weight (p0, p1, p2); report the weights of p1 and p2.
        Some((t, v * inv_det, w * inv_det))
    }
}

impl WatertightRay {
    /// [`Self::intersect`] with a tie rule, for counting crossings: a ray through an edge or vertex
    /// shared by several triangles hits exactly those that hold the ray moved by an infinitesimal
    /// `(e, e^2)` in the sheared plane (simulation of simplicity). Two triangles on either side of a
    /// shared edge (in the ray's view) then give one crossing, not two or none, and a fan around a
    /// vertex gives one, so the parity of the crossings of a closed mesh is exact; at a silhouette edge
    /// both or neither count, which keeps the parity too. Off edges it is [`Self::intersect`].
    pub fn intersect_once(&self, p0: Vec3, p1: Vec3, p2: Vec3, t_min: f32, t_max: f32) -> Option<(f32, f32, f32)> {
        let hit = self.intersect(p0, p1, p2, t_min, t_max)?;
        self.owns_hit(p0, p1, p2).then_some(hit)
    }

    /// For a triangle that [`Self::intersect`] (or a lane of the wide tests, which agree bit for bit)
    /// hits: whether the tie rule of [`Self::intersect_once`] keeps the hit. True unless the ray
    /// passes exactly through an edge or a corner.
    pub fn owns_hit(&self, p0: Vec3, p1: Vec3, p2: Vec3) -> bool {
        // Recompute the sheared corners and edge functions exactly as the test did (a hit is rare
        // next to the tests that miss, so the hot test stays as it is).
        let (kx, ky, kz) = ((self.kz + 1) % 3, (self.kz + 2) % 3, self.kz);
        let shear = |p: Vec3| {
            let q = p - self.origin;
            [q[kx] - self.sx * q[kz], q[ky] - self.sy * q[kz]]
        };
        let (a, b, c) = (shear(p0), shear(p1), shear(p2));
        let (mut u, mut v, mut w) = (c[0] * b[1] - c[1] * b[0], a[0] * c[1] - a[1] * c[0], b[0] * a[1] - b[1] * a[0]);
        if u != 0.0 && v != 0.0 && w != 0.0 {
            return true;
        }
        (u, v, w) = edge_uvw(a[0], a[1], b[0], b[1], c[0], c[1]);
        // The edge of each zero edge function, directed so that the triangle lies on its left
        // (det > 0: the corners run clockwise in the sheared plane). The moved point is inside that
        // edge iff the direction points down, or right when horizontal; a direction of length 0 (an
        // edge along the ray) never owns the point. Negating a difference is exact, so two triangles
        // that share an edge see exactly opposite directions and exactly one of them owns it.
        let cw = u + v + w > 0.0;
        let owns = |from: [f32; 2], to: [f32; 2]| {
            let (dx, dy) = if cw { (from[0] - to[0], from[1] - to[1]) } else { (to[0] - from[0], to[1] - from[1]) };
            dy < 0.0 || (dy == 0.0 && dx > 0.0)
        };
        // `owns(from, to)` takes each edge in the order B->C, C->A, A->B, which runs counter-clockwise
        // when det < 0.
        (u != 0.0 || owns(b, c)) && (v != 0.0 || owns(c, a)) && (w != 0.0 || owns(a, b))
    }
}

/// Four triangles in SoA form for [`WatertightRay::intersect4_axis`]: `v[corner][axis]` holds that
/// coordinate of the four triangles. Unused lanes hold NaN, which never hits.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct TrianglePack {
    pub v: [[Vec4; 3]; 3],
}

impl TrianglePack {
    /// Packs up to four triangles; missing lanes are NaN.
    pub fn new(tris: &[[Vec3; 3]]) -> Self {
        debug_assert!(tris.len() <= 4);
        let mut v = [[Vec4::NAN; 3]; 3];
        for (lane, t) in tris.iter().enumerate() {
            for (corner, p) in t.iter().enumerate() {
                for axis in 0..3 {
                    v[corner][axis][lane] = p[axis];
                }
            }
        }
        TrianglePack { v }
    }
}

/// Result of a four-wide test: lanes with a hit in `mask` (bit i = lane i), and per-lane t, u, v.
#[derive(Clone, Copy, Debug)]
pub struct PackHits {
    pub mask: u32,
    pub t: Vec4,
    pub u: Vec4,
    pub v: Vec4,
}

impl WatertightRay {
    /// The watertight test on four triangles at once (SSE through glam's `Vec4`). Every lane performs
    /// exactly the operations of [`Self::intersect_axis`] in the same order, so each lane's answer is
    /// bit-identical to the scalar test's, which the brute-force reference uses.
    #[inline(always)]
    pub fn intersect4_axis<const KZ: usize>(&self, pack: &TrianglePack, t_min: f32, t_max: f32) -> PackHits {
        self.intersect4_lanes::<KZ>(&pack.v, t_min, t_max)
    }

    /// [`Self::intersect4_axis`] on four lanes given as `v[corner][axis]`, wherever they were loaded from.
    #[inline(always)]
    pub fn intersect4_lanes<const KZ: usize>(&self, v: &[[Vec4; 3]; 3], t_min: f32, t_max: f32) -> PackHits {
        debug_assert_eq!(KZ, self.kz);
        let (kx, ky, kz) = ((KZ + 1) % 3, (KZ + 2) % 3, KZ);
        let (ox, oy, oz) = (Vec4::splat(self.origin[kx]), Vec4::splat(self.origin[ky]), Vec4::splat(self.origin[kz]));
        let (sx, sy, sz) = (Vec4::splat(self.sx), Vec4::splat(self.sy), Vec4::splat(self.sz));
        let [p0, p1, p2] = v;
        let (a_x, a_y, a_z) = (p0[kx] - ox, p0[ky] - oy, p0[kz] - oz);
        let (b_x, b_y, b_z) = (p1[kx] - ox, p1[ky] - oy, p1[kz] - oz);
        let (c_x, c_y, c_z) = (p2[kx] - ox, p2[ky] - oy, p2[kz] - oz);
        let ax = a_x - sx * a_z;
        let ay = a_y - sy * a_z;
        let bx = b_x - sx * b_z;
        let by = b_y - sy * b_z;
        let cx = c_x - sx * c_z;
        let cy = c_y - sy * c_z;
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        let zero = Vec4::ZERO;
        let on_edge = (u.cmpeq(zero) | v.cmpeq(zero) | w.cmpeq(zero)).bitmask();
        if on_edge != 0 {
            // Double precision on edges, lane by lane, as in the scalar test.
            for lane in 0..4 {
                if on_edge & (1 << lane) != 0 {
                    (u[lane], v[lane], w[lane]) = edge_uvw(ax[lane], ay[lane], bx[lane], by[lane], cx[lane], cy[lane]);
                }
            }
        }
        let neg = u.cmplt(zero) | v.cmplt(zero) | w.cmplt(zero);
        let pos = u.cmpgt(zero) | v.cmpgt(zero) | w.cmpgt(zero);
        let det = u + v + w;
        let t_scaled = u * (sz * a_z) + v * (sz * b_z) + w * (sz * c_z);
        let inv_det = Vec4::ONE / det;
        let t = t_scaled * inv_det;
        let inside = !(neg & pos);
        let ok = inside & det.cmpne(zero) & t.cmpge(Vec4::splat(t_min)) & t.cmple(Vec4::splat(t_max));
        PackHits { mask: ok.bitmask(), t, u: v * inv_det, v: w * inv_det }
    }
}

/// The edge functions U, V, W recomputed in double precision from the sheared vertices, for a ray
/// through an edge or vertex of the triangle (one of them is 0 in single precision). Every kernel
/// width calls this one function, so their lanes agree with the scalar test bit for bit.
#[inline]
pub(crate) fn edge_uvw(ax: f32, ay: f32, bx: f32, by: f32, cx: f32, cy: f32) -> (f32, f32, f32) {
    let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
    ((cx * by - cy * bx) as f32, (ax * cy - ay * cx) as f32, (bx * ay - by * ax) as f32)
}

/// Unit geometric normal of a triangle (right-handed winding), zero for a degenerate one.
pub fn triangle_normal(p0: Vec3, p1: Vec3, p2: Vec3) -> Vec3 {
    (p1 - p0).cross(p2 - p0).normalize_or_zero()
}

/// True when the triangle has zero area (collinear or repeated vertices), computed in f64 so that
/// slivers with tiny but real area are kept.
pub fn is_degenerate(p0: Vec3, p1: Vec3, p2: Vec3) -> bool {
    let e1 = (p1 - p0).as_dvec3();
    let e2 = (p2 - p0).as_dvec3();
    e1.cross(e2) == glam::DVec3::ZERO
}

/// Conservative bounds of the part of triangle `tri` inside `cell` (Sutherland-Hodgman clipping).
///
/// Coordinates produced by clipping are widened by a few ulps and then clamped to the triangle's own
/// (exact) bounds and the cell, so the result never misses a part of the triangle and planar triangles
/// stay planar. `None` when the triangle misses the cell.
pub fn clip_triangle_bounds(tri: &[Vec3; 3], cell: &Aabb) -> Option<Aabb> {
    let tb = Aabb::from_points(tri);
    if tb.lo.cmpge(cell.lo).all() && tb.hi.cmple(cell.hi).all() {
        return Some(tb);
    }
    let clamp = tb.intersect(*cell);
    if clamp.is_empty() {
        return None;
    }
    let mut poly = [Vec3::ZERO; 9];
    let mut tmp = [Vec3::ZERO; 9];
    poly[..3].copy_from_slice(tri);
    let mut n = 3;
    for axis in 0..3 {
        for (plane, keep_above) in [(cell.lo[axis], true), (cell.hi[axis], false)] {
            let inside = |p: &Vec3| if keep_above { p[axis] >= plane } else { p[axis] <= plane };
            if poly[..n].iter().all(inside) {
                continue;
            }
            let mut m = 0;
            for i in 0..n {
                let a = poly[i];
                let b = poly[(i + 1) % n];
                let (ia, ib) = (inside(&a), inside(&b));
                if ia {
                    tmp[m] = a;
                    m += 1;
                }
                if ia != ib && m < tmp.len() {
                    let t = (plane - a[axis]) / (b[axis] - a[axis]);
                    let mut q = a + (b - a) * t;
                    q[axis] = plane;
                    tmp[m] = q;
                    m += 1;
                }
            }
            if m == 0 {
                return None;
            }
            std::mem::swap(&mut poly, &mut tmp);
            n = m;
        }
    }
    let b = Aabb::from_points(&poly[..n]);
    let slack = (tb.lo.abs().max(tb.hi.abs())) * (8.0 * f32::EPSILON);
    let widened = Aabb::new(b.lo - slack, b.hi + slack);
    let out = widened.intersect(clamp);
    if out.is_empty() { None } else { Some(out) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watertight_hits_front_and_back_faces_with_correct_t() {
        let (p0, p1, p2) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0));
        for dz in [-1.0f32, 1.0] {
            let ray = Ray::new(Vec3::new(0.25, 0.25, -2.0 * dz), Vec3::new(0.0, 0.0, dz));
            let (t, u, v) = WatertightRay::new(&ray).intersect(p0, p1, p2, 0.0, f32::INFINITY).unwrap();
            assert!((t - 2.0).abs() < 1e-6);
            assert!((u - 0.25).abs() < 1e-6 && (v - 0.25).abs() < 1e-6);
        }
    }

    #[test]
    fn shared_edge_is_hit_by_one_of_two_triangles() {
        let q =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
        for i in 0..=100 {
            let s = i as f32 / 100.0;
            let ray = Ray::new(Vec3::new(s, s, 1.0), Vec3::new(0.0, 0.0, -1.0));
            let w = WatertightRay::new(&ray);
            let a = w.intersect(q[0], q[1], q[2], 0.0, f32::INFINITY).is_some();
            let b = w.intersect(q[0], q[2], q[3], 0.0, f32::INFINITY).is_some();
            assert!(a || b, "ray through the diagonal at {s} fell through");
        }
    }

    #[test]
    fn clip_ray_handles_axis_parallel_rays_on_the_face() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let on_face = Ray::new(Vec3::new(0.0, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(b.clip_ray(&on_face).is_some());
        let outside = Ray::new(Vec3::new(-1e-7, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(b.clip_ray(&outside).is_none());
    }

    #[test]
    fn clipping_shrinks_to_the_part_inside_and_keeps_planar_exact() {
        let tri = [Vec3::new(0.0, 0.0, 1.0), Vec3::new(4.0, 0.0, 1.0), Vec3::new(0.0, 4.0, 1.0)];
        let cell = Aabb::new(Vec3::new(2.0, 2.0, 0.0), Vec3::new(4.0, 4.0, 2.0));
        // The hypotenuse x + y = 4 touches the cell only at (2, 2).
        let b = clip_triangle_bounds(&tri, &cell).unwrap();
        assert!(b.lo.x >= 2.0 && b.hi.x <= 2.0 + 1e-5 && b.hi.y <= 2.0 + 1e-5);
        assert_eq!((b.lo.z, b.hi.z), (1.0, 1.0));
        let away = Aabb::new(Vec3::new(3.0, 3.0, 0.0), Vec3::new(4.0, 4.0, 2.0));
        assert!(clip_triangle_bounds(&tri, &away).is_none());
        let half = Aabb::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 4.0, 2.0));
        let h = clip_triangle_bounds(&tri, &half).unwrap();
        assert_eq!((h.lo.x, h.hi.x, h.lo.y), (0.0, 1.0, 0.0));
        assert!((h.hi.y - 4.0).abs() < 1e-5);
    }

    #[test]
    fn four_wide_test_is_bit_identical_to_the_scalar_test() {
        // Grid coordinates make shared edges, vertices hit exactly and the double-precision fallback.
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) % 9) as f32 * 0.5 - 2.0
        };
        for _ in 0..2000 {
            let mut v = || Vec3::new(next(), next(), next());
            let tris: Vec<[Vec3; 3]> = (0..3).map(|_| [v(), v(), v()]).collect();
            let o = v() * 2.0;
            let ray = Ray::new(o, tris[0][0] - o + Vec3::new(0.0, 0.25 * next(), 0.0));
            if ray.dir == Vec3::ZERO {
                continue;
            }
            let wt = WatertightRay::new(&ray);
            let pack = TrianglePack::new(&tris);
            let h = match wt.dominant_axis() {
                0 => wt.intersect4_axis::<0>(&pack, 0.0, f32::INFINITY),
                1 => wt.intersect4_axis::<1>(&pack, 0.0, f32::INFINITY),
                _ => wt.intersect4_axis::<2>(&pack, 0.0, f32::INFINITY),
            };
            assert_eq!(h.mask & 8, 0, "the padding lane never hits");
            for (lane, t) in tris.iter().enumerate() {
                let s = wt.intersect(t[0], t[1], t[2], 0.0, f32::INFINITY);
                let p = (h.mask & (1 << lane) != 0).then(|| (h.t[lane], h.u[lane], h.v[lane]));
                assert_eq!(
                    s.map(|x| (x.0.to_bits(), x.1.to_bits(), x.2.to_bits())),
                    p.map(|x| (x.0.to_bits(), x.1.to_bits(), x.2.to_bits()))
                );
            }
        }
    }

    #[test]
    fn degenerate_triangles_are_detected() {
        let a = Vec3::ZERO;
        assert!(is_degenerate(a, Vec3::X, Vec3::X * 2.0));
        assert!(is_degenerate(a, a, Vec3::Y));
        assert!(!is_degenerate(a, Vec3::X, Vec3::Y * 1e-20));
    }
}
