//! Secondary rays shared by the renderer and the experiment: the facing normal of a hit and one
//! cosine-weighted diffuse bounce ray (Malley's method), built as `shade.rs`'s `trace` builds it.

use glam::Vec3;
use rand::{Rng, RngExt};

use kdsample::geometry::{Ray, triangle_normal};

/// The unit geometric normal of triangle `tri`, turned to face against `dir` (toward the ray's origin).
pub fn facing_normal(tri: &[Vec3; 3], dir: Vec3) -> Vec3 {
    let n = triangle_normal(tri[0], tri[1], tri[2]);
    if n.dot(dir) > 0.0 { -n } else { n }
}

/// A cosine-weighted direction about unit `n` from two uniform numbers in [0, 1).
pub fn cosine_direction(n: Vec3, r1: f32, r2: f32) -> Vec3 {
    let (s, phi) = (r1.sqrt(), std::f32::consts::TAU * r2);
    let (t1, t2) = n.any_orthonormal_pair();
    (t1 * (s * phi.cos()) + t2 * (s * phi.sin()) + n * (1.0 - r1).max(0.0).sqrt()).normalize()
}

/// The diffuse bounce ray of a hit at `t` on `ray` with facing normal `n`: origin pushed off the surface
/// by 1e-4 of the scene diagonal `diag`, direction cosine-weighted about `n` from two draws of `rng`.
pub fn bounce_ray(ray: &Ray, t: f32, n: Vec3, diag: f32, rng: &mut impl Rng) -> Ray {
    let (r1, r2): (f32, f32) = (rng.random(), rng.random());
    let dir = cosine_direction(n, r1, r2);
    Ray::new(ray.at(t) + 1e-4 * diag * n, dir)
}
