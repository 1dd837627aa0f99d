//! kdsample: an exact SAH k-d tree for ray tracing triangles and points, with sampled construction.
//!
//! Layout: [`geometry`] (boxes, rays, the watertight test), [`scene`] (loaders and built-in scenes),
//! [`kdtree`] (parameters, builder, nodes, traversal, statistics), [`sample`] (the sampled pipeline:
//! sample, build, refill, refine), [`verify`] (a tree against brute force), [`error`] (the one error
//! type). The command line, experiment, renderer and peers live in the `kdsample-cli` crate.

pub mod error;
pub mod geometry;
pub mod kdtree;
pub mod sample;
pub mod scene;
pub mod verify;

pub use error::{Error, Result};
pub use geometry::{Aabb, Hit, Ray};
pub use kdtree::{BuildParams, KdTree, Preset, TreeStats, TriangleAccel};
pub use sample::{Mode, SampleSpec};
pub use scene::{PrimKind, Scene, SceneError};
