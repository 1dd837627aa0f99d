//! The wide traversal (three-level treelets, `kdtree/wide.rs`) answers every query bit for bit as the
//! binary traversal and brute force do, with each wide step forced (the portable loop under the SSE
//! leaf kernel, AVX2 under the others): full and refined sampled trees of random soups, rays at
//! vertices, along edges, axis-parallel, from inside, lying in a split plane, starting on one, and
//! rays started in a leaf (the ropes walk handing over to the wide walk). Packets of up to eight rays
//! (`kdtree/packet.rs`, every leaf kernel so both lane types) give each ray the single walk's hit and
//! start leaf, bit for bit.

use glam::Vec3;
use kdsample::geometry::{Hit, Ray};
use kdsample::kdtree::query::{Kernel, brute_any_hit, brute_closest_hit};
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, KdTree, MaxDepth, Preset, StartLeaf, Traversal, TriangleAccel, Triangles};
use kdsample::sample::{SampleSpec, sampled_triangles};
use kdsample::scene::Scene;
use kdsample::verify::hits_agree;
use proptest::prelude::*;
use soups::{soup, vec3};

mod soups;

fn params() -> impl Strategy<Value = BuildParams> {
    (0usize..Preset::ALL.len(), 1u32..12, 0u32..30, 1u32..4).prop_map(|(preset, leaf, depth, bad)| {
        let base = BuildParams::preset(Preset::ALL[preset]);
        BuildParams {
            leaf_size: leaf,
            max_depth: if depth == 0 { base.max_depth } else { MaxDepth::Fixed(depth) },
            max_bad_refines: bad,
            ..base
        }
    })
}

/// A ray of one of the awkward kinds; `plane` is an inner node's (axis, split) of the tree, for rays
/// lying in or starting on a split plane.
#[allow(clippy::too_many_arguments)]
fn ray_for(
    tris: &[[Vec3; 3]],
    plane: Option<(usize, f32)>,
    kind: u8,
    i: usize,
    j: usize,
    o: Vec3,
    d: Vec3,
    t_max: f32,
) -> Ray {
    let t = tris[i % tris.len()];
    let (v, w) = (t[j % 3], t[(j + 1) % 3]);
    let axis_dir = |k: usize, s: f32| {
        let mut a = Vec3::ZERO;
        a[k] = s;
        a
    };
    let d = if d.length_squared() < 1e-6 { Vec3::X } else { d };
    let ray = match (kind % 9, plane) {
        (0, _) => Ray::new(o, v - o),                 // at a vertex
        (1, _) => Ray::new(v - (w - v) * 1.5, w - v), // along an edge
        (2, _) => Ray::new(Vec3::new(v.x, v.y, o.z), axis_dir(2, if o.z < 0.0 { 1.0 } else { -1.0 })),
        (3, _) => Ray::new(o * 0.25, d), // from inside
        (4, _) => Ray::new(o, axis_dir(j % 3, if d.x < 0.0 { -1.0 } else { 1.0 })),
        (6, Some((a, s))) => {
            // Lying in a split plane: origin on it, direction along it.
            let (mut oo, mut dd) = (o, d);
            oo[a] = s;
            dd[a] = 0.0;
            let dd = if dd.length_squared() < 1e-6 { axis_dir((a + 1) % 3, 1.0) } else { dd };
            Ray::new(oo, dd)
        }
        (7, Some((a, s))) => {
            // Starting on a split plane, in any direction (often towards a vertex).
            let mut oo = o;
            oo[a] = s;
            Ray::new(oo, if j.is_multiple_of(2) { v - oo } else { d })
        }
        (8, Some((a, s))) => {
            // Crossing a split plane exactly at a vertex lying in it, or grazing it.
            let mut p = v;
            p[a] = s;
            Ray::new(o, p - o)
        }
        _ => Ray::new(o, (t[0] + t[1] + t[2]) / 3.0 - o), // at a centroid
    };
    Ray { t_max, ..ray }
}

fn bits(h: Option<Hit>) -> Option<(u32, u32, u32, u32)> {
    h.map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()))
}

/// Checks every traversal and kernel on `rays` against brute force and the binary walk.
fn check_all(accel: &mut TriangleAccel, tris: &[[Vec3; 3]], rays: &[Ray]) -> Result<(), TestCaseError> {
    for ray in rays {
        let (want, want_any) = (brute_closest_hit(tris, ray), brute_any_hit(tris, ray));
        accel.set_traversal(Traversal::Binary);
        accel.set_kernel(Kernel::Sse4);
        let binary = bits(accel.closest_hit(ray, &mut NoCounters));
        for w in Traversal::ALL {
            accel.set_traversal(w);
            for k in Kernel::available() {
                accel.set_kernel(k);
                let a = accel.closest_hit(ray, &mut NoCounters);
                prop_assert!(hits_agree(a, want), "{:?} {:?}: tree {:?} brute {:?} ray {:?}", w, k, a, want, ray);
                prop_assert_eq!(bits(a), binary, "{:?} {:?} differs from the binary walk: ray {:?}", w, k, ray);
                let (b, at) = accel.closest_hit_leaf(ray, &mut NoCounters);
                prop_assert_eq!(bits(b), binary, "{:?} {:?} tracked: ray {:?}", w, k, ray);
                prop_assert!(at == StartLeaf::NONE || accel.start_leaves().contains(&at));
                prop_assert_eq!(accel.any_hit(ray, &mut NoCounters), want_any, "{:?} {:?} any: ray {:?}", w, k, ray);
            }
        }
    }
    Ok(())
}

