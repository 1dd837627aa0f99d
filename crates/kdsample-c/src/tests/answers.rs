//! Answers through the C API equal the Rust library's (same tree) and brute force's, for single rays,
//! packets, batches on any thread count, rays started in leaves, several geometries, saved trees.

use glam::Vec3;
use kd::kdtree::query::BruteForce;
use kd::{Accel, BuildParams, Ray, Scene};
use proptest::prelude::*;

use super::*;

const SPEC: &str = "builtin:mountain:4";

/// A ray through `p` from `o` (kept a C ray), its bounds `tnear`..`tfar`.
fn ray(o: Vec3, p: Vec3, tnear: f32, tfar: f32) -> KdsRay {
    KdsRay { org: o.to_array(), dir: (p - o).to_array(), tnear, tfar }
}

/// Rays a demanding caller sends: random, axis-parallel, through vertices and edge midpoints, grazing
/// a triangle's plane, starting inside the box, bounded segments, and invalid ones (which miss).
fn ray_strategy(scene: &Scene) -> impl Strategy<Value = KdsRay> + use<> {
    let b = scene.bounds;
    let (lo, hi, d) = (b.lo, b.hi, b.extent().length());
    let tris = scene.triangle_soup();
    let n = tris.len();
    let point = move |u: [f32; 3]| lo + (hi - lo) * Vec3::from_array(u);
    let unit = || prop::array::uniform3(0.0f32..1.0);
    let tris2 = tris.clone();
    prop_oneof![
        // Random through the box, from outside.
        (unit(), unit()).prop_map(move |(a, p)| ray(point(a) + Vec3::splat(d), point(p), 0.0, f32::INFINITY)),
        // Axis-parallel, from inside the box.
        (unit(), 0usize..6).prop_map(move |(a, k)| {
            let mut dir = [0.0; 3];
            dir[k % 3] = if k < 3 { 1.0 } else { -1.0 };
            KdsRay { org: point(a).to_array(), dir, tnear: 0.0, tfar: f32::INFINITY }
        }),
        // Through a vertex or an edge midpoint, from above.
        (0..n, 0usize..6, unit()).prop_map(move |(t, k, a)| {
            let [p0, p1, p2] = tris[t];
            let target = [p0, p1, p2, 0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p0)][k];
            ray(point(a) + Vec3::new(0.0, d, 0.0), target, 0.0, f32::INFINITY)
        }),
        // Grazing: in a triangle's plane, across it.
        (0..n, 0.0f32..1.0).prop_map(move |(t, s)| {
            let [p0, p1, p2] = tris2[t];
            let from = p0 + (p0 - p1) * 2.0;
            ray(from, p1 + (p2 - p1) * s, 0.0, f32::INFINITY)
        }),
        // Segments: bounded on both sides.
        (unit(), unit(), 0.0f32..0.5, 0.5f32..1.5).prop_map(move |(a, p, t0, t1)| ray(point(a), point(p), t0, t1)),
        // Invalid: NaN, infinite, zero direction, tnear > tfar, negative tnear.
        (unit(), 0usize..5).prop_map(move |(a, k)| {
            let o = point(a).to_array();
            match k {
                0 => KdsRay { org: [f32::NAN, 0.0, 0.0], dir: [0.0, -1.0, 0.0], tnear: 0.0, tfar: 1e30 },
                1 => KdsRay { org: o, dir: [f32::INFINITY, -1.0, 0.0], tnear: 0.0, tfar: 1e30 },
                2 => KdsRay { org: o, dir: [0.0; 3], tnear: 0.0, tfar: 1e30 },
                3 => KdsRay { org: o, dir: [0.0, -1.0, 0.0], tnear: 2.0, tfar: 1.0 },
                _ => KdsRay { org: o, dir: [0.0, -1.0, 0.0], tnear: -1.0, tfar: f32::NAN },
            }
        }),
    ]
}

