//! The C API of kdsample: `include/kdsample.h` (generated from this crate by cbindgen) and
//! `libkdsample.so` / `libkdsample.a`, shaped so that an Embree user finds their way: a scene of
//! geometries (`kds_scene_*`), a build into an immutable tree (`kds_scene_build`), closest and any hit
//! for one ray, a ray started in a known leaf, packets of 8 and arrays of rays (`kds_intersect*`,
//! `kds_occluded*`), statistics, save and load. Guide: docs/C.md.
//!
//! Every exported function returns a [`KdsStatus`] and runs in `status::guard`: errors set the
//! thread's `kds_last_error()` sentence, and no panic unwinds into C.
//!
//! Layout: [`status`] (codes, last error, the guard, pointer checks), [`types`] (the header's structs
//! and constants), [`scene`] (geometry, build, save, load, statistics), [`query`] (rays), [`view`]
//! (the standard view the examples trace), `threads` (pools of a given size).

pub mod query;
pub mod scene;
pub mod status;
mod threads;
pub mod types;
pub mod view;

pub use query::*;
pub use scene::*;
pub use status::*;
pub use types::*;
pub use view::*;

#[cfg(test)]
mod tests;
