//! kdsample: an exact SAH k-d tree for ray tracing, with sampled construction.

pub mod geometry;
pub mod kdtree;
pub mod scene;