/// What the Rust library answers for a C ray (None: the API defines it as a miss).
fn rust_ray(r: &KdsRay) -> Option<Ray> {
    let (o, d) = (Vec3::from_array(r.org), Vec3::from_array(r.dir));
    (o.is_finite() && d.is_finite() && d != Vec3::ZERO && r.tnear >= 0.0 && r.tnear <= r.tfar)
        .then(|| Ray::segment(o, d, r.tnear, r.tfar))
}

struct Fixture {
    scene: Scene,
    accel: Accel,
    brute: BruteForce,
    tree: *mut KdsTree,
}

// SAFETY (tests): the tree is immutable and its queries are Sync.
unsafe impl Sync for Fixture {}
unsafe impl Send for Fixture {}

fn fixture() -> &'static Fixture {
    static F: std::sync::OnceLock<Fixture> = std::sync::OnceLock::new();
    F.get_or_init(|| {
        let scene = Scene::load(SPEC).unwrap();
        let (v, i) = arrays(SPEC);
        let s = scene_of(&v, &i);
        let tree = build(s, None);
        unsafe { kds_scene_release(s) };
        let accel = Accel::build(&scene, &BuildParams::fast()).unwrap();
        let brute = BruteForce::new(&scene.triangle_soup());
        Fixture { scene, accel, brute, tree }
    })
}

fn c_hit(tree: *const KdsTree, r: &KdsRay) -> KdsHit {
    let mut h = KdsHit::MISS;
    assert_eq!(unsafe { kds_intersect1(tree, r, &mut h) }, KdsStatus::KDS_OK);
    h
}

