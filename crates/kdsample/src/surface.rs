//! Queries of a triangle tree beyond the closest hit, after Open3D's `RaycastingScene`: every hit
//! along a ray, the nearest surface point, distances, and inside or outside. Each is exact: it gives
//! what testing every triangle gives.

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{Accel, RayHit};
use crate::geometry::{Hit, Ray, triangle_normal};
use crate::kdtree::packet::LANES;
use crate::kdtree::traverse::NoCounters;

/// Rays or points per parallel task.
const CHUNK: usize = 1024;

/// Every hit of a batch of rays: ray `i`'s hits are `hits[ray_splits[i]..ray_splits[i + 1]]`, sorted by
/// `t` (Open3D's `list_intersections` layout).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Intersections {
    /// `rays.len() + 1` offsets into `hits`.
    pub ray_splits: Vec<u32>,
    /// The ray of each hit.
    pub ray_ids: Vec<u32>,
    pub hits: Vec<RayHit>,
}

impl Intersections {
    /// The flat layout of per-chunk parts, in ray order: each part's hit count per ray and its hits.
    ///
    /// # Panics
    /// If there are 2^32 hits or more (offsets are `u32`, as Open3D's).
    pub(crate) fn from_parts(rays: usize, parts: Vec<(Vec<u32>, Vec<RayHit>)>) -> Intersections {
        let total: usize = parts.iter().map(|p| p.1.len()).sum();
        assert!(total < u32::MAX as usize, "list_intersections: {total} hits do not fit u32 offsets");
        let mut out = Intersections {
            ray_splits: Vec::with_capacity(rays + 1),
            ray_ids: Vec::with_capacity(total),
            hits: Vec::with_capacity(total),
        };
        out.ray_splits.push(0);
        let mut ray = 0u32;
        for (counts, hits) in parts {
            for n in counts {
                let last = *out.ray_splits.last().expect("starts with 0");
                out.ray_splits.push(last + n);
                out.ray_ids.extend(std::iter::repeat_n(ray, n as usize));
                ray += 1;
            }
            out.hits.extend(hits);
        }
        out
    }
}

/// The surface point nearest a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The point, evaluated in f64 and rounded to f32 (within half an ulp per coordinate of the
    /// float64 nearest point of the f32 triangles).
    pub point: Vec3,
    /// The caller's face (as [`RayHit::face`]) and the scene's triangle index.
    pub face: u32,
    pub prim: u32,
    /// Barycentric weights of the triangle's corners 1 and 2 at `point`.
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal of the triangle.
    pub normal: Vec3,
    /// Distance from the query point (the f64 distance, rounded).
    pub distance: f32,
}

/// `n` fixed directions spread over the sphere (a Fibonacci spiral, tilted off the axes), the rays of
/// the inside vote.
pub fn vote_directions(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f32 / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f32 + 0.5;
            Vec3::new(r * phi.cos(), r * phi.sin(), z + 0.3).normalize()
        })
        .collect()
}

/// The axis direction from `p` toward the nearest side of box `b` (for a point outside the box, the
/// side it is beyond: the ray then leaves at once).
fn nearest_side(b: &crate::geometry::Aabb, p: Vec3) -> Vec3 {
    let (lo, hi) = (p - b.lo, b.hi - p);
    let mut best = (f32::INFINITY, Vec3::X);
    for axis in 0..3 {
        for (gap, sign) in [(lo[axis], -1.0), (hi[axis], 1.0)] {
            if gap < best.0 {
                let mut d = Vec3::ZERO;
                d[axis] = sign;
                best = (gap, d);
            }
        }
    }
    best.1
}

impl Accel {
    /// Every hit of `ray` within `[ray.t_min, ray.t_max]`, sorted by `t` (then triangle index), each
    /// triangle once. A ray through an edge or vertex shared by several triangles hits those that hold
    /// the ray moved infinitesimally off it ([`crate::geometry::WatertightRay::intersect_once`]), so it
    /// crosses a closed mesh there exactly once (or, at a silhouette, twice or not at all).
    pub fn all_hits(&self, ray: &Ray) -> Vec<RayHit> {
        let mut hits = Vec::new();
        self.accel.all_hits(ray, &self.tris, &mut hits, &mut NoCounters);
        hits.into_iter().map(|h| self.ray_hit(h)).collect()
    }

    /// The number of hits [`Self::all_hits`] gives, for every ray, in parallel.
    pub fn count_intersections(&self, rays: &[Ray]) -> Vec<u32> {
        rays.par_chunks(CHUNK)
            .flat_map_iter(|c| {
                let mut counts = Vec::with_capacity(c.len());
                self.hits_in_chunk(c, |_, hits| counts.push(hits.len() as u32));
                counts
            })
            .collect()
    }

