//! kdsample: an exact SAH k-d tree for ray tracing, with sampled construction.
//!
//! Layout: [`geometry`] (boxes, rays, the watertight test), [`scene`] (loaders and built-in scenes),
//! [`kdtree`] (parameters, builder, nodes, traversal, statistics), [`render`] (views and rays),
//! [`verify`] (tree against brute force), [`bench`] (build and trace throughput), [`calibrate`] (the kernel's cost per node and per test), [`peers`] (Embree and
//! pbrt-v3 baselines beside it), [`progress`] (progress bars and log lines of long commands).

pub mod bench;
pub mod calibrate;
pub mod experiment;
pub mod geometry;
pub mod kdtree;
pub mod output;
pub mod peers;
pub mod progress;
pub mod render;
pub mod sample;
pub mod scene;
pub mod verify;
