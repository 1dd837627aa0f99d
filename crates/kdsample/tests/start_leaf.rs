//! Rays started in a leaf (shadow and bounce rays walking the ropes from the leaf of the hit they
//! leave) answer exactly as brute force does, whatever leaf they are given: the hit's own, any other
//! leaf of the tree, an inner node or a value out of range, in every node order.

use glam::Vec3;
use kdsample::geometry::Ray;
use kdsample::kdtree::layout::NodeOrder;
use kdsample::kdtree::query::{Kernel, brute_any_hit, brute_closest_hit};
use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, KdTree, MaxDepth, Preset, StartLeaf, Traversal, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample::verify::hits_agree;
use proptest::prelude::*;
use soups::{soup, vec3};

mod soups;

fn params() -> impl Strategy<Value = BuildParams> {
    (0usize..Preset::ALL.len(), 1u32..20, 0u32..14, 1u32..4).prop_map(|(preset, leaf, depth, bad)| {
        let base = BuildParams::preset(Preset::ALL[preset]);
        BuildParams {
            leaf_size: leaf,
            max_depth: if depth == 0 { base.max_depth } else { MaxDepth::Fixed(depth) },
            max_bad_refines: bad,
            ..base
        }
    })
}

/// A secondary ray leaving the closest hit of `primary`: from the hit point itself (on the surface,
/// often on a split plane), or pushed off it along the normal by `offset`; towards a vertex, along
/// an axis, or in `d`.
fn secondary(tris: &[[Vec3; 3]], prim: u32, p: Vec3, kind: u8, offset: f32, d: Vec3, t_max: f32) -> Ray {
    let t = tris[prim as usize];
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
    let o = p + n * offset;
    let d = if d.length_squared() < 1e-6 { Vec3::Z } else { d };
    let dir = match kind % 4 {
        0 => d,
        1 => tris[(prim as usize * 7 + 3) % tris.len()][kind as usize % 3] - o, // at another vertex
        2 => {
            let mut a = Vec3::ZERO;
            a[kind as usize % 3] = if d.x < 0.0 { -1.0 } else { 1.0 };
            a // axis-parallel from the surface
        }
        _ => -d,
    };
    let dir = if dir.length_squared() < 1e-12 { Vec3::X } else { dir };
    Ray { t_max, ..Ray::new(o, dir) }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(1500)
    ))]

    #[test]
    fn rays_started_in_any_leaf_answer_as_brute_force(
        tris in soup(70),
        p in params(),
        rays in prop::collection::vec((vec3(), (0usize..1000, 0.0f32..1.0, 0.0f32..1.0, 0u8..4), 0u8..12, prop_oneof![Just(0.0f32), Just(1e-4), Just(-1e-3), 0.0f32..0.3],
            vec3(), prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..16),
    ) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let order = NodeOrder::ALL[rays.len() % NodeOrder::ALL.len()];
        let mut accel = TriangleAccel::with_order(tree, &tris, order);
        let leaves = accel.start_leaves();
        // Node indices past every leaf the accelerator has.
        let nodes = 2 * accel.tree().nodes().len() as u32 + 64;
        for (o, (i, u, v, aim), kind, offset, d, t_max) in rays {
            // At a point of a triangle: inside, on an edge, or at a vertex.
            let t = tris[i % tris.len()];
            let (u, v) = match aim { 0 => (u * 0.5, v * 0.5), 1 => (u, 0.0), 2 => (0.0, 0.0), _ => (1.0 - u, u) };
            let target = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
            let primary = Ray::new(o * 2.0, target - o * 2.0);
            let (hit, at) = accel.closest_hit_leaf(&primary, &mut NoCounters);
            prop_assert!(hits_agree(hit, brute_closest_hit(&tris, &primary)), "tracked primary differs");
            let Some(h) = hit else { continue };
            let ray = secondary(&tris, h.prim, primary.at(h.t), kind, offset, d, t_max);
            let (want, want_any) = (brute_closest_hit(&tris, &ray), brute_any_hit(&tris, &ray));
            // The hit's own leaf, every leaf, an inner node (when there is one), and values out of range.
            let inner = (leaves.len() > 1).then_some(StartLeaf(0)); // the root
            let starts = std::iter::once(at)
                .chain(leaves.iter().copied())
                .chain(inner)
                .chain([StartLeaf::NONE, StartLeaf(nodes), StartLeaf(nodes + 1000)]);
            for s in starts {
                for (w, k) in Traversal::ALL.into_iter().flat_map(|w| Kernel::available().into_iter().map(move |k| (w, k))) {
                    accel.set_traversal(w);
                    accel.set_kernel(k);
                    let a = accel.closest_hit_from(&ray, s, &mut NoCounters);
                    prop_assert!(hits_agree(a, want), "{:?} {:?} from {:?}: tree {:?} brute {:?} ray {:?}", w, k, s, a, want, ray);
                    prop_assert_eq!(accel.any_hit_from(&ray, s, &mut NoCounters), want_any, "{:?} {:?} any from {:?}: ray {:?}", w, k, s, ray);
                }
            }
            accel.set_traversal(Traversal::Binary);
        }
    }
}

/// Shadow rays of a real view, started in their primary hit's leaf, give the same answers in well
/// under the node visits of a walk from the root (so the ropes are used, not the fallback).
#[test]
fn shadow_rays_from_their_hit_leaf_agree_and_visit_fewer_nodes() {
    let scene = Scene::load("builtin:mountain:6").expect("built-in scene");
    let tris = scene.triangle_soup();
    let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::fast()), &tris);
    let b = scene.bounds;
    let (eye, light) =
        (b.center() + b.extent() * Vec3::new(0.3, 0.4, 1.5), b.center() + b.extent() * Vec3::new(-1.0, 2.0, 1.0));
    let (mut root, mut from, mut rays) = (RayCounters::default(), RayCounters::default(), 0);
    for i in 0..64 {
        for j in 0..64 {
            let target = b.lo + b.extent() * Vec3::new(i as f32 / 63.0, j as f32 / 63.0, 0.5);
            let primary = Ray::new(eye, target - eye);
            let (Some(h), at) = accel.closest_hit_leaf(&primary, &mut NoCounters) else { continue };
            let o = primary.at(h.t);
            let shadow = Ray::segment(o, light - o, 1e-4, 1.0);
            let a = accel.any_hit(&shadow, &mut root);
            assert_eq!(accel.any_hit_from(&shadow, at, &mut from), a, "shadow ray {shadow:?}");
            assert_eq!(a, brute_any_hit(&tris, &shadow));
            rays += 1;
        }
    }
    assert!(rays > 1000, "the view sees the terrain ({rays} hits)");
    assert!(
        (from.nodes as f64) < 0.8 * root.nodes as f64,
        "started rays visit {} nodes against {} from the root",
        from.nodes,
        root.nodes
    );
}
