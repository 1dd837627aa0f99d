//! Every bad input gets its own status and a sentence naming the argument (or file) and the problem;
//! none aborts, and a panic inside a call comes back as KDS_ERROR_INTERNAL.

use std::ptr::{null, null_mut};

use super::*;
use crate::status::guard;

/// `status` is `want` and the last error holds every one of `words`.
#[track_caller]
fn refused(status: KdsStatus, want: KdsStatus, words: &[&str]) {
    let msg = last_error();
    assert_eq!(status, want, "{msg}");
    for w in words {
        assert!(msg.contains(w), "{msg:?} lacks {w:?}");
    }
}

/// A tree of 256 triangles: more than a leaf holds, so its root is an inner node.
fn tree() -> *mut KdsTree {
    let (v, i) = arrays("builtin:tetra:3");
    let s = scene_of(&v, &i);
    let t = build(s, None);
    unsafe { kds_scene_release(s) };
    t
}

use KdsStatus::*;

#[test]
fn null_and_misaligned_pointers_are_refused_by_name() {
    let t = tree();
    let ray = KdsRay { org: [0.0; 3], dir: [1.0, 0.0, 0.0], tnear: 0.0, tfar: 1.0 };
    let mut hit = KdsHit::MISS;
    let mut occ = 0u8;
    unsafe {
        refused(kds_scene_new(null_mut()), KDS_ERROR_NULL_POINTER, &["scene", "null"]);
        refused(kds_intersect1(null(), &ray, &mut hit), KDS_ERROR_NULL_POINTER, &["tree"]);
        refused(kds_intersect1(t, null(), &mut hit), KDS_ERROR_NULL_POINTER, &["ray"]);
        refused(kds_intersect1(t, &ray, null_mut()), KDS_ERROR_NULL_POINTER, &["hit"]);
        refused(kds_occluded1(t, &ray, null_mut()), KDS_ERROR_NULL_POINTER, &["occluded"]);
        refused(kds_intersect(t, null(), 4, &mut hit, 0, 0), KDS_ERROR_NULL_POINTER, &["rays"]);
        refused(kds_occluded(t, &ray, 1, null_mut(), 0, 0), KDS_ERROR_NULL_POINTER, &["occluded"]);
        refused(kds_tree_stats(t, null_mut()), KDS_ERROR_NULL_POINTER, &["stats"]);
        refused(kds_tree_save(t, null()), KDS_ERROR_NULL_POINTER, &["path"]);
        refused(kds_scene_build(null(), null(), null_mut()), KDS_ERROR_NULL_POINTER, &["scene"]);
        // A ray pointer one byte off its alignment.
        let bytes = [0u8; 64];
        let odd = bytes.as_ptr().add(1 + (4 - bytes.as_ptr() as usize % 4) % 4) as *const KdsRay;
        refused(kds_intersect1(t, odd, &mut hit), KDS_ERROR_NULL_POINTER, &["ray", "aligned"]);
        // Zero rays need no arrays.
        assert_eq!(kds_intersect(t, null(), 0, null_mut(), 0, 0), KDS_OK);
        assert_eq!(kds_occluded8(t, null(), 0, &mut 0), KDS_OK);
        let _ = occ;
        occ = 1;
        let _ = occ;
        // Releasing null is nothing.
        kds_tree_release(null_mut());
        kds_scene_release(null_mut());
        kds_tree_release(t);
    }
}

