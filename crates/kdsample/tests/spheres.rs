//! Point clouds as ray targets (each point a sphere): closest hit, any hit and every crossing are
//! exactly brute force's, for rays through centres, tangent to spheres (exactly, on the grid), along
//! the axes, from inside, over segments, and at large coordinates; for every builder, full, sampled
//! and refined.

use glam::Vec3;
use kdsample::geometry::{Ray, Sphere};
use kdsample::kdtree::{BuildParams, BuilderKind, SortedAxes, SortedStop};
use kdsample::spheres::{SphereTree, brute_all_spheres, brute_closest_sphere};
use kdsample::{Preset, SampleSpec};
use proptest::prelude::*;
use soups::vec3;

mod soups;

/// A radius on the grid's steps (so tangent rays along the axes are exact) or arbitrary.
fn radius() -> impl Strategy<Value = f32> {
    prop_oneof![Just(0.5f32), Just(0.25), Just(1.0), 0.01f32..1.5]
}

/// A ray of kind `kind` aimed at sphere `s`: through its centre, tangent to it (along an axis, exactly
/// on the grid, or in any direction), from inside it, along an axis from anywhere, or arbitrary.
fn ray_at(s: Sphere, kind: u8, o: Vec3, d: Vec3, axis: usize) -> Ray {
    let d = if d.length_squared() < 1e-6 { Vec3::X } else { d };
    let unit = |k: usize| Vec3::from_array(std::array::from_fn(|i| (i == k) as u8 as f32));
    match kind % 7 {
        0 => Ray::new(o, s.center - o),
        1 => {
            // Axis-parallel, touching the sphere at c + r e_b (exact when c and r are on the grid).
            let (a, b) = (axis % 3, (axis + 1) % 3);
            let p = s.center + unit(b) * s.radius;
            Ray::new(p - unit(a) * 3.0, unit(a))
        }
        2 => {
            let e = d.cross(Vec3::new(0.3, 0.7, 0.1)).normalize_or(Vec3::Y);
            Ray::new(s.center + e * s.radius - d * 2.0, d)
        }
        3 => Ray::new(s.center + d * (0.3 * s.radius / d.length()), d),
        4 => Ray::new(o, unit(axis % 3) * if d.x < 0.0 { -1.0 } else { 1.0 }),
        5 => Ray::new(s.center - unit(axis % 3) * s.radius, d), // from a point on the sphere
        _ => Ray::new(o, d),
    }
}

fn builder(i: usize) -> BuilderKind {
    [
        BuilderKind::Exact,
        BuilderKind::PRUNED,
        BuilderKind::Binned { bins: 8, threshold: 4 },
        BuilderKind::Sorted { axes: SortedAxes::Longest, stop: SortedStop::Inside },
    ][i % 4]
}

