//! The caller-facing API: scenes from arrays, face ids that survive dropped faces, batch queries.

use glam::Vec3;
use kdsample::kdtree::query::brute_closest_hit;
use kdsample::{Accel, BuildParams, Error, Ray, SampleSpec, Scene};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// A grid of `n` x `n` quads on z = 0 with every third quad collapsed to zero area, plus a pentagon
/// above it: faces of 3, 4 and 5 vertices with degenerate ones in between.
fn mixed_faces(n: u32) -> (Vec<[f32; 3]>, Vec<Vec<u32>>) {
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            pos.push([i as f32, j as f32, ((i * 7 + j * 3) % 5) as f32 * 0.1]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let q = vec![at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
            if (i + j) % 3 == 0 {
                faces.push(vec![q[0], q[1], q[1]]); // zero area: dropped, but it keeps its number
            } else if (i + j) % 3 == 1 {
                faces.push(q);
            } else {
                faces.push(vec![q[0], q[1], q[2]]);
                faces.push(vec![q[0], q[2], q[3]]);
            }
        }
    }
    let c = pos.len() as u32;
    for k in 0..5 {
        let a = k as f32 * std::f32::consts::TAU / 5.0;
        pos.push([n as f32 / 2.0 + a.cos(), n as f32 / 2.0 + a.sin(), 2.0]);
    }
    faces.push((c..c + 5).collect());
    (pos, faces)
}

/// Random rays from above and from the sides toward the grid.
fn rays(n: usize, size: f32, seed: u64) -> Vec<Ray> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let o = Vec3::new(rng.random_range(-1.0..size + 1.0), rng.random_range(-1.0..size + 1.0), 4.0);
            let target =
                Vec3::new(rng.random_range(0.0..size), rng.random_range(0.0..size), rng.random_range(-0.5..2.5));
            Ray::new(o, target - o)
        })
        .collect()
}

/// Brute force over the caller's own faces (fan-triangulated here, independently of the library):
/// the closest hit's face index.
fn brute_face(pos: &[[f32; 3]], faces: &[Vec<u32>], ray: &Ray) -> Option<(f32, u32)> {
    let mut tris = Vec::new();
    let mut face_of = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        for k in 1..face.len() - 1 {
            let p = |i: u32| Vec3::from_array(pos[i as usize]);
            tris.push([p(face[0]), p(face[k]), p(face[k + 1])]);
            face_of.push(f as u32);
        }
    }
    brute_closest_hit(&tris, ray).map(|h| (h.t, face_of[h.prim as usize]))
}

#[test]
fn hits_name_the_callers_face_across_dropped_degenerate_faces_and_polygons() {
    let (pos, faces) = mixed_faces(12);
    let scene = Scene::from_indexed(&pos, &faces).unwrap();
    assert!(scene.degenerate_skipped > 0, "the grid has zero-area faces");
    let accel = Accel::build(&scene, &BuildParams::pbrt()).unwrap();
    let rays = rays(4000, 12.0, 3);
    let mut hits = 0;
    for (r, h) in rays.iter().zip(accel.closest_hits(&rays)) {
        let want = brute_face(&pos, &faces, r);
        assert_eq!(h.map(|h| (h.t, h.face)), want, "ray {r:?}");
        hits += h.is_some() as usize;
    }
    assert!(hits > 1000, "{hits} hits");
}

#[test]
fn batch_queries_equal_single_ray_queries_in_ray_order() {
    let (pos, faces) = mixed_faces(20);
    let scene = Scene::from_indexed(&pos, &faces).unwrap();
    let accel = Accel::build_sampled(&scene, &BuildParams::fast(), &SampleSpec::new(20.0, 5).refined()).unwrap();
    let rays = rays(10_000, 20.0, 9);
    let single: Vec<_> = rays.iter().map(|r| accel.closest_hit(r)).collect();
    assert_eq!(accel.closest_hits(&rays), single);
    let occ: Vec<bool> = rays.iter().map(|r| accel.any_hit(r)).collect();
    assert_eq!(accel.occluded(&rays), occ);
    assert_eq!(occ, single.iter().map(Option::is_some).collect::<Vec<_>>());
}

