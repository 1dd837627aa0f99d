//! Tree hits equal brute-force hits on real meshes from `$KDSAMPLE_SCENES` (default
//! `../shared/scenes`). Scenes that are absent are reported as skipped, not failed. The large scenes
//! run only in release builds (`cargo test --release --test shared_scenes`).

mod common;

use kdsample::kdtree::{BuildParams, KdTree, Preset, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample::verify::{make_rays, verify};

/// Builds with every preset and checks `rays` adversarial rays against brute force.
fn check_spec(spec: &str, rays: usize) {
    let scene = Scene::load(spec).unwrap_or_else(|e| panic!("{e}"));
    let tris = scene.triangle_soup();
    for params in Preset::ALL.map(BuildParams::preset) {
        let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &params), &tris);
        let rs = make_rays(&tris, &scene.bounds, rays, 7);
        let bad = verify(&accel, &tris, &rs);
        assert!(bad.is_empty(), "{spec} ({params:?}): {} mismatches, first {:?}", bad.len(), bad.first());
    }
}

fn check(name: &str, rays: usize) {
    if let Some(spec) = common::shared_scene(name) {
        check_spec(&spec, rays);
    }
}

#[test]
fn bunny_tree_hits_equal_brute_force() {
    check("stanford-bunny.obj", 400);
}

#[test]
fn decimated_dragon_tree_hits_equal_brute_force() {
    check("dragon_vrip_res4.ply.gz", 2000);
}

#[test]
fn small_meshes_tree_hits_equal_brute_force() {
    for name in ["suzanne.obj", "cow.obj", "teapot.obj", "spot.obj", "fandisk.obj"] {
        check(name, 1000);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release --test shared_scenes")]
fn full_dragon_tree_hits_equal_brute_force() {
    check("dragon_vrip.ply.gz", 1500);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release --test shared_scenes")]
fn game_scenes_tree_hits_equal_brute_force() {
    check("nexuiz_aneurysm.ply.gz", 3000);
    check("stk_ravenbridge_mansion.ply.gz", 1500);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release --test shared_scenes")]
fn builtin_scenes_tree_hits_equal_brute_force() {
    for spec in ["builtin:mountain:7", "builtin:tetra:6", "builtin:city:12", "builtin:sphereflake:2", "builtin:gears:4"]
    {
        check_spec(spec, 2000);
    }
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only: cargo test --release --test shared_scenes")]
fn bmw_pbrt_scene_tree_hits_equal_brute_force() {
    check("bmw-m6/bmw-m6.pbrt", 1500);
}