fn check(tree: &SphereTree, spheres: &[Sphere], ray: &Ray) -> Result<(), TestCaseError> {
    let want = brute_closest_sphere(spheres, ray);
    prop_assert_eq!(tree.closest_hit(ray), want, "closest hit of {:?}", ray);
    prop_assert_eq!(tree.any_hit(ray), want.is_some(), "any hit of {:?}", ray);
    prop_assert_eq!(tree.all_hits(ray), brute_all_spheres(spheres, ray), "all hits of {:?}", ray);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(64)
    ))]

    #[test]
    fn sphere_hits_are_brute_forces(
        balls in prop::collection::vec((vec3(), radius()), 1..80),
        rays in prop::collection::vec((0usize..100, 0u8..7, vec3(), vec3(), 0usize..3), 1..24),
        range in prop_oneof![Just((0.0f32, f32::INFINITY)), (0.0f32..2.0, 0.5f32..6.0)],
        uniform in any::<bool>(),
        leaf in 1u32..6,
        builder_i in 0usize..4,
        sampled in 0u8..3,
    ) {
        let centers: Vec<Vec3> = balls.iter().map(|b| b.0).collect();
        let radii: Vec<f32> = if uniform { vec![balls[0].1] } else { balls.iter().map(|b| b.1).collect() };
        let params = BuildParams { leaf_size: leaf, builder: builder(builder_i), ..BuildParams::preset(Preset::Fast) };
        let spec = match sampled {
            0 => None,
            1 => Some(SampleSpec::new(30.0, 5)),
            _ => Some(SampleSpec::new(30.0, 5).refined()),
        };
        let tree = SphereTree::build(&centers, &radii, &params, spec.as_ref()).unwrap();
        let spheres = tree.spheres().to_vec();
        for (i, kind, o, d, axis) in rays {
            let ray = ray_at(spheres[i % spheres.len()], kind, o, d, axis);
            let ray = Ray { t_min: range.0, t_max: range.1.max(range.0), ..ray };
            check(&tree, &spheres, &ray)?;
        }
    }

    #[test]
    fn sphere_hits_are_exact_far_from_the_origin(
        balls in prop::collection::vec((vec3(), radius()), 1..40),
        rays in prop::collection::vec((0usize..100, 0u8..7, vec3(), vec3(), 0usize..3), 1..16),
        scale in prop_oneof![Just(1e-3f32), Just(1e3), Just(1e5)],
    ) {
        // The cloud moved far off the origin and scaled: the f32 inputs lose nothing, the test must not.
        let offset = Vec3::new(3.0, -7.0, 5.0) * scale * 10.0;
        let centers: Vec<Vec3> = balls.iter().map(|b| b.0 * scale + offset).collect();
        let radii: Vec<f32> = balls.iter().map(|b| b.1 * scale).collect();
        let tree = SphereTree::build(&centers, &radii, &BuildParams::preset(Preset::Fast), None).unwrap();
        let spheres = tree.spheres().to_vec();
        for (i, kind, o, d, axis) in rays {
            let ray = ray_at(spheres[i % spheres.len()], kind, o * scale + offset, d, axis);
            check(&tree, &spheres, &ray)?;
        }
    }
}

#[test]
fn a_ray_through_a_row_of_spheres_crosses_each_twice_in_order() {
    let centers: Vec<Vec3> = (0..5).map(|i| Vec3::new(i as f32 * 3.0, 0.0, 0.0)).collect();
    let tree = SphereTree::build(&centers, &[1.0], &BuildParams::preset(Preset::Fast), None).unwrap();
    let ray = Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::X);
    let hits = tree.all_hits(&ray);
    let ts: Vec<f32> = hits.iter().map(|h| h.t).collect();
    assert_eq!(ts, [4.0, 6.0, 7.0, 9.0, 10.0, 12.0, 13.0, 15.0, 16.0, 18.0]);
    assert_eq!(hits.iter().map(|h| h.prim).collect::<Vec<_>>(), [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]);
    let first = tree.closest_hit(&ray).unwrap();
    assert_eq!((first.t, first.prim, first.normal), (4.0, 0, -Vec3::X));
    assert_eq!(tree.count_intersections(&[ray, Ray::new(Vec3::Y * 5.0, Vec3::X)]), [10, 0]);
    let list = tree.list_intersections(&[ray, ray]);
    assert_eq!(list.ray_splits, [0, 10, 20]);
}

#[test]
fn bad_radii_are_refused_with_their_index() {
    let p = BuildParams::preset(Preset::Fast);
    let c = [Vec3::ZERO, Vec3::ONE];
    let err = |r: &[f32]| SphereTree::build(&c, r, &p, None).unwrap_err().to_string();
    assert!(err(&[1.0, 0.0]).contains("radius 1"), "{}", err(&[1.0, 0.0]));
    assert!(err(&[f32::NAN]).contains("radius 0"));
    assert!(err(&[1.0, 1.0, 1.0]).contains("one per point (2), got 3"));
    assert!(SphereTree::build(&[], &[1.0], &p, None).is_err());
}

#[test]
fn point_queries_on_a_sphere_tree_are_the_point_trees() {
    let centers: Vec<Vec3> =
        (0..200).map(|i| Vec3::new((i % 7) as f32, (i % 11) as f32 * 0.5, (i / 13) as f32)).collect();
    let spheres = SphereTree::build(&centers, &[0.3], &BuildParams::preset(Preset::Fast), None).unwrap();
    let mut got = Vec::new();
    for q in [Vec3::ZERO, Vec3::new(3.2, 1.1, 7.7), Vec3::splat(-4.0)] {
        spheres.points().nearest_k(q, 5, &mut got);
        assert_eq!(got, kdsample::neighbours::brute_nearest_k(&centers, q, 5));
    }
}
