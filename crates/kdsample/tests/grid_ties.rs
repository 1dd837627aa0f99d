//! Rays aimed exactly at the vertices and edge midpoints of meshes with integer coordinates: every
//! tree (each preset, full or sampled), every traversal, kernel, packets and rays started in a leaf
//! give brute force's closest hit bit for bit (t and triangle), and the any-hit and all-hits walks
//! brute force's answers, also with `t_max` set exactly to the closest hit's `t`.
//!
//! At a vertex several triangles are hit, with `t`s an ulp or two apart (the watertight test rounds
//! differently for each), and on a mesh's bounding box (every face of a closed box) that point is
//! also where the ray enters the root cell. The walk used to start the root cell at the entry `t0`
//! as computed, without the rounding slack it gives every split plane, so a hit rounded below `t0`
//! in the first leaf made every later cell (starting at `t0`) look as if it began beyond the
//! closest hit, and the lower `t` in a neighbouring leaf was never tested; an any-hit ray whose
//! `t_max` was that hit's `t` missed the root cell altogether.

use std::collections::HashMap;

use glam::Vec3;
use kdsample::geometry::{Hit, Ray};
use kdsample::kdtree::crossings::brute_all_hits;
use kdsample::kdtree::packet::LANES;
use kdsample::kdtree::query::{Kernel, brute_any_hit, brute_closest_hit};
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, BuilderKind, KdTree, Preset, Traversal, TriangleAccel, Triangles};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

/// A closed box `[0, n]^3`, each face `n x n` unit squares cut in two, vertices numbered in order of
/// first use: the Python tests' `grid_cube` (the same vertices and faces in the same order).
fn grid_cube(n: i32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (mut ids, mut verts, mut faces) = (HashMap::new(), Vec::new(), Vec::new());
    let mut vid = |p: [i32; 3]| {
        *ids.entry(p).or_insert_with(|| {
            verts.push(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
            verts.len() as u32 - 1
        })
    };
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let mut at = |a: i32, b: i32| {
                        let mut p = [0; 3];
                        (p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3]) = (side, a, b);
                        vid(p)
                    };
                    let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)];
                    if (i + j) % 2 == 0 {
                        faces.extend([[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
                    } else {
                        faces.extend([[q[0], q[1], q[3]], [q[1], q[2], q[3]]]);
                    }
                }
            }
        }
    }
    (verts, faces)
}

