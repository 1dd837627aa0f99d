//! Random triangle soups for the property tests: coordinates on a coarse grid, so that vertices are
//! shared, faces are coplanar and axis-aligned, and rays can run exactly along planes, edges and
//! through vertices, mixed with arbitrary ones.

use glam::Vec3;
use kdsample::geometry::is_degenerate;
use proptest::prelude::*;

/// A grid coordinate (multiples of 0.5 in [-2, 2]) or an arbitrary one in [-2, 2).
pub fn coord() -> impl Strategy<Value = f32> {
    prop_oneof![(-4i32..=4).prop_map(|i| i as f32 * 0.5), -2.0f32..2.0]
}

pub fn vec3() -> impl Strategy<Value = Vec3> {
    (coord(), coord(), coord()).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

/// Up to `max - 1` non-degenerate triangles (at least one).
pub fn soup(max: usize) -> impl Strategy<Value = Vec<[Vec3; 3]>> {
    prop::collection::vec((vec3(), vec3(), vec3()).prop_map(|(a, b, c)| [a, b, c]), 1..max)
        .prop_map(|v| v.into_iter().filter(|t| !is_degenerate(t[0], t[1], t[2])).collect::<Vec<_>>())
        .prop_filter("needs a triangle", |v| !v.is_empty())
}