/// The C hit equals the Rust library's and brute force's t (ids and barycentrics from the same tree).
fn check(f: &Fixture, r: &KdsRay, h: &KdsHit) {
    let want = rust_ray(r).and_then(|ray| f.accel.closest_hit(&ray));
    let brute = rust_ray(r).and_then(|ray| f.brute.closest_hit(&ray));
    assert_eq!(want.map(|h| h.t), brute.map(|h| h.t), "the Rust library against brute force");
    match want {
        None => assert_eq!(*h, KdsHit::MISS),
        Some(w) => {
            assert_eq!((h.t, h.prim_id, h.geom_id, h.u, h.v), (w.t, w.face, 0, w.u, w.v), "{r:?}");
            assert_eq!(h.ng, w.normal.to_array());
            assert_ne!(h.start_leaf, KDS_INVALID_ID);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn single_rays_packets_and_batches_answer_as_the_rust_library_and_brute_force(
        rays in prop::collection::vec(ray_strategy(&fixture().scene), 1..40)
    ) {
        let f = fixture();
        let hits: Vec<KdsHit> = rays.iter().map(|r| c_hit(f.tree, r)).collect();
        for (r, h) in rays.iter().zip(&hits) {
            check(f, r, h);
            let mut occ = 9u8;
            assert_eq!(unsafe { kds_occluded1(f.tree, r, &mut occ) }, KdsStatus::KDS_OK);
            let want = rust_ray(r).is_some_and(|ray| f.brute.any_hit(&ray));
            assert_eq!(occ, u8::from(want));
        }
        // Packets of every size up to 8.
        for chunk in rays.chunks(8) {
            let mut out = vec![KdsHit::MISS; chunk.len()];
            assert_eq!(unsafe { kds_intersect8(f.tree, chunk.as_ptr(), chunk.len(), out.as_mut_ptr()) }, KdsStatus::KDS_OK);
            let start = rays.as_ptr() as usize;
            let k = (chunk.as_ptr() as usize - start) / size_of::<KdsRay>();
            assert_eq!(out, hits[k..k + chunk.len()]);
            let mut mask = 0u32;
            assert_eq!(unsafe { kds_occluded8(f.tree, chunk.as_ptr(), chunk.len(), &mut mask) }, KdsStatus::KDS_OK);
            for (j, h) in out.iter().enumerate() {
                let want = rust_ray(&chunk[j]).is_some_and(|ray| f.brute.any_hit(&ray));
                assert_eq!(mask >> j & 1 != 0, want);
                let _ = h;
            }
        }
        // Batches: packets and one by one, on the global pool, one thread and two.
        for (flags, threads) in [(KDS_BATCH_DEFAULT, 0), (KDS_BATCH_ONE_BY_ONE, 1), (KDS_BATCH_DEFAULT, 2)] {
            let mut out = vec![KdsHit::MISS; rays.len()];
            let st = unsafe { kds_intersect(f.tree, rays.as_ptr(), rays.len(), out.as_mut_ptr(), flags, threads) };
            assert_eq!(st, KdsStatus::KDS_OK);
            assert_eq!(out, hits);
            let mut occ = vec![7u8; rays.len()];
            let st = unsafe { kds_occluded(f.tree, rays.as_ptr(), rays.len(), occ.as_mut_ptr(), flags, threads) };
            assert_eq!(st, KdsStatus::KDS_OK);
            for (r, o) in rays.iter().zip(&occ) {
                assert_eq!(*o, u8::from(rust_ray(r).is_some_and(|ray| f.brute.any_hit(&ray))));
            }
        }
    }

    #[test]
    fn rays_started_in_a_hits_leaf_answer_as_from_the_root(
        rays in prop::collection::vec(ray_strategy(&fixture().scene), 1..40),
        to in prop::array::uniform3(0.0f32..1.0),
    ) {
        let f = fixture();
        let b = f.scene.bounds;
        let target = b.lo + b.extent() * Vec3::from_array(to) + Vec3::new(0.0, b.extent().length(), 0.0);
        let mut second = Vec::new();
        let mut starts = Vec::new();
        for r in &rays {
            let h = c_hit(f.tree, r);
            if h.geom_id == KDS_INVALID_ID {
                continue;
            }
            // From just off the hit toward a point above the box: a shadow ray, and the same as a bounce.
            let p = Vec3::from_array(r.org) + Vec3::from_array(r.dir) * h.t;
            let n = Vec3::from_array(h.ng);
            let n = if n.dot(Vec3::from_array(r.dir)) > 0.0 { -n } else { n };
            let o = p + n * 1e-4 * b.extent().length();
            second.push(ray(o, target, 0.0, 1.0));
            starts.push(h.start_leaf);
        }
        for (r, &s) in second.iter().zip(&starts) {
            let (mut a, mut b2) = (9u8, 9u8);
            assert_eq!(unsafe { kds_occluded1_from(f.tree, r, s, &mut a) }, KdsStatus::KDS_OK);
            assert_eq!(unsafe { kds_occluded1(f.tree, r, &mut b2) }, KdsStatus::KDS_OK);
            assert_eq!(a, b2);
            assert_eq!(a, u8::from(f.brute.any_hit(&rust_ray(r).unwrap())));
            let mut h = KdsHit::MISS;
            assert_eq!(unsafe { kds_intersect1_from(f.tree, r, s, &mut h) }, KdsStatus::KDS_OK);
            let root = c_hit(f.tree, r);
            assert_eq!((h.t, h.prim_id, h.geom_id), (root.t, root.prim_id, root.geom_id));
        }
        let mut occ = vec![7u8; second.len()];
        let st = unsafe { kds_occluded_from(f.tree, second.as_ptr(), starts.as_ptr(), second.len(), occ.as_mut_ptr(), 2) };
        assert_eq!(st, KdsStatus::KDS_OK);
        let mut hits = vec![KdsHit::MISS; second.len()];
        let st = unsafe { kds_intersect_from(f.tree, second.as_ptr(), starts.as_ptr(), second.len(), hits.as_mut_ptr(), 0) };
        assert_eq!(st, KdsStatus::KDS_OK);
        for ((r, o), h) in second.iter().zip(&occ).zip(&hits) {
            assert_eq!(*o, u8::from(f.brute.any_hit(&rust_ray(r).unwrap())));
            assert_eq!(h.t, c_hit(f.tree, r).t);
        }
    }
}

#[test]
fn a_batch_of_many_rays_on_many_threads_matches_one_by_one() {
    let f = fixture();
    let (v, i) = arrays(SPEC);
    let _ = (v, i);
    let view = kd::scene::view::StandardView::new(&f.accel.tree().bounds()).with_size(96, 80);
    let rays: Vec<KdsRay> = view
        .primary_rays()
        .iter()
        .map(|r| KdsRay { org: r.origin.to_array(), dir: r.dir.to_array(), tnear: r.t_min, tfar: r.t_max })
        .collect();
    let one: Vec<KdsHit> = rays.iter().map(|r| c_hit(f.tree, r)).collect();
    assert!(one.iter().filter(|h| h.geom_id == 0).count() > rays.len() / 4, "the view sees the scene");
    // Four threads query the one tree at once.
    std::thread::scope(|s| {
        for t in 0..4u32 {
            let (rays, one) = (&rays, &one);
            s.spawn(move || {
                let mut out = vec![KdsHit::MISS; rays.len()];
                let flags = if t % 2 == 0 { KDS_BATCH_DEFAULT } else { KDS_BATCH_ONE_BY_ONE };
                let st = unsafe { kds_intersect(f.tree, rays.as_ptr(), rays.len(), out.as_mut_ptr(), flags, t % 3) };
                assert_eq!(st, KdsStatus::KDS_OK);
                assert_eq!(&out, one);
            });
        }
    });
}

#[test]
fn several_geometries_report_their_own_ids_and_face_numbers() {
    // Geometry 0: a unit square at z = 0 (two triangles); geometry 1: a file with a quad at z = -1 (its
    // two fan triangles, numbered as the loader's triangle list); geometry 2: the same square at z = -2 given with a 16-byte stride.
    let square = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];
    let strided: Vec<f32> = square.chunks(3).flat_map(|p| [p[0], p[1], p[2] - 2.0, 99.0]).collect();
    let idx = [0u32, 1, 2, 0, 2, 3];
    let dir = std::env::temp_dir().join(format!("kdsample-c-geoms-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let obj = dir.join("quad.obj");
    std::fs::write(&obj, "v 0 0 -1\nv 1 0 -1\nv 1 1 -1\nv 0 1 -1\nf 1 2 3 4\n").unwrap();
    let mut scene = std::ptr::null_mut();
    let mut ids = [9u32; 3];
    unsafe {
        kds_scene_new(&mut scene);
        assert_eq!(
            kds_scene_add_triangles(scene, square.as_ptr(), 4, 12, idx.as_ptr(), 2, 0, &mut ids[0]),
            KdsStatus::KDS_OK
        );
        let path = c(obj.to_str().unwrap());
        assert_eq!(kds_scene_add_file(scene, path.as_ptr(), &mut ids[1]), KdsStatus::KDS_OK, "{}", last_error());
        assert_eq!(
            kds_scene_add_triangles(scene, strided.as_ptr(), 4, 16, idx.as_ptr(), 2, 12, &mut ids[2]),
            KdsStatus::KDS_OK
        );
    }
    assert_eq!(ids, [0, 1, 2]);
    let mut o = options();
    o.preset = KDS_PRESET_PBRT;
    let tree = build(scene, Some(&o));
    let down =
        |x: f32, y: f32, tnear: f32| KdsRay { org: [x, y, 1.0], dir: [0.0, 0.0, -1.0], tnear, tfar: f32::INFINITY };
    // Past the first square (tnear 1.5), past the second (2.5).
    for (r, want) in [
        (down(0.8, 0.2, 0.0), (0, 0, 1.0)),
        (down(0.2, 0.8, 0.0), (0, 1, 1.0)),
        (down(0.2, 0.8, 1.5), (1, 1, 2.0)),
        (down(0.8, 0.2, 1.5), (1, 0, 2.0)),
        (down(0.2, 0.8, 2.5), (2, 1, 3.0)),
    ] {
        let h = c_hit(tree, &r);
        assert_eq!((h.geom_id, h.prim_id, h.t), want, "{r:?}");
    }
    let mut stats = KdsTreeStats::default();
    assert_eq!(unsafe { kds_tree_stats(tree, &mut stats) }, KdsStatus::KDS_OK);
    assert_eq!((stats.triangles, stats.geometries), (6, 3));
    assert_eq!(stats.nodes, stats.inner_nodes + stats.leaves);
    // Saved and loaded, with the geometries.
    let saved = c(dir.join("tree.kdtree").to_str().unwrap());
    let mut loaded = std::ptr::null_mut();
    unsafe {
        assert_eq!(kds_tree_save(tree, saved.as_ptr()), KdsStatus::KDS_OK, "{}", last_error());
        assert_eq!(kds_tree_load(saved.as_ptr(), &mut loaded), KdsStatus::KDS_OK, "{}", last_error());
    }
    for r in [down(0.8, 0.2, 0.0), down(0.2, 0.8, 1.5), down(0.2, 0.8, 2.5)] {
        assert_eq!(c_hit(loaded, &r), c_hit(tree, &r));
    }
    unsafe {
        kds_tree_release(loaded);
        kds_tree_release(tree);
        kds_scene_release(scene);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sampled_and_refined_builds_give_the_full_trees_answers() {
    let f = fixture();
    let (v, i) = arrays(SPEC);
    let scene = scene_of(&v, &i);
    let mut o = options();
    o.sample_percent = 10.0;
    o.refine = 1;
    o.seed = 7;
    o.threads = 1;
    let sampled = build(scene, Some(&o));
    let mut stats = KdsTreeStats::default();
    assert_eq!(unsafe { kds_tree_stats(sampled, &mut stats) }, KdsStatus::KDS_OK);
    assert_eq!(stats.sample_percent, 10.0);
    let view = kd::scene::view::StandardView::new(&f.accel.tree().bounds()).with_size(40, 40);
    for r in view.primary_rays() {
        let r = KdsRay { org: r.origin.to_array(), dir: r.dir.to_array(), tnear: 0.0, tfar: f32::INFINITY };
        let (a, b) = (c_hit(sampled, &r), c_hit(f.tree, &r));
        assert_eq!((a.t, a.prim_id), (b.t, b.prim_id));
    }
    unsafe {
        kds_tree_release(sampled);
        kds_scene_release(scene);
    }
}

#[test]
fn the_standard_view_through_the_c_api_is_the_cores() {
    let f = fixture();
    let mut view = KdsView::default();
    assert_eq!(unsafe { kds_standard_view(f.tree, KDS_UP_Y, 64, 48, &mut view) }, KdsStatus::KDS_OK);
    let core = kd::scene::view::StandardView::new(&f.accel.tree().bounds()).with_size(64, 48);
    let mut r = KdsRay::default();
    assert_eq!(unsafe { kds_view_primary_ray(&view, 32, 24, &mut r) }, KdsStatus::KDS_OK);
    let want = core.primary_ray(32, 24);
    assert_eq!((r.org, r.dir), (want.origin.to_array(), want.dir.to_array()));
    let h = c_hit(f.tree, &r);
    assert_ne!(h.geom_id, KDS_INVALID_ID);
    let mut s = KdsRay::default();
    assert_eq!(unsafe { kds_view_shadow_ray(&view, &r, &h, &mut s) }, KdsStatus::KDS_OK);
    let want = core.shadow_ray(&want, h.t, Vec3::from_array(h.ng));
    assert_eq!((s.org, s.dir, s.tfar), (want.origin.to_array(), want.dir.to_array(), want.t_max));
}
