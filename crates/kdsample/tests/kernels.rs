//! Every leaf-test kernel (4-, 8- and 16-wide, each forced in turn), under both traversals (binary,
//! and wide with its portable and AVX2 steps), answers every query exactly as
//! the others do and as brute force does, on soups and rays chosen to hit edges, vertices and planes.

use glam::Vec3;
use kdsample::geometry::Ray;
use kdsample::kdtree::query::{Kernel, brute_any_hit, brute_closest_hit};
use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, KdTree, MaxDepth, Traversal, TriangleAccel, Triangles};
use kdsample::verify::hits_agree;
use proptest::prelude::*;
use soups::{soup, vec3};

mod soups;

/// Leaf sizes up to 40 so that leaves of 1..4, 5..8, 9..16 and more triangles all occur, which
/// exercises every width and the masked tail of the 16-wide test.
fn params() -> impl Strategy<Value = BuildParams> {
    (0usize..2, 1u32..40, 0u32..12).prop_map(|(preset, leaf, depth)| {
        let base = if preset == 0 { BuildParams::pbrt() } else { BuildParams::thesis() };
        BuildParams {
            leaf_size: leaf,
            max_depth: if depth == 0 { base.max_depth } else { MaxDepth::Fixed(depth) },
            ..base
        }
    })
}

/// A ray at a vertex, along an edge, axis-parallel through a vertex, from inside, or at a centroid.
fn ray_for(tris: &[[Vec3; 3]], kind: u8, i: usize, o: Vec3, d: Vec3, t_max: f32) -> Ray {
    let t = tris[i % tris.len()];
    let (v, w) = (t[i % 3], t[(i + 1) % 3]);
    let d = if d.length_squared() < 1e-6 { Vec3::Y } else { d };
    let ray = match kind % 5 {
        0 => Ray::new(o, v - o),
        1 => Ray::new(v - (w - v) * 1.5, w - v),
        2 => Ray::new(Vec3::new(v.x, o.y, v.z), Vec3::new(0.0, if o.y < 0.0 { 1.0 } else { -1.0 }, 0.0)),
        3 => Ray::new(o * 0.25, d),
        _ => Ray::new(o, (t[0] + t[1] + t[2]) / 3.0 - o),
    };
    Ray { t_max, ..ray }
}

fn bits(h: Option<kdsample::geometry::Hit>) -> Option<(u32, u32, u32, u32)> {
    h.map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(96)
    ))]

    #[test]
    fn every_kernel_agrees_with_brute_force_and_bit_for_bit_with_the_others(
        tris in soup(80),
        p in params(),
        rays in prop::collection::vec((0u8..5, 0usize..1000, vec3(), vec3(),
            prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..30),
    ) {
        let mut accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &p), &tris);
        for (kind, i, o, d, t_max) in rays {
            let ray = ray_for(&tris, kind, i, o * 2.0, d, t_max);
            let (brute, brute_any) = (brute_closest_hit(&tris, &ray), brute_any_hit(&tris, &ray));
            let mut answer = None;
            for w in Traversal::ALL {
                accel.set_traversal(w);
                // Every leaf kernel (and so both wide steps: portable under SSE, AVX2 under the
                // others) counts the same nodes and tests as the others of its traversal.
                let mut first = None;
                for k in Kernel::available() {
                    accel.set_kernel(k);
                    let mut c = RayCounters::default();
                    let a = accel.closest_hit(&ray, &mut c);
                    prop_assert!(hits_agree(a, brute), "{:?} {:?} closest: tree {:?} brute {:?} ray {:?}", w, k, a, brute, ray);
                    prop_assert_eq!(accel.any_hit(&ray, &mut NoCounters), brute_any, "{:?} {:?} any: ray {:?}", w, k, ray);
                    match first {
                        None => first = Some((bits(a), c)),
                        Some(f) => prop_assert_eq!(f, (bits(a), c), "{:?} {:?} differs from {:?}", w, k, Kernel::Sse4),
                    }
                    match answer {
                        None => answer = Some(bits(a)),
                        Some(b) => prop_assert_eq!(b, bits(a), "{:?} {:?} differs from the binary walk", w, k),
                    }
                }
            }
        }
    }
}

#[test]
fn the_best_kernel_is_available_and_the_default() {
    let tris = [[Vec3::ZERO, Vec3::X, Vec3::Y]];
    let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
    assert!(Kernel::best().is_available());
    assert_eq!(accel.kernel(), Kernel::best());
    assert!(Kernel::available().contains(&Kernel::Sse4));
}