    /// [`Self::all_hits`] of every ray, in parallel, in Open3D's flat layout.
    ///
    /// # Panics
    /// If there are 2^32 hits or more (offsets are `u32`, as Open3D's).
    pub fn list_intersections(&self, rays: &[Ray]) -> Intersections {
        let parts: Vec<(Vec<u32>, Vec<RayHit>)> = rays
            .par_chunks(CHUNK)
            .map(|c| {
                let (mut counts, mut out) = (Vec::with_capacity(c.len()), Vec::new());
                self.hits_in_chunk(c, |_, hits| {
                    counts.push(hits.len() as u32);
                    out.extend(hits.iter().map(|&h| self.ray_hit(h)));
                });
                (counts, out)
            })
            .collect();
        Intersections::from_parts(rays.len(), parts)
    }

    /// Calls `f(i, hits)` with every hit of each of `rays`, in order: as packets of 8 neighbours
    /// unless [`Self::set_packets`] turned them off (the same hits either way).
    fn hits_in_chunk(&self, rays: &[Ray], mut f: impl FnMut(usize, &[Hit])) {
        if !self.packets() {
            let mut buf = Vec::new();
            for (i, r) in rays.iter().enumerate() {
                self.accel.all_hits(r, &self.tris, &mut buf, &mut NoCounters);
                f(i, &buf);
            }
            return;
        }
        let mut bufs: [Vec<Hit>; LANES] = std::array::from_fn(|_| Vec::new());
        for (k, group) in rays.chunks(LANES).enumerate() {
            self.accel.all_hits_packet(group, &self.tris, &mut bufs, &mut NoCounters);
            for (j, hits) in bufs.iter().take(group.len()).enumerate() {
                f(k * LANES + j, hits);
            }
        }
    }

    /// The surface point nearest `p` (ties go to the lower triangle index); None for a non-finite `p`.
    pub fn closest_point(&self, p: Vec3) -> Option<ClosestPoint> {
        let n = self.accel.nearest(p, &mut NoCounters)?;
        let [p0, p1, p2] = self.tris[n.prim as usize];
        Some(ClosestPoint {
            point: n.point,
            face: self.face_ids[n.prim as usize],
            prim: n.prim,
            u: n.u,
            v: n.v,
            normal: triangle_normal(p0, p1, p2),
            distance: n.dist2_f64.sqrt() as f32,
        })
    }

    /// [`Self::closest_point`] of every point, in parallel, in order.
    pub fn closest_points(&self, points: &[Vec3]) -> Vec<Option<ClosestPoint>> {
        points.par_iter().with_min_len(CHUNK).map(|&p| self.closest_point(p)).collect()
    }

    /// The distance from each point to the surface (NaN for a non-finite point).
    pub fn distances(&self, points: &[Vec3]) -> Vec<f32> {
        points.par_iter().with_min_len(CHUNK).map(|&p| self.closest_point(p).map_or(f32::NAN, |c| c.distance)).collect()
    }

    /// Whether `p` is inside the surface: the ray from `p` crosses it an odd number of times. With
    /// `nsamples` = 1 that ray runs along the axis toward the nearest side of the scene's box (the
    /// shortest walk; on a closed mesh any ray is exact, as crossings at edges and vertices count
    /// once); with more, `nsamples` fixed directions ([`vote_directions`]) vote by majority, for open
    /// meshes, as Open3D's `nsamples`. A point on the surface counts its own crossing, so it may come
    /// out either way (its distance is 0).
    pub fn is_inside(&self, p: Vec3, nsamples: usize) -> bool {
        self.inside_by(p, &vote_directions(nsamples.max(1)))
    }

    /// [`Self::is_inside`] with its vote's directions made once for a batch (one direction: the
    /// axis to the box's nearest side instead).
    fn inside_by(&self, p: Vec3, dirs: &[Vec3]) -> bool {
        let mut buf = Vec::new();
        let mut odd = |d: Vec3| {
            self.accel.all_hits(&Ray::new(p, d), &self.tris, &mut buf, &mut NoCounters);
            buf.len() % 2 == 1
        };
        if dirs.len() <= 1 {
            return odd(nearest_side(&self.tree().bounds(), p));
        }
        let votes = dirs.iter().filter(|&&d| odd(d)).count();
        2 * votes > dirs.len()
    }

    /// [`Self::is_inside`] of every point, in parallel, in order.
    pub fn occupancy(&self, points: &[Vec3], nsamples: usize) -> Vec<bool> {
        let dirs = vote_directions(nsamples.max(1));
        points.par_iter().with_min_len(CHUNK / 4).map(|&p| self.inside_by(p, &dirs)).collect()
    }

    /// The distance to the surface, negative inside ([`Self::is_inside`]), for every point.
    pub fn signed_distances(&self, points: &[Vec3], nsamples: usize) -> Vec<f32> {
        let dirs = vote_directions(nsamples.max(1));
        points
            .par_iter()
            .with_min_len(CHUNK / 4)
            .map(|&p| {
                let d = self.closest_point(p).map_or(f32::NAN, |c| c.distance);
                if self.inside_by(p, &dirs) { -d } else { d }
            })
            .collect()
    }
}
