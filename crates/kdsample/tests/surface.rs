//! Every hit along a ray, closest points and the inside test: exact against brute force on random
//! soups and trees, and the crossing count exact on closed meshes with rays through their edges and
//! vertices.

use glam::Vec3;
use kdsample::geometry::Ray;
use kdsample::kdtree::crossings::{all_hits, brute_all_hits};
use kdsample::kdtree::nearest::{brute_nearest_triangle, nearest_triangle};
use kdsample::kdtree::query::Kernel;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{
    BuildParams, BuilderKind, KdTree, MaxDepth, Preset, SortedAxes, SortedStop, Traversal, TriangleAccel, Triangles,
};
use kdsample::{Accel, SampleSpec, Scene};
use proptest::prelude::*;
use soups::{ray_for, soup, vec3};

mod soups;

/// Trees of every builder, with small leaves and shallow or deep limits.
fn params() -> impl Strategy<Value = BuildParams> {
    let builder = prop_oneof![
        Just(BuilderKind::Exact),
        (2u32..9, 0u32..24).prop_map(|(bins, threshold)| BuilderKind::Binned { bins, threshold }),
        (2u32..9).prop_map(|bins| BuilderKind::Pruned { bins }),
        Just(BuilderKind::Sorted { axes: SortedAxes::Longest, stop: SortedStop::Inside }),
    ];
    (1u32..6, 0u32..30, builder).prop_map(|(leaf, depth, builder)| BuildParams {
        leaf_size: leaf,
        max_depth: if depth == 0 { MaxDepth::Pbrt } else { MaxDepth::Fixed(depth) },
        builder,
        ..BuildParams::pbrt()
    })
}

/// A closed box `[0, n]^3`, each face an n x n grid of unit squares cut along alternating diagonals:
/// integer vertices, so rays with dyadic origins and directions meet its edges and vertices exactly.
fn grid_cube(n: u32) -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    for axis in 0..3 {
        for side in [0.0, n as f32] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: u32, b: u32| {
                        let mut p = Vec3::ZERO;
                        p[axis] = side;
                        p[(axis + 1) % 3] = a as f32;
                        p[(axis + 2) % 3] = b as f32;
                        p
                    };
                    let (p00, p10, p11, p01) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                    if (i + j) % 2 == 0 {
                        tris.extend([[p00, p10, p11], [p00, p11, p01]]);
                    } else {
                        tris.extend([[p00, p10, p01], [p10, p11, p01]]);
                    }
                }
            }
        }
    }
    tris
}

/// The octahedron |x| + |y| + |z| = n, its faces cut into unit triangles with integer corners.
fn grid_octahedron(n: i32) -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    for sx in [-1.0f32, 1.0] {
        for sy in [-1.0f32, 1.0] {
            for sz in [-1.0f32, 1.0] {
                // Face points (a, b, n - a - b), a, b >= 0; flip signs per octant.
                let p = |a: i32, b: i32| Vec3::new(sx * a as f32, sy * b as f32, sz * (n - a - b) as f32);
                for a in 0..n {
                    for b in 0..n - a {
                        tris.push([p(a, b), p(a + 1, b), p(a, b + 1)]);
                        if a + b + 2 <= n {
                            tris.push([p(a + 1, b), p(a + 1, b + 1), p(a, b + 1)]);
                        }
                    }
                }
            }
        }
    }
    tris
}

/// Dyadic directions (every component a multiple of 1/2 up to 2, not all zero).
fn dyadic_dir() -> impl Strategy<Value = Vec3> {
    (-4i32..=4, -4i32..=4, -4i32..=4)
        .prop_filter("non-zero", |&(a, b, c)| (a, b, c) != (0, 0, 0))
        .prop_map(|(a, b, c)| Vec3::new(a as f32, b as f32, c as f32) * 0.5)
}

fn tree_hits(tree: &KdTree, tris: &[[Vec3; 3]], ray: &Ray) -> Vec<kdsample::Hit> {
    let mut hits = Vec::new();
    all_hits(tree, tris, ray, &mut hits);
    hits
}

