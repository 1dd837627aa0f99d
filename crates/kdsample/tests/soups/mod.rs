//! Random triangle soups for the property tests: coordinates on a coarse grid, so that vertices are
//! shared, faces are coplanar and axis-aligned, and rays can run exactly along planes, edges and
//! through vertices, mixed with arbitrary ones.

use glam::Vec3;
use kdsample::geometry::{Ray, is_degenerate};
use proptest::prelude::*;

/// A grid coordinate (multiples of 0.5 in [-2, 2]) or an arbitrary one in [-2, 2).
pub fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![(-4i32..=4).prop_map(|i| i as f32 * 0.5), -2.0f32..2.0]
}

pub fn vec3() -> impl Strategy<Value = Vec3> {
    (coord(), coord(), coord()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Up to `max - 1` non-degenerate triangles (at least one).
#[allow(dead_code)] // the point tests use only the coordinates
pub fn soup(max: usize) -> impl Strategy<Value = Vec<[Vec3; 3]>> {
    prop::collection::vec((vec3(), vec3(), vec3()).prop_map(|(a, b, c)| [a, b, c]), 1..max)
        .prop_map(|v| v.into_iter().filter(|t| !is_degenerate(t[0], t[1], t[2])).collect::<Vec<_>>())
        .prop_filter("needs a triangle", |v| !v.is_empty())
}

/// A ray of one of the awkward kinds, built from the soup's own vertices where it helps.
#[allow(dead_code)] // not every test file that includes the soups casts these rays
pub fn ray_for(tris: &[[Vec3; 3]], kind: u8, i: usize, j: usize, o: Vec3, d: Vec3, t_max: f32) -> Ray {
    let t = tris[i % tris.len()];
    let v = t[j % 3];
    let w = t[(j + 1) % 3];
    let axis_dir = |k: usize, s: f32| {
        let mut a = Vec3::ZERO;
        a[k] = s;
        a
    };
    let d = if d.length_squared() < 1e-6 { Vec3::X } else { d };
    let ray = match kind % 6 {
        0 => Ray::new(o, v - o),                 // at a vertex
        1 => Ray::new(v - (w - v) * 1.5, w - v), // along an edge
        2 => Ray::new(Vec3::new(v.x, v.y, o.z), axis_dir(2, if o.z < 0.0 { 1.0 } else { -1.0 })), // axis-parallel through a vertex
        3 => Ray::new(o * 0.25, d),                                                               // from inside
        4 => Ray::new(o, axis_dir(j % 3, if d.x < 0.0 { -1.0 } else { 1.0 })), // axis-parallel from anywhere
        _ => Ray::new(o, (t[0] + t[1] + t[2]) / 3.0 - o),                      // at a centroid
    };
    Ray { t_max, ..ray }
}
