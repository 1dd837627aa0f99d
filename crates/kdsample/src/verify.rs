//! Checks a tree against brute force on adversarial rays: every query must return what testing every
//! triangle returns.

use glam::Vec3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::Serialize;

use crate::accel::Accelerator;
use crate::geometry::{Aabb, Hit, Ray};
use crate::kdtree::query::BruteForce;
use crate::kdtree::traverse::NoCounters;

/// How a verification ray was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RayKind {
    /// From outside the box toward a random point on a random triangle.
    AtTriangle,
    /// From a random point inside the box in a random direction.
    Inside,
    /// Along an axis, through a vertex or from a random point (so it runs in vertex planes).
    AxisParallel,
    /// From outside the box exactly at a vertex.
    AtVertex,
    /// Along a triangle edge, starting before it.
    AlongEdge,
    /// A secondary ray: from a point on a triangle (or just off it), in a random or axis direction,
    /// traced from the root and also started in the leaf of the hit of a ray arriving at that point
    /// ([`locator`]), as shadow and bounce rays are.
    FromSurface,
}

/// The primary ray whose hit locates a [`RayKind::FromSurface`] ray's start: from outside the box
/// `b`, straight at the ray's origin.
pub fn locator(ray: &Ray, b: &Aabb) -> Ray {
    let (c, d) = (b.center(), b.extent().length().max(f32::MIN_POSITIVE));
    let away = (ray.origin - c).try_normalize().unwrap_or(Vec3::Z);
    let o = c + away * 2.0 * d;
    Ray::new(o, ray.origin - o)
}

/// Makes `n` verification rays for `tris` (in box `b`), deterministically from `seed`.
pub fn make_rays(tris: &[[Vec3; 3]], b: &Aabb, n: usize, seed: u64) -> Vec<(RayKind, Ray)> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let c = b.center();
    let d = b.extent().length().max(f32::MIN_POSITIVE);
    let unit = |rng: &mut Pcg64| loop {
        let v = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let l = v.length_squared();
        if l > 1e-6 && l <= 1.0 {
            return v / l.sqrt();
        }
    };
    let in_box = |rng: &mut Pcg64| {
        let e = b.extent();
        b.lo + Vec3::new(rng.random::<f32>() * e.x, rng.random::<f32>() * e.y, rng.random::<f32>() * e.z)
    };
    let outside = |rng: &mut Pcg64| c + unit(rng) * d * rng.random_range(0.6..2.0);
    // Barycentrics (u, v) of a uniform point on a triangle.
    let bary = |rng: &mut Pcg64| {
        let (u, v) = (rng.random::<f32>(), rng.random::<f32>());
        if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) }
    };
    let at = |t: &[Vec3; 3], (u, v): (f32, f32)| t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
    // A random axis and a unit direction along it, either way.
    let axis_dir = |rng: &mut Pcg64| {
        let axis = rng.random_range(0..3usize);
        let mut dir = Vec3::ZERO;
        dir[axis] = if rng.random::<bool>() { 1.0 } else { -1.0 };
        (axis, dir)
    };
    let mut rays = Vec::with_capacity(n);
    for i in 0..n {
        let tri = tris[rng.random_range(0..tris.len())];
        let kind = [
            RayKind::AtTriangle,
            RayKind::Inside,
            RayKind::AxisParallel,
            RayKind::AtVertex,
            RayKind::AlongEdge,
            RayKind::FromSurface,
        ][i % 6];
        let ray = match kind {
            RayKind::AtTriangle => {
                let target = at(&tri, bary(&mut rng));
                let o = outside(&mut rng);
                Ray::new(o, target - o)
            }
            RayKind::Inside => Ray::new(in_box(&mut rng), unit(&mut rng)),
            RayKind::AxisParallel => {
                let (axis, dir) = axis_dir(&mut rng);
                let sign = dir[axis];
                // Half of them through a vertex exactly, starting outside the box.
                let o = if rng.random::<bool>() {
                    let mut o = tri[rng.random_range(0..3usize)];
                    o[axis] = if sign > 0.0 { b.lo[axis] - 0.1 * d } else { b.hi[axis] + 0.1 * d };
                    o
                } else {
                    in_box(&mut rng)
                };
                Ray::new(o, dir)
            }
            RayKind::AtVertex => {
                let o = outside(&mut rng);
                Ray::new(o, tri[rng.random_range(0..3usize)] - o)
            }
            RayKind::AlongEdge => {
                let k = rng.random_range(0..3usize);
                let (a, e) = (tri[k], tri[(k + 1) % 3]);
                let dir = e - a;
                Ray::new(a - dir * rng.random_range(0.0..2.0f32), dir)
            }
            RayKind::FromSurface => {
                let (u, v) = bary(&mut rng);
                // Inside, on an edge or at a vertex; on the surface or pushed off it either way.
                let uv = [(u, v), (u, 0.0), (0.0, 0.0)][rng.random_range(0..3usize)];
                let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
                let push = [0.0, 1e-4, -1e-4][rng.random_range(0..3usize)] * d;
                let o = at(&tri, uv) + n * push;
                let dir = if rng.random::<bool>() { unit(&mut rng) } else { axis_dir(&mut rng).1 };
                Ray::new(o, dir)
            }
        };
        // Some rays get a finite segment so that any-hit queries see both answers.
        let ray = if rng.random::<f32>() < 0.3 {
            Ray { t_max: rng.random_range(0.0..1.5f32) * d / ray.dir.length(), ..ray }
        } else {
            ray
        };
        rays.push((kind, ray));
    }
    rays
}