#[test]
fn secondary_rays_started_in_their_hit_leaf_answer_as_from_the_root() {
    let (pos, faces) = mixed_faces(20);
    let scene = Scene::from_indexed(&pos, &faces).unwrap();
    let accel = Accel::build(&scene, &BuildParams::fast()).unwrap();
    let primary = rays(10_000, 20.0, 3);
    let hits = accel.closest_hits_leaf(&primary);
    assert_eq!(hits.iter().map(|h| h.0).collect::<Vec<_>>(), accel.closest_hits(&primary));
    // From each hit: toward a light (shadow) and back along the normal's side (bounce).
    let light = Vec3::new(3.0, 40.0, 7.0);
    let (mut rays, mut starts) = (Vec::new(), Vec::new());
    for (r, (h, leaf)) in primary.iter().zip(&hits) {
        let Some(h) = h else { continue };
        let n = if h.normal.dot(r.dir) > 0.0 { -h.normal } else { h.normal };
        let o = r.at(h.t) + 1e-4 * n;
        rays.push(Ray::segment(o, light - o, 0.0, 1.0));
        rays.push(Ray::new(o, n + Vec3::new(0.3, -0.2, 0.1)));
        starts.extend([*leaf, *leaf]);
    }
    assert!(rays.len() > 2000, "{} secondary rays", rays.len());
    assert_eq!(accel.occluded_from(&rays, &starts), accel.occluded(&rays));
    assert_eq!(accel.closest_hits_from(&rays, &starts), accel.closest_hits(&rays));
    // Missing starts (a shorter slice) start from the root.
    assert_eq!(accel.occluded_from(&rays, &starts[..10]), accel.occluded(&rays));
}

#[test]
fn hit_normal_is_the_unit_geometric_normal_and_uv_reconstruct_the_point() {
    let (pos, faces) = mixed_faces(8);
    let scene = Scene::from_indexed(&pos, &faces).unwrap();
    let accel = Accel::build(&scene, &BuildParams::thesis()).unwrap();
    for r in rays(2000, 8.0, 11) {
        let Some(h) = accel.closest_hit(&r) else { continue };
        let [p0, p1, p2] = scene.triangle(h.prim as usize);
        assert!((h.normal.length() - 1.0).abs() < 1e-5);
        assert!(h.normal.dot(p1 - p0).abs() < 1e-4 && h.normal.dot(p2 - p0).abs() < 1e-4);
        let p = (1.0 - h.u - h.v) * p0 + h.u * p1 + h.v * p2;
        assert!((p - r.at(h.t)).length() < 1e-3, "{p} vs {}", r.at(h.t));
    }
}

#[test]
fn bad_arrays_are_refused_with_the_face_or_vertex_named() {
    let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let msg = |e: Error| e.to_string();
    assert!(msg(Scene::from_indexed(&pos, &[vec![0u32, 1, 3]]).unwrap_err()).contains("face 0: vertex index 3"));
    assert!(msg(Scene::from_indexed(&pos, &[vec![0u32, 1]]).unwrap_err()).contains("face 0 has 2 vertices"));
    assert!(msg(Scene::from_indexed(&pos, &[[0u32, 1, 1]]).unwrap_err()).contains("degenerate"));
    let nan = [[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert!(msg(Scene::from_indexed(&nan, &[[0u32, 1, 2]]).unwrap_err()).contains("vertex 1"));
    assert!(msg(Scene::from_points(&[]).unwrap_err()).contains("no points"));
    let cloud = Scene::from_points(&pos).unwrap();
    assert!(msg(Accel::build(&cloud, &BuildParams::pbrt()).unwrap_err()).contains("point cloud"));
    let bad = BuildParams { isect_cost: -1.0, ..BuildParams::thesis() };
    let tri = Scene::from_indexed(&pos, &[[0u32, 1, 2]]).unwrap();
    assert!(matches!(Accel::build(&tri, &bad), Err(Error::Params(_))));
    assert!(matches!(
        Accel::build_sampled(&tri, &BuildParams::pbrt(), &SampleSpec::new(0.0, 1)),
        Err(Error::Params(_))
    ));
}

#[test]
fn loaded_meshes_number_faces_as_the_file_lists_its_triangles() {
    // Face 1 of the file is degenerate: the hit on the file's third triangle reports face 2.
    let path = std::env::temp_dir().join(format!("kdsample-api-{}.obj", std::process::id()));
    std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 2 2\nf 1 3 4\n").unwrap();
    let scene = Scene::load(path.to_str().unwrap()).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!((scene.triangles.len(), scene.degenerate_skipped), (2, 1));
    let accel = Accel::build(&scene, &BuildParams::pbrt()).unwrap();
    let h = accel.closest_hit(&Ray::new(Vec3::new(0.2, 0.8, 1.0), Vec3::NEG_Z)).unwrap();
    assert_eq!(h.face, 2);
}