#[test]
fn bad_geometry_is_refused_naming_the_geometry_vertex_and_triangle() {
    let mut s = null_mut();
    let v = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    unsafe {
        kds_scene_new(&mut s);
        let st = kds_scene_add_triangles(s, v.as_ptr(), 3, 0, [0u32, 1, 3].as_ptr(), 1, 0, null_mut());
        refused(st, KDS_ERROR_OUT_OF_RANGE, &["geometry 0", "triangle 0", "vertex index 3", "3 vertices"]);
        let nan = [0.0f32, 0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0];
        let st = kds_scene_add_triangles(s, nan.as_ptr(), 3, 0, [0u32, 1, 2].as_ptr(), 1, 0, null_mut());
        refused(st, KDS_ERROR_NON_FINITE, &["geometry 0", "vertex 1", "non-finite"]);
        let st = kds_scene_add_triangles(s, v.as_ptr(), 3, 8, [0u32, 1, 2].as_ptr(), 1, 0, null_mut());
        refused(st, KDS_ERROR_INVALID_ARGUMENT, &["vertices", "stride 8"]);
        let st = kds_scene_add_triangles(s, v.as_ptr(), usize::MAX / 2, 12, [0u32, 1, 2].as_ptr(), 1, 0, null_mut());
        refused(st, KDS_ERROR_OVERFLOW, &["vertices", "overflow"]);
        let st = kds_scene_add_triangles(s, v.as_ptr(), 3, 0, null(), 1, 0, null_mut());
        refused(st, KDS_ERROR_NULL_POINTER, &["indices"]);
        // Nothing was added by the refused calls: the scene is empty.
        let mut t = null_mut();
        refused(kds_scene_build(s, null(), &mut t), KDS_ERROR_EMPTY_SCENE, &["no triangles"]);
        assert!(t.is_null());
        // Only degenerate triangles.
        let flat = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0];
        assert_eq!(kds_scene_add_triangles(s, flat.as_ptr(), 3, 0, [0u32, 1, 2].as_ptr(), 1, 0, null_mut()), KDS_OK);
        refused(kds_scene_build(s, null(), &mut t), KDS_ERROR_EMPTY_SCENE, &["nonzero area"]);
        kds_scene_release(s);
    }
}