/// An inner node's plane of the tree, chosen by `i`.
fn plane_of(tree: &KdTree, i: usize) -> Option<(usize, f32)> {
    let inner: Vec<_> = tree.nodes().iter().filter(|n| !n.is_leaf()).collect();
    (!inner.is_empty()).then(|| {
        let n = inner[i % inner.len()];
        (n.axis(), n.split())
    })
}

type RaySpec = (u8, usize, usize, Vec3, Vec3, f32);

fn ray_specs() -> impl Strategy<Value = Vec<RaySpec>> {
    prop::collection::vec(
        (0u8..9, 0usize..1000, 0usize..3, vec3(), vec3(), prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]),
        1..30,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(192)
    ))]

    #[test]
    fn wide_walks_answer_as_binary_and_brute_force(tris in soup(80), p in params(), specs in ray_specs()) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let rays: Vec<Ray> = specs
            .iter()
            .map(|&(kind, i, j, o, d, t_max)| ray_for(&tris, plane_of(&tree, i + j), kind, i, j, o * 2.0, d, t_max))
            .collect();
        let mut accel = TriangleAccel::new(tree, &tris);
        check_all(&mut accel, &tris, &rays)?;
    }

    #[test]
    fn wide_walks_of_refined_sampled_trees_answer_as_brute_force(
        tris in soup(80),
        p in params(),
        (percent, seed) in (prop_oneof![Just(10.0f64), Just(30.0), Just(60.0)], 0u64..100),
        specs in ray_specs(),
    ) {
        let b = sampled_triangles(&tris, &p, &SampleSpec::new(percent, seed).refined()).unwrap();
        let rays: Vec<Ray> = specs
            .iter()
            .map(|&(kind, i, j, o, d, t_max)| ray_for(&tris, plane_of(&b.tree, i), kind, i, j, o * 2.0, d, t_max))
            .collect();
        let mut accel = TriangleAccel::new(b.tree, &tris);
        check_all(&mut accel, &tris, &rays)?;
    }

    #[test]
    fn wide_walks_started_in_any_leaf_answer_as_brute_force(
        tris in soup(60),
        p in params(),
        specs in ray_specs(),
        (offset, kind2) in (prop_oneof![Just(0.0f32), Just(1e-4), Just(-1e-3)], 0u8..3),
    ) {
        let mut accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &p), &tris);
        let nodes = accel.tree().nodes().len() as u32;
        for &(kind, i, j, o, d, t_max) in &specs {
            let primary = ray_for(&tris, None, kind, i, j, o * 2.0, d, f32::INFINITY);
            accel.set_traversal(Traversal::Wide);
            let (Some(h), at) = accel.closest_hit_leaf(&primary, &mut NoCounters) else { continue };
            let t = tris[h.prim as usize];
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
            let from = primary.at(h.t) + n * offset;
            let dir = match kind2 {
                0 => d,
                1 => t[j % 3] - from,
                _ => -primary.dir,
            };
            let dir = if dir.length_squared() < 1e-12 { Vec3::X } else { dir };
            let ray = Ray { t_max, ..Ray::new(from, dir) };
            let (want, want_any) = (brute_closest_hit(&tris, &ray), brute_any_hit(&tris, &ray));
            for s in [at, StartLeaf((i as u32) % nodes), StartLeaf::NONE, StartLeaf(nodes + 7)] {
                for w in Traversal::ALL {
                    accel.set_traversal(w);
                    for k in Kernel::available() {
                        accel.set_kernel(k);
                        let a = accel.closest_hit_from(&ray, s, &mut NoCounters);
                        prop_assert!(hits_agree(a, want), "{:?} {:?} from {:?}: {:?} vs {:?}, ray {:?}", w, k, s, a, want, ray);
                        prop_assert_eq!(accel.any_hit_from(&ray, s, &mut NoCounters), want_any);
                    }
                }
            }
        }
    }
}

