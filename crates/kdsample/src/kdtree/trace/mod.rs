//! Tracing rays through a built tree: the stack walk (`traverse`), walks started in a leaf (`ropes`),
//! packets, wide nodes, the accelerator's node order (`layout`), the
//! leaf tests (`kernels`), and the queries over them (`query`: closest, any and every hit;
//! `crossings`: every hit of a plain tree; `nearest`: the triangle nearest a point; `brute`: the
//! reference). Nothing here builds.

pub mod brute;
pub mod crossings;
pub mod kernels;
pub mod layout;
pub mod nearest;
pub mod packet;
pub mod query;
pub mod ropes;
pub mod traverse;
pub mod wide;
