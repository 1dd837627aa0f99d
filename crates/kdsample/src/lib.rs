//! kdsample: an exact SAH k-d tree for ray tracing triangles and points, with sampled construction.
//!
//! Load a mesh (OBJ, PLY, STL, OFF, glTF, pbrt, point clouds; optionally gzipped) or pass arrays, build
//! a tree (full, or sampled: built on p% of the primitives, refilled with all, optionally refined),
//! cast rays, read the tree's statistics:
//!
//! ```
//! use kdsample::glam::Vec3;
//! use kdsample::{Accel, BuildParams, Ray, SampleSpec, Scene};
//!
//! // A mesh file (here written on the spot: a unit square as two triangles).
//! let path = std::env::temp_dir().join(format!("kdsample-doc-{}.obj", std::process::id()));
//! std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n").unwrap();
//! let scene = Scene::load(path.to_str().unwrap()).unwrap();
//! std::fs::remove_file(&path).unwrap();
//! assert_eq!(scene.triangles.len(), 2);
//!
//! // The full build and a sampled one (50% of the triangles, then refined).
//! let params = BuildParams::pbrt();
//! let full = Accel::build(&scene, &params).unwrap();
//! let sampled = Accel::build_sampled(&scene, &params, &SampleSpec::new(50.0, 7).refined()).unwrap();
//!
//! // Rays straight down onto the square: closest hits (with the face and normal) and occlusion.
//! let rays = [Ray::new(Vec3::new(0.25, 0.75, 1.0), Vec3::NEG_Z), Ray::new(Vec3::new(2.0, 0.5, 1.0), Vec3::NEG_Z)];
//! let hits = full.closest_hits(&rays);
//! let hit = hits[0].unwrap();
//! assert_eq!((hit.t, hit.face, hit.normal), (1.0, 1, Vec3::Z));
//! assert!(hits[1].is_none());
//! assert_eq!(sampled.closest_hits(&rays), hits);
//! assert_eq!(full.occluded(&rays), [true, false]);
//!
//! // Statistics, under the names of `kdsample build --json`.
//! let s = full.stats();
//! assert_eq!(s.nodes, s.inner_nodes + s.leaves);
//! println!("{} nodes, depth {}, SAH {:.2}", s.nodes, s.max_depth, s.sah_cost);
//! ```
//!
//! Layout: [`geometry`] (boxes, rays, the watertight test), [`scene`] (loaders and built-in scenes),
//! [`kdtree`] (parameters, builder, nodes, traversal, statistics), [`sample`] (the sampled pipeline:
//! sample, build, refill, refine), [`verify`] (a tree against brute force), [`error`] (the one error
//! type). The command line, experiment, renderer and peers live in the `kdsample-cli` crate.

pub mod accel;
pub mod error;
pub mod geometry;
pub mod kdtree;
pub mod neighbours;
pub mod persist;
pub mod points;
pub mod sample;
pub mod scene;
pub mod spheres;
pub mod surface;
pub mod verify;

/// README's and the guide's Rust examples, run as doctests so that they stay true.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
#[doc = include_str!("../../../docs/GUIDE.md")]
pub struct DocExamples;

/// The vector crate of kdsample's interface (`Vec3` in rays, scenes and hits), re-exported so that a
/// user's project needs no `glam` line of its own, nor a matching version.
pub use glam;

pub use accel::{Accel, Accelerator, RayHit};
pub use error::{Error, Result};
pub use geometry::{Aabb, Hit, Ray};
pub use kdtree::{BuildParams, KdTree, Preset, StartLeaf, Traversal, TreeStats, TriangleAccel};
pub use sample::{Mode, SampleSpec};
pub use scene::{Geometries, PrimKind, Scene, SceneError};
pub use surface::{ClosestPoint, Intersections};