fn brute_hits(tris: &[[Vec3; 3]], ray: &Ray) -> Vec<kdsample::Hit> {
    let mut hits = Vec::new();
    brute_all_hits(tris, ray, &mut hits);
    hits
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(96)
    ))]

    #[test]
    fn every_hit_along_a_ray_is_brute_forces_every_hit(
        tris in soup(60),
        p in params(),
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3(),
            prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..40),
    ) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        for (kind, i, j, o, d, t_max) in rays {
            let ray = ray_for(&tris, kind, i, j, o * 2.0, d, t_max);
            let got = tree_hits(&tree, &tris, &ray);
            let want = brute_hits(&tris, &ray);
            prop_assert_eq!(&got, &want, "ray {:?}", ray);
            prop_assert!(got.windows(2).all(|w| w[0].t <= w[1].t), "sorted by t");
            // The closest of them is the closest hit, unless a tie rule dropped an edge hit.
            if let Some(first) = got.first() {
                let closest = kdsample::kdtree::query::brute_closest_hit(&tris, &ray).expect("a hit exists");
                prop_assert!(closest.t <= first.t);
            }
        }
    }

    #[test]
    fn every_kernel_and_node_layout_lists_brute_forces_hits(
        tris in soup(60),
        p in params(),
        rays in prop::collection::vec((0u8..6, 0usize..1000, 0usize..3, vec3(), vec3(),
            prop_oneof![Just(f32::INFINITY), 0.0f32..3.0]), 1..30),
    ) {
        let mut accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &p), &tris);
        let rays: Vec<Ray> =
            rays.into_iter().map(|(kind, i, j, o, d, t_max)| ray_for(&tris, kind, i, j, o * 2.0, d, t_max)).collect();
        let mut got = Vec::new();
        for kernel in Kernel::available() {
            for traversal in Traversal::ALL {
                accel.set_kernel(kernel);
                accel.set_traversal(traversal);
                for ray in &rays {
                    accel.all_hits(ray, &tris, &mut got, &mut NoCounters);
                    prop_assert_eq!(&got, &brute_hits(&tris, ray), "{} {:?}: ray {:?}", kernel.name(), traversal, ray);
                }
                // Packets of up to 8 of them (mixed signs, and a coherent bundle around the first).
                let bundle: Vec<Ray> = (0..8)
                    .map(|k| Ray { dir: rays[0].dir + Vec3::new(0.01 * k as f32, -0.005 * k as f32, 0.0), ..rays[0] })
                    .collect();
                let mut bufs: [Vec<kdsample::Hit>; 8] = Default::default();
                for group in rays.chunks(8).chain([bundle.as_slice()]) {
                    accel.all_hits_packet(group, &tris, &mut bufs, &mut NoCounters);
                    for (ray, hits) in group.iter().zip(&bufs) {
                        prop_assert_eq!(hits, &brute_hits(&tris, ray), "{} packet: ray {:?}", kernel.name(), ray);
                    }
                }
            }
        }
    }

    #[test]
    fn a_ray_crosses_a_closed_box_once_from_inside_and_zero_or_two_times_from_outside(
        n in 1u32..4,
        v in (0u32..5, 0u32..5, 0u32..5),
        d in dyadic_dir(),
        back in 1u32..4,
        inside in any::<bool>(),
        p in params(),
    ) {
        let tris = grid_cube(n);
        let tree = KdTree::build(&Triangles(&tris), &p);
        let accel = TriangleAccel::new(tree.clone(), &tris);
        // A grid point, on the surface or not, and a ray through it from a point `back` steps before it.
        let v = Vec3::new(v.0.min(n) as f32, v.1.min(n) as f32, v.2.min(n) as f32);
        let origin = if inside { Vec3::splat(n as f32 * 0.5) } else { v - d * (back as f32 + n as f32 * 2.0) };
        let dir = if inside { v - origin } else { d };
        prop_assume!(dir != Vec3::ZERO);
        let ray = Ray::new(origin, dir);
        let hits = tree_hits(&tree, &tris, &ray);
        prop_assert_eq!(&hits, &brute_hits(&tris, &ray));
        let mut wide = Vec::new();
        accel.all_hits(&ray, &tris, &mut wide, &mut NoCounters);
        prop_assert_eq!(&wide, &hits);
        if inside {
            prop_assert_eq!(hits.len(), 1, "from the centre towards {}: {:?}", v, hits);
        } else {
            prop_assert!(hits.is_empty() || hits.len() == 2, "from {} along {}: {:?}", origin, dir, hits);
        }
    }

    #[test]
    fn a_ray_through_an_octahedrons_vertices_and_edges_crosses_it_once_from_its_centre_and_evenly_from_outside(
        n in 1i32..4,
        a in -3i32..=3, b in -3i32..=3,
        d in dyadic_dir(),
        from_centre in any::<bool>(),
    ) {
        let tris = grid_octahedron(n);
        let tree = KdTree::build(&Triangles(&tris), &BuildParams { leaf_size: 2, ..BuildParams::pbrt() });
        // A point of the surface with integer coordinates (or near it), and rays through it.
        let (a, b) = (a.clamp(-n, n), b.clamp(-n, n));
        let c = (n - a.abs() - b.abs()).max(0);
        let v = Vec3::new(a as f32, b as f32, c as f32);
        let (origin, dir) = if from_centre { (Vec3::ZERO, v) } else { (v - d * (4 * n) as f32, d) };
        prop_assume!(dir != Vec3::ZERO);
        let ray = Ray::new(origin, dir);
        let hits = tree_hits(&tree, &tris, &ray);
        prop_assert_eq!(&hits, &brute_hits(&tris, &ray));
        let inside = from_centre;
        prop_assert_eq!(hits.len() % 2 == 1, inside, "{:?}: {} hits {:?}", ray, hits.len(), hits);
    }

    #[test]
    fn the_nearest_triangle_is_brute_forces_nearest(
        tris in soup(60),
        p in params(),
        points in prop::collection::vec((vec3(), 0u8..4, 0usize..1000), 1..30),
    ) {
        let tree = KdTree::build(&Triangles(&tris), &p);
        let accel = TriangleAccel::new(tree.clone(), &tris);
        for (q, kind, i) in points {
            let t = tris[i % tris.len()];
            // Anywhere, far away, on a vertex, on an edge's midpoint.
            let q = match kind { 0 => q, 1 => q * 40.0, 2 => t[i % 3], _ => (t[0] + t[1]) * 0.5 };
            let want = brute_nearest_triangle(&tris, q);
            prop_assert_eq!(nearest_triangle(&tree, &tris, q), want, "point {}", q);
            prop_assert_eq!(accel.nearest(q, &mut NoCounters), want, "leaf-ordered: point {}", q);
        }
    }
}