/// One disagreement between the tree and brute force.
#[derive(Clone, Debug, Serialize)]
pub struct Mismatch {
    pub index: usize,
    pub kind: RayKind,
    pub query: &'static str,
    pub ray_origin: [f32; 3],
    pub ray_dir: [f32; 3],
    pub tree: Option<(f32, u32)>,
    pub brute: Option<(f32, u32)>,
}

/// Whether two closest-hit answers agree: both miss, or same primitive, or the same `t` within
/// relative 1e-6 (a tie between coincident triangles).
pub fn hits_agree(a: Option<Hit>, b: Option<Hit>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.prim == b.prim || (a.t - b.t).abs() <= 1e-6 * a.t.abs().max(b.t.abs()),
        _ => false,
    }
}

/// Traces every ray through the tree and by brute force (closest hit and any hit), in parallel.
/// [`RayKind::FromSurface`] rays also run started in a leaf (`closest_from`, `any_from`); every ray
/// also runs in a packet (`closest_packet`: bit for bit the single walk's hit; `any_packet`).
pub fn verify<A: Accelerator>(accel: &A, tris: &[[Vec3; 3]], rays: &[(RayKind, Ray)]) -> Vec<Mismatch> {
    verify_with(accel, tris, rays, &|_| {})
}

/// As [`verify`], calling `done(n)` as rays are checked (for progress).
pub fn verify_with<A: Accelerator>(
    accel: &A,
    tris: &[[Vec3; 3]],
    rays: &[(RayKind, Ray)],
    done: &(dyn Fn(u64) + Sync),
) -> Vec<Mismatch> {
    let brute = BruteForce::new(tris);
    let bounds = Aabb::from_points(tris.iter().flatten());
    let mut out: Vec<Mismatch> = rays
        .par_chunks(RAYS_PER_BLOCK)
        .enumerate()
        .flat_map_iter(|(block, chunk)| {
            let plain: Vec<Ray> = chunk.iter().map(|(_, r)| *r).collect();
            let m = check_block(accel, &bounds, block * RAYS_PER_BLOCK, chunk, &plain, &brute.closest_hits(&plain));
            done(chunk.len() as u64);
            m
        })
        .collect();
    out.sort_by_key(|m| m.index);
    out
}

/// Rays per brute-force block: brute force reads the triangles once per block (see `closest_hits`).
const RAYS_PER_BLOCK: usize = 64;

/// Brute force's closest hit of every ray, in parallel: the answers [`verify_against`] checks trees
/// against, computed once when many trees over the same triangles are checked (the brute force
/// dominates on large scenes).
pub fn brute_answers(tris: &[[Vec3; 3]], rays: &[(RayKind, Ray)]) -> Vec<Option<Hit>> {
    let brute = BruteForce::new(tris);
    rays.par_chunks(RAYS_PER_BLOCK)
        .flat_map_iter(|chunk| brute.closest_hits(&chunk.iter().map(|(_, r)| *r).collect::<Vec<_>>()))
        .collect()
}

/// [`verify`] against answers [`brute_answers`] gave for the same triangles and rays (`bounds`: the
/// triangles' box, where the start-locating rays come from).
pub fn verify_against<A: Accelerator>(
    accel: &A,
    bounds: &Aabb,
    rays: &[(RayKind, Ray)],
    answers: &[Option<Hit>],
) -> Vec<Mismatch> {
    assert_eq!(rays.len(), answers.len(), "one brute-force answer per ray");
    rays.par_chunks(RAYS_PER_BLOCK)
        .zip(answers.par_chunks(RAYS_PER_BLOCK))
        .enumerate()
        .flat_map_iter(|(block, (chunk, brute))| {
            let plain: Vec<Ray> = chunk.iter().map(|(_, r)| *r).collect();
            check_block(accel, bounds, block * RAYS_PER_BLOCK, chunk, &plain, brute)
        })
        .collect()
}