/// A real view's rays through a built-in scene: every traversal and kernel gives the binary walk's
/// answers, and the wide walk takes fewer steps (three levels per step).
#[test]
fn wide_walk_of_a_built_in_scene_agrees_and_takes_fewer_steps() {
    use kdsample::kdtree::traverse::RayCounters;
    let scene = Scene::load("builtin:mountain:5").expect("built-in scene");
    let tris = scene.triangle_soup();
    let mut accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::fast()), &tris);
    let b = scene.bounds;
    let eye = b.center() + b.extent() * Vec3::new(0.3, 0.4, 1.5);
    let rays: Vec<Ray> = (0..48 * 48)
        .map(|k| {
            let target = b.lo + b.extent() * Vec3::new((k % 48) as f32 / 47.0, (k / 48) as f32 / 47.0, 0.5);
            Ray::new(eye, target - eye)
        })
        .collect();
    let mut counts = Vec::new();
    let mut answers = Vec::new();
    for w in Traversal::ALL {
        accel.set_traversal(w);
        for k in Kernel::available() {
            accel.set_kernel(k);
            let mut c = RayCounters::default();
            answers.push(rays.iter().map(|r| bits(accel.closest_hit(r, &mut c))).collect::<Vec<_>>());
            counts.push((w, c));
        }
    }
    assert!(answers.windows(2).all(|a| a[0] == a[1]), "every walk gives the same hits");
    let binary = counts.iter().find(|(w, _)| *w == Traversal::Binary).unwrap().1;
    let wide = counts.iter().find(|(w, _)| *w == Traversal::Wide).unwrap().1;
    assert!(wide.tests <= binary.tests, "no leaf beyond the binary walk's is tested");
    assert!((wide.nodes as f64) < 0.6 * binary.nodes as f64, "wide {} vs binary {} steps", wide.nodes, binary.nodes);
}

/// Packets of the rays (chunks of up to eight, in order, mixing signs and kinds) and of coherent
/// bundles around each ray (one origin, directions a few ulps to a few degrees apart, as a camera's
/// neighbouring pixels), checked ray for ray against the single walk and brute force.
fn check_packets(
    accel: &mut TriangleAccel,
    tris: &[[Vec3; 3]],
    rays: &[Ray],
    spread: f32,
) -> Result<(), TestCaseError> {
    let mut packets: Vec<Vec<Ray>> = rays.chunks(8).map(|c| c.to_vec()).collect();
    for (i, r) in rays.iter().enumerate() {
        let n = 2 + i % 7;
        let jitter = |k: usize| Vec3::new(k as f32, (k * k % 5) as f32, (k % 3) as f32) * spread;
        packets.push((0..n).map(|k| Ray { dir: r.dir + jitter(k) * r.dir.length(), ..*r }).collect());
    }
    accel.set_traversal(Traversal::Binary);
    for k in Kernel::available() {
        accel.set_kernel(k);
        for rs in &packets {
            let got = accel.closest_hits_packet(rs, &mut NoCounters);
            let any = accel.any_hits_packet(rs, &mut NoCounters);
            for (i, ray) in rs.iter().enumerate() {
                let (want, at) = accel.closest_hit_leaf(ray, &mut NoCounters);
                prop_assert!(hits_agree(want, brute_closest_hit(tris, ray)));
                prop_assert_eq!(bits(got[i].0), bits(want), "{:?} packet lane {}: ray {:?}", k, i, ray);
                prop_assert_eq!(got[i].1, at, "{:?} packet lane {} start leaf: ray {:?}", k, i, ray);
                prop_assert_eq!(
                    any >> i & 1 != 0,
                    brute_any_hit(tris, ray),
                    "{:?} packet lane {} any: {:?}",
                    k,
                    i,
                    ray
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(192)
    ))]

    #[test]
    fn packets_answer_every_ray_as_its_single_walk(
        tris in soup(80),
        p in params(),
        specs in ray_specs(),
        spread in prop_oneof![Just(0.0f32), Just(1e-7), Just(1e-3), Just(0.05)],
    ) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let rays: Vec<Ray> = specs
            .iter()
            .map(|&(kind, i, j, o, d, t_max)| ray_for(&tris, plane_of(&tree, i + j), kind, i, j, o * 2.0, d, t_max))
            .collect();
        let mut accel = TriangleAccel::new(tree, &tris);
        check_packets(&mut accel, &tris, &rays, spread)?;
    }

    #[test]
    fn packets_through_refined_sampled_trees_answer_as_single_walks(
        tris in soup(80),
        p in params(),
        (percent, seed) in (prop_oneof![Just(10.0f64), Just(30.0)], 0u64..100),
        specs in ray_specs(),
    ) {
        let b = sampled_triangles(&tris, &p, &SampleSpec::new(percent, seed).refined()).unwrap();
        let rays: Vec<Ray> = specs
            .iter()
            .map(|&(kind, i, j, o, d, t_max)| ray_for(&tris, plane_of(&b.tree, i), kind, i, j, o * 2.0, d, t_max))
            .collect();
        let mut accel = TriangleAccel::new(b.tree, &tris);
        check_packets(&mut accel, &tris, &rays, 1e-3)?;
    }
}