#[test]
fn occupancy_of_a_closed_box_is_exact_on_its_grid_planes() {
    let tris = grid_cube(3);
    let scene = scene_of(&tris);
    for preset in Preset::ALL {
        let accel = Accel::build(&scene, &BuildParams::preset(preset)).unwrap();
        // Points on a half-integer lattice around the box: many on the planes of its faces' grid lines.
        let mut pts = Vec::new();
        for x in -2..=8 {
            for y in -2..=8 {
                for z in -2..=8 {
                    pts.push(Vec3::new(x as f32, y as f32, z as f32) * 0.5);
                }
            }
        }
        let on_surface = |p: Vec3| {
            let inside_closed = p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::splat(3.0)).all();
            inside_closed && (p.min_element() == 0.0 || p.max_element() == 3.0)
        };
        pts.retain(|&p| !on_surface(p));
        for nsamples in [1, 3] {
            let occ = accel.occupancy(&pts, nsamples);
            let sd = accel.signed_distances(&pts, nsamples);
            for (k, &p) in pts.iter().enumerate() {
                let inside = p.cmpgt(Vec3::ZERO).all() && p.cmplt(Vec3::splat(3.0)).all();
                assert_eq!(occ[k], inside, "{}: {p} with {nsamples} rays", preset.name());
                assert_eq!(sd[k] < 0.0, inside, "{}: signed distance at {p}", preset.name());
            }
        }
    }
}

#[test]
fn sampled_and_refined_trees_list_the_full_trees_intersections_and_closest_points() {
    let scene = Scene::load("builtin:sphereflake:1").unwrap();
    let params = BuildParams::preset(Preset::Fast);
    let full = Accel::build(&scene, &params).unwrap();
    let c = scene.bounds.center();
    let r = scene.bounds.extent().max_element();
    let rays: Vec<Ray> = (0..500)
        .map(|i| {
            let f = i as f32;
            let o = c + Vec3::new((f * 0.37).sin(), (f * 0.11).cos(), (f * 0.7).sin()) * r;
            Ray::new(o, c + Vec3::new((f * 1.3).cos(), (f * 0.9).sin(), (f * 0.5).cos()) * 0.2 * r - o)
        })
        .collect();
    let points: Vec<Vec3> = rays.iter().map(|r| r.origin * 0.9 + c * 0.1).collect();
    let list = full.list_intersections(&rays);
    let counts = full.count_intersections(&rays);
    assert_eq!(list.ray_splits.len(), rays.len() + 1);
    assert!(list.hits.len() > rays.len(), "most rays cross several spheres: {}", list.hits.len());
    for (i, ray) in rays.iter().enumerate() {
        let (a, b) = (list.ray_splits[i] as usize, list.ray_splits[i + 1] as usize);
        assert_eq!(counts[i] as usize, b - a);
        assert!(list.ray_ids[a..b].iter().all(|&id| id as usize == i));
        assert_eq!(&list.hits[a..b], full.all_hits(ray).as_slice());
        // A ray from outside crosses every closed sphere an even number of times.
        assert_eq!((b - a) % 2, 0, "ray {i}");
        if a < b {
            assert_eq!(Some(list.hits[a]), full.closest_hit(ray), "the first hit is the closest");
        }
    }
    let cps = full.closest_points(&points);
    for spec in [SampleSpec::new(10.0, 3), SampleSpec::new(10.0, 3).refined()] {
        let sampled = Accel::build_sampled(&scene, &params, &spec).unwrap();
        assert_eq!(sampled.list_intersections(&rays), list, "{spec:?}");
        assert_eq!(sampled.closest_points(&points), cps, "{spec:?}");
    }
    let soup = scene.triangle_soup();
    for (p, cp) in points.iter().zip(&cps) {
        let want = brute_nearest_triangle(&soup, *p).unwrap();
        let cp = cp.unwrap();
        assert_eq!((cp.point, cp.prim), (want.point, want.prim));
        assert_eq!(cp.distance, want.dist2_f64.sqrt() as f32);
    }
}

fn scene_of(tris: &[[Vec3; 3]]) -> Scene {
    let positions: Vec<[f32; 3]> = tris.iter().flat_map(|t| t.map(|v| v.to_array())).collect();
    let faces: Vec<[u32; 3]> = (0..tris.len() as u32).map(|i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
    Scene::from_indexed(&positions, &faces).unwrap()
}