#[test]
fn bad_files_are_refused_naming_the_file() {
    let dir = std::env::temp_dir().join(format!("kdsample-c-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = dir.join("notes.obj");
    std::fs::write(&text, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n").unwrap();
    let unknown = dir.join("notes.txt");
    std::fs::write(&unknown, "hello").unwrap();
    let cloud = dir.join("cloud.ply");
    std::fs::write(&cloud, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").unwrap();
    let mut s = null_mut();
    unsafe {
        kds_scene_new(&mut s);
        let p = c(text.to_str().unwrap());
        refused(kds_scene_add_file(s, p.as_ptr(), null_mut()), KDS_ERROR_FORMAT, &["notes.obj:4", "face index"]);
        let p = c(unknown.to_str().unwrap());
        refused(kds_scene_add_file(s, p.as_ptr(), null_mut()), KDS_ERROR_FORMAT, &["notes.txt:1", "malformed"]);
        let p = c(dir.join("missing.ply").to_str().unwrap());
        refused(kds_scene_add_file(s, p.as_ptr(), null_mut()), KDS_ERROR_IO, &["missing.ply", "cannot read"]);
        let p = c(cloud.to_str().unwrap());
        refused(kds_scene_add_file(s, p.as_ptr(), null_mut()), KDS_ERROR_FORMAT, &["cloud.ply", "point cloud"]);
        let p = c("builtin:nosuch");
        refused(kds_scene_add_file(s, p.as_ptr(), null_mut()), KDS_ERROR_INVALID_ARGUMENT, &["nosuch"]);
        // A tree file that is not one.
        let mut t = null_mut();
        let p = c(unknown.to_str().unwrap());
        refused(kds_tree_load(p.as_ptr(), &mut t), KDS_ERROR_FORMAT, &["notes.txt"]);
        let p = c(dir.join("missing.kdtree").to_str().unwrap());
        refused(kds_tree_load(p.as_ptr(), &mut t), KDS_ERROR_IO, &["missing.kdtree"]);
        // Saving into a folder that does not exist.
        let t = tree();
        let p = c(dir.join("no/such/dir/t.kdtree").to_str().unwrap());
        refused(kds_tree_save(t, p.as_ptr()), KDS_ERROR_IO, &["t.kdtree"]);
        kds_tree_release(t);
        kds_scene_release(s);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_options_rays_and_leaves_are_refused() {
    let t = tree();
    let (v, i) = arrays("builtin:tetra:1");
    let s = scene_of(&v, &i);
    let mut out = null_mut();
    let try_build = |o: KdsBuildOptions| unsafe { kds_scene_build(s, &o, &mut { out }) };
    let mut o = options();
    o.preset = 7;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["options.preset", "7"]);
    let mut o = options();
    o.sample_percent = 150.0;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["sample_percent", "150"]);
    let mut o = options();
    o.refine = 1;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["refine", "sample"]);
    let mut o = options();
    o.isect_cost = f32::NAN;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["isect_cost", "NaN"]);
    let mut o = options();
    o.empty_bonus = 3.0;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["options"]);
    let mut o = options();
    o.threads = 1_000_000;
    refused(try_build(o), KDS_ERROR_INVALID_ARGUMENT, &["threads"]);
    out = null_mut();
    let _ = out;
    let rays = [KdsRay { org: [0.0; 3], dir: [1.0, 0.0, 0.0], tnear: 0.0, tfar: 1.0 }; 9];
    let mut hits = [KdsHit::MISS; 9];
    unsafe {
        refused(kds_intersect8(t, rays.as_ptr(), 9, hits.as_mut_ptr()), KDS_ERROR_INVALID_ARGUMENT, &["8"]);
        refused(kds_intersect(t, rays.as_ptr(), 9, hits.as_mut_ptr(), 5, 0), KDS_ERROR_INVALID_ARGUMENT, &["flags"]);
        refused(
            kds_intersect1_from(t, &rays[0], 123_456, &mut hits[0]),
            KDS_ERROR_OUT_OF_RANGE,
            &["start_leaf", "123456"],
        );
        let starts = [KDS_INVALID_ID, 0, KDS_INVALID_ID];
        let mut occ = [0u8; 3];
        // Node 0 is the root: an inner node of this tree, not a leaf.
        let st = kds_occluded_from(t, rays.as_ptr(), starts.as_ptr(), 3, occ.as_mut_ptr(), 0);
        refused(st, KDS_ERROR_OUT_OF_RANGE, &["start_leaves[1]", "not a leaf"]);
        // Hits written over the rays.
        let st = kds_intersect(t, rays.as_ptr(), 2, rays.as_ptr() as *mut KdsHit, 0, 0);
        refused(st, KDS_ERROR_INVALID_ARGUMENT, &["overlaps"]);
        let st = kds_intersect(t, rays.as_ptr(), usize::MAX / 8, hits.as_mut_ptr(), 0, 0);
        refused(st, KDS_ERROR_OVERFLOW, &["rays"]);
        let mut view = KdsView::default();
        refused(kds_standard_view(t, 9, 10, 10, &mut view), KDS_ERROR_INVALID_ARGUMENT, &["up"]);
        assert_eq!(kds_standard_view(t, KDS_UP_GUESS, 10, 10, &mut view), KDS_OK);
        let mut r = KdsRay::default();
        refused(kds_view_primary_ray(&view, 10, 0, &mut r), KDS_ERROR_OUT_OF_RANGE, &["(10, 0)", "10 x 10"]);
        refused(kds_view_shadow_ray(&view, &rays[0], &KdsHit::MISS, &mut r), KDS_ERROR_INVALID_ARGUMENT, &["miss"]);
        kds_tree_release(t);
        kds_scene_release(s);
    }
}

#[test]
fn a_panic_inside_a_call_comes_back_as_an_internal_error() {
    let st = guard(|| panic!("boom {}", 42));
    refused(st, KDS_ERROR_INTERNAL, &["internal error", "boom 42"]);
    // The next failure replaces the message; a success leaves it.
    assert_eq!(guard(|| Ok(())), KDS_OK);
    assert!(last_error().contains("boom 42"));
}

#[test]
fn every_status_has_a_name_and_the_version_is_the_crates() {
    for (code, name) in
        [(0, "KDS_OK"), (3, "KDS_ERROR_OUT_OF_RANGE"), (9, "KDS_ERROR_INTERNAL"), (10, "unknown status")]
    {
        assert_eq!(unsafe { CStr::from_ptr(kds_status_name(code)) }.to_str().unwrap(), name);
    }
    assert_eq!(unsafe { CStr::from_ptr(kds_version()) }.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}
