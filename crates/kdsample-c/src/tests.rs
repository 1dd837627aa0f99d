//! The C API called as C calls it (through its exported functions, with raw pointers): answers equal
//! the Rust library's and brute force's, every bad input gets its status and a message, the header is
//! what cbindgen makes of the code.

mod answers;
mod errors;
mod header;

use std::ffi::{CStr, CString};

use crate::*;

/// The scene of `spec` as the arrays a C caller passes.
pub(super) fn arrays(spec: &str) -> (Vec<f32>, Vec<u32>) {
    let s = kd::Scene::load(spec).expect("built-in scene");
    (s.positions.iter().flat_map(|p| p.to_array()).collect(), s.triangles.iter().flatten().copied().collect())
}

/// A C scene holding the arrays as one geometry.
pub(super) fn scene_of(v: &[f32], i: &[u32]) -> *mut KdsScene {
    let mut scene = std::ptr::null_mut();
    unsafe {
        assert_eq!(kds_scene_new(&mut scene), KdsStatus::KDS_OK);
        let st = kds_scene_add_triangles(
            scene,
            v.as_ptr(),
            v.len() / 3,
            0,
            i.as_ptr(),
            i.len() / 3,
            0,
            std::ptr::null_mut(),
        );
        assert_eq!(st, KdsStatus::KDS_OK, "{}", last_error());
    }
    scene
}

/// A tree built through the C API with `options` (None: the defaults).
pub(super) fn build(scene: *const KdsScene, options: Option<&KdsBuildOptions>) -> *mut KdsTree {
    let mut tree = std::ptr::null_mut();
    let o = options.map_or(std::ptr::null(), |o| o as *const _);
    let st = unsafe { kds_scene_build(scene, o, &mut tree) };
    assert_eq!(st, KdsStatus::KDS_OK, "{}", last_error());
    tree
}

pub(super) fn options() -> KdsBuildOptions {
    let mut o = std::mem::MaybeUninit::<KdsBuildOptions>::uninit();
    assert_eq!(unsafe { kds_build_options_init(o.as_mut_ptr()) }, KdsStatus::KDS_OK);
    unsafe { o.assume_init() }
}

pub(super) fn last_error() -> String {
    unsafe { CStr::from_ptr(kds_last_error()) }.to_string_lossy().into_owned()
}

pub(super) fn c(text: &str) -> CString {
    CString::new(text).unwrap()
}
