//! Point queries on point trees (k nearest, within a radius): exact against brute force, with
//! duplicate points, points on split planes and distances tied on a grid.

use kdsample::kdtree::{BuildParams, BuilderKind, SortedAxes, SortedStop};
use kdsample::neighbours::{PointTree, brute_nearest_k, brute_within};
use kdsample::{Preset, SampleSpec};
use proptest::prelude::*;
use soups::vec3;

mod soups;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(64)
    ))]

    #[test]
    fn k_nearest_and_within_radius_are_brute_forces(
        pts in prop::collection::vec(vec3(), 1..120),
        queries in prop::collection::vec((vec3(), 0usize..200), 1..20),
        k in 1usize..12,
        r in prop_oneof![Just(0.5f32), Just(1.0), 0.0f32..3.0],
        leaf in 1u32..6,
        builder in 0usize..3,
        sampled in any::<bool>(),
    ) {
        let builder = [BuilderKind::Exact, BuilderKind::PRUNED,
            BuilderKind::Sorted { axes: SortedAxes::Longest, stop: SortedStop::Inside }][builder];
        let params = BuildParams { leaf_size: leaf, builder, ..BuildParams::preset(Preset::Fast) };
        let spec = sampled.then(|| SampleSpec::new(30.0, 5).refined());
        let tree = PointTree::build(&pts, &params, spec.as_ref()).unwrap();
        let (mut got, mut inside) = (Vec::new(), Vec::new());
        for (q, i) in queries {
            // Anywhere, or on one of the points (distance 0, and its duplicates tie).
            let q = if i < pts.len() { pts[i] } else { q };
            tree.nearest_k(q, k, &mut got);
            prop_assert_eq!(&got, &brute_nearest_k(&pts, q, k), "k {} at {}", k, q);
            tree.within(q, r, &mut inside);
            prop_assert_eq!(&inside, &brute_within(&pts, q, r), "r {} at {}", r, q);
        }
    }
}

#[test]
fn batch_queries_fill_missing_neighbours_as_ckdtree_does() {
    let pts = [glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y];
    let tree = PointTree::build(&pts, &BuildParams::preset(Preset::Fast), None).unwrap();
    let (d, i) = tree.query(&[glam::Vec3::new(0.9, 0.0, 0.0)], 4);
    assert_eq!(i, [1, 0, 2, 3]);
    assert!((d[0] - 0.1).abs() < 1e-6 && d[3].is_infinite());
    let (splits, idx) = tree.query_ball_point(&[glam::Vec3::ZERO, glam::Vec3::splat(5.0)], 1.0);
    assert_eq!(splits, [0, 3, 3]);
    assert_eq!(idx, [0, 1, 2]);
}