/// An `n x n` grid of unit squares in the plane z = `z`, cut in two alternately (a mesh whose
/// bounding box is flat), stacked `layers` times at z = 0, 1, ...
fn grid_sheets(n: i32, layers: i32) -> Vec<[Vec3; 3]> {
    let mut tris = Vec::new();
    for z in 0..layers {
        for i in 0..n {
            for j in 0..n {
                let p = |a: i32, b: i32| Vec3::new(a as f32, b as f32, z as f32);
                let q = [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)];
                if (i + j + z) % 2 == 0 {
                    tris.extend([[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
                } else {
                    tris.extend([[q[0], q[1], q[3]], [q[1], q[2], q[3]]]);
                }
            }
        }
    }
    tris
}

fn triangles(v: &[Vec3], f: &[[u32; 3]]) -> Vec<[Vec3; 3]> {
    f.iter().map(|t| t.map(|i| v[i as usize])).collect()
}

fn ray_bits(o: [u32; 3], d: [u32; 3]) -> Ray {
    Ray::new(Vec3::from_array(o.map(f32::from_bits)), Vec3::from_array(d.map(f32::from_bits)))
}

fn bits(h: Option<Hit>) -> Option<(u32, u32)> {
    h.map(|h| (h.t.to_bits(), h.prim))
}

/// Builds of every preset, the guided builder with small samples (a sampled top over a few
/// triangles) and the exact builder.
fn trees(tris: &[[Vec3; 3]]) -> Vec<(String, TriangleAccel)> {
    let mut params: Vec<(String, BuildParams)> =
        Preset::ALL.iter().map(|&p| (p.name().to_string(), BuildParams::preset(p))).collect();
    for (leaf, samples) in [(4, 1), (8, 3)] {
        let builder = BuilderKind::Guided { leaf, samples };
        params.push((format!("fast guided:{leaf}:{samples}"), BuildParams { builder, ..BuildParams::fast() }));
    }
    params.push(("pbrt leaf 4".into(), BuildParams { leaf_size: 4, ..BuildParams::pbrt() }));
    params.into_iter().map(|(name, p)| (name, TriangleAccel::new(KdTree::build(&Triangles(tris), &p), tris))).collect()
}

/// Checks every query of `ray` on `accel` against brute force, bit for bit.
fn check(name: &str, accel: &mut TriangleAccel, tris: &[[Vec3; 3]], ray: &Ray) -> Result<(), TestCaseError> {
    let want = brute_closest_hit(tris, ray);
    // Any hit and the closest with `t_max` exactly at the closest hit, and just below it.
    let mut limited = vec![*ray];
    if let Some(h) = want {
        limited.push(Ray { t_max: h.t, ..*ray });
        // Just below it, unless the hit is at the origin (t = 0 has no float below it in range).
        if h.t > 0.0 {
            limited.push(Ray { t_max: f32::from_bits(h.t.to_bits() - 1), ..*ray });
        }
    }
    let mut all_want = Vec::new();
    brute_all_hits(tris, ray, &mut all_want);
    let mut all_got = Vec::new();
    for w in Traversal::ALL {
        accel.set_traversal(w);
        for k in Kernel::available() {
            accel.set_kernel(k);
            for r in &limited {
                let want = brute_closest_hit(tris, r);
                let got = accel.closest_hit(r, &mut NoCounters);
                prop_assert_eq!(bits(got), bits(want), "{} {:?} {:?} closest {:?}", name, w, k, r);
                let (tracked, start) = accel.closest_hit_leaf(r, &mut NoCounters);
                prop_assert_eq!(bits(tracked), bits(want), "{} {:?} {:?} tracked {:?}", name, w, k, r);
                let want_any = brute_any_hit(tris, r);
                prop_assert_eq!(accel.any_hit(r, &mut NoCounters), want_any, "{} {:?} {:?} any {:?}", name, w, k, r);
                // Packets: the ray in every lane of a packet with copies pulled back along it (the same
                // direction signs, so they walk together).
                let lanes: Vec<Ray> = (0..4)
                    .map(|i| if i == 0 { *r } else { Ray { origin: r.origin - r.dir * i as f32, ..*r } })
                    .collect();
                let packet = accel.closest_hits_packet_untracked(&lanes, &mut NoCounters);
                prop_assert_eq!(bits(packet[0]), bits(want), "{} {:?} {:?} packet {:?}", name, w, k, r);
                let any = accel.any_hits_packet(&lanes, &mut NoCounters);
                prop_assert_eq!(any & 1 != 0, want_any, "{} {:?} {:?} packet any {:?}", name, w, k, r);
                // A ray started in the leaf of its own closest hit's point, or in any leaf it names.
                let from = accel.closest_hit_from(r, start, &mut NoCounters);
                prop_assert_eq!(bits(from), bits(want), "{} {:?} {:?} from its leaf {:?}", name, w, k, r);
                prop_assert_eq!(accel.any_hit_from(r, start, &mut NoCounters), want_any, "{} any from {:?}", name, r);
            }
            accel.all_hits(ray, tris, &mut all_got, &mut NoCounters);
            let key = |h: &Vec<Hit>| h.iter().map(|h| (h.t.to_bits(), h.prim)).collect::<Vec<_>>();
            prop_assert_eq!(key(&all_got), key(&all_want), "{} {:?} {:?} all hits {:?}", name, w, k, ray);
            // And in a packet, beside copies of the ray pulled back along it.
            let lanes: Vec<Ray> = (0..3).map(|i| Ray { origin: ray.origin - ray.dir * i as f32, ..*ray }).collect();
            let mut packet_hits: [Vec<Hit>; LANES] = std::array::from_fn(|_| Vec::new());
            accel.all_hits_packet(&lanes, tris, &mut packet_hits, &mut NoCounters);
            prop_assert_eq!(key(&packet_hits[0]), key(&all_want), "{} {:?} {:?} packet all hits {:?}", name, w, k, ray);
        }
    }
    Ok(())
}

/// The two rays of the Python tests' `awkward_rays(grid_cube(4), 3000, seed=3)` that every `fast`
/// tree (ray 145) and every `pbrt` tree (rays 37 and 145) answered with a hit an ulp further on,
/// through the vertices (0, 2, 2) and (3, 1, 0) where they enter the box.
#[test]
fn rays_entering_a_box_at_a_vertex_hit_brute_forces_triangle() {
    let (v, f) = grid_cube(4);
    assert_eq!((v.len(), f.len()), (98, 192));
    let tris = triangles(&v, &f);
    let r145 = ray_bits([0xc00453c8, 0x40264393, 0x40aaf8f9], [0x400453c8, 0xbf190e4c, 0xc055f1f2]);
    let r37 = ray_bits([0x4145ea4a, 0xc14214e0, 0xbeb72f4b], [0xc115ea4a, 0x415214e0, 0x3eb72f4b]);
    let b145 = brute_closest_hit(&tris, &r145).unwrap();
    assert_eq!((b145.prim, b145.t.to_bits()), (10, 0x3F7FFFFE));
    assert_eq!(brute_closest_hit(&tris, &r37).unwrap().prim, 146);
    for (name, mut accel) in trees(&tris) {
        for ray in [r145, r37] {
            check(&name, &mut accel, &tris, &ray).map_err(|e| panic!("{e}")).unwrap();
        }
    }
}

/// Proptest's shrunk cases: a ray from (1, 1, 0), a point on the box's face (hit at t = 0), and rays
/// from an inside point and far points at vertices and edge midpoints of the smallest box.
#[test]
fn rays_from_a_point_on_the_surface_hit_at_zero_as_brute_force_does() {
    // (a triangle and a corner or edge to aim at, the origin) per ray, rays per grid box.
    type Aim = ((usize, u8), Vec3);
    let cases: [(i32, &[Aim]); 2] = [
        (3, &[((2077, 1), Vec3::new(1.0, 1.0, 0.0))]),
        (
            1,
            &[
                ((4762, 1), Vec3::new(1.2135973, 9.926476, -1.6047413) * 0.25 + Vec3::ONE),
                ((5843, 0), Vec3::new(7.0, 3.0, -4.0)),
                ((4810, 4), Vec3::new(3.0, -9.0, -8.0)),
                ((6036, 0), Vec3::new(-3.0, 0.0, 2.0)),
            ],
        ),
    ];
    for (k, (n, rays)) in cases.into_iter().enumerate() {
        let (v, f) = grid_cube(n);
        let tris = triangles(&v, &f);
        if k == 0 {
            // The case that matters: the first ray's closest hit is at its origin.
            let (pick, o) = rays[0];
            assert_eq!(brute_closest_hit(&tris, &aimed(&tris, pick, o)).map(|h| h.t), Some(0.0));
        }
        let mut trees = trees(&tris);
        for &(pick, o) in rays {
            let ray = aimed(&tris, pick, o);
            for (name, accel) in trees.iter_mut() {
                check(name, accel, &tris, &ray).map_err(|e| panic!("{e}")).unwrap();
            }
        }
    }
}

/// A ray from `o` at `target`, a vertex or an edge midpoint of `tris` (by `pick`), or from inside.
fn aimed(tris: &[[Vec3; 3]], pick: (usize, u8), o: Vec3) -> Ray {
    let t = tris[pick.0 % tris.len()];
    let (a, b) = (t[pick.1 as usize % 3], t[(pick.1 as usize + 1) % 3]);
    let target = if pick.1 < 3 { a } else { (a + b) * 0.5 };
    let d = target - o;
    Ray::new(o, if d == Vec3::ZERO { Vec3::Z } else { d })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(200)
    ))]

    /// Closed grid boxes of several sizes and stacked grid sheets, rays from random origins (far,
    /// near, inside, on integer points) at vertices and edge midpoints.
    #[test]
    fn rays_at_grid_vertices_and_edge_midpoints_hit_as_brute_force_does(
        mesh in 0usize..6,
        rays in prop::collection::vec(((0usize..10_000, 0u8..6), (-12.0f32..12.0, -12.0f32..12.0, -12.0f32..12.0),
            0u8..4), 8..24),
    ) {
        let tris = match mesh {
            0..=3 => {
                let (v, f) = grid_cube(mesh as i32 + 1);
                triangles(&v, &f)
            }
            4 => grid_sheets(3, 1),
            _ => grid_sheets(2, 3),
        };
        let mut trees = trees(&tris);
        for (pick, (x, y, z), kind) in rays {
            let o = Vec3::new(x, y, z);
            let o = match kind {
                0 => o,
                1 => o * 0.25 + Vec3::splat(1.0), // near or inside
                2 => o.round(), // an integer point: often on a plane of the grid
                _ => o * 4.0,
            };
            let ray = aimed(&tris, pick, o);
            for (name, accel) in trees.iter_mut() {
                check(name, accel, &tris, &ray)?;
            }
        }
    }
}