/// Every query of a block of rays (the first at `first`; `plain`: the same rays without their kinds)
/// against brute force's closest hits `brute`.
fn check_block<A: Accelerator>(
    accel: &A,
    bounds: &Aabb,
    first: usize,
    chunk: &[(RayKind, Ray)],
    plain: &[Ray],
    brute: &[Option<Hit>],
) -> Vec<Mismatch> {
    let packets = packet_answers(accel, plain);
    let mut m = Vec::new();
    for (j, ((kind, ray), &b)) in chunk.iter().zip(brute).enumerate() {
        let index = first + j;
        let mk = |query, tree, brute| Mismatch {
            index,
            kind: *kind,
            query,
            ray_origin: ray.origin.to_array(),
            ray_dir: ray.dir.to_array(),
            tree,
            brute,
        };
        let a = accel.closest_hit(ray, &mut NoCounters);
        if !hits_agree(a, b) {
            m.push(mk("closest", a.map(|h| (h.t, h.prim)), b.map(|h| (h.t, h.prim))));
        }
        // Brute force's any hit is its closest hit's existence: the first pack that hits
        // within t_max is the same test either way (tested in tree_exact).
        let any_t = accel.any_hit(ray, &mut NoCounters);
        let any_b = b.is_some();
        let f = |x: bool| x.then_some((f32::NAN, u32::MAX));
        if any_t != any_b {
            m.push(mk("any", f(any_t), f(any_b)));
        }
        if packets.0[j] != a.map(|h| (h.t.to_bits(), h.prim)) {
            m.push(mk("closest_packet", a.map(|h| (h.t, h.prim)), b.map(|h| (h.t, h.prim))));
        }
        if (packets.1 >> j & 1 != 0) != any_b {
            m.push(mk("any_packet", f(packets.1 >> j & 1 != 0), f(any_b)));
        }
        if *kind == RayKind::FromSurface {
            let start = accel.closest_hit_leaf(&locator(ray, bounds), &mut NoCounters).1;
            let a = accel.closest_hit_from(ray, start, &mut NoCounters);
            if !hits_agree(a, b) {
                m.push(mk("closest_from", a.map(|h| (h.t, h.prim)), b.map(|h| (h.t, h.prim))));
            }
            let any_t = accel.any_hit_from(ray, start, &mut NoCounters);
            if any_t != any_b {
                m.push(mk("any_from", f(any_t), f(any_b)));
            }
        }
    }
    m
}

/// Every ray's closest hit (as `(t bits, primitive)`) and any hit (bit i) traced in packets: the
/// block's rays grouped by direction signs, eight at a time, so that the packets are full although the
/// rays are not coherent. The answers must be bit for bit the single walk's.
fn packet_answers<A: Accelerator>(accel: &A, rays: &[Ray]) -> (Vec<Option<(u32, u32)>>, u64) {
    assert!(rays.len() <= 64);
    let mut order: Vec<usize> = (0..rays.len()).collect();
    order.sort_by_key(|&i| crate::kdtree::packet::neg_bits(&rays[i]));
    let (mut closest, mut any) = (vec![None; rays.len()], 0u64);
    for group in order.chunks(crate::kdtree::packet::LANES) {
        let rs: Vec<Ray> = group.iter().map(|&i| rays[i]).collect();
        let hits = accel.closest_hits_packet(&rs, &mut NoCounters);
        let blocked = accel.any_hits_packet(&rs, &mut NoCounters);
        for (k, &i) in group.iter().enumerate() {
            closest[i] = hits[k].0.map(|h| (h.t.to_bits(), h.prim));
            any |= ((blocked >> k & 1) as u64) << i;
        }
    }
    (closest, any)
}

/// Checks a tree over points: every point is referenced by exactly one leaf, and that leaf's cell
/// contains it. Returns the indices of the points that fail.
pub fn verify_points(tree: &crate::kdtree::KdTree, pts: &[Vec3]) -> Vec<usize> {
    let mut refs = vec![0u32; pts.len()];
    let mut outside = vec![false; pts.len()];
    for (node, cell) in tree.leaf_cells() {
        for &p in tree.leaf_prims(&tree.nodes[node]) {
            refs[p as usize] += 1;
            outside[p as usize] |= !cell.contains(pts[p as usize]);
        }
    }
    (0..pts.len()).filter(|&i| refs[i] != 1 || outside[i]).collect()
}
