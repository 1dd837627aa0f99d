//! Tracing rays through a built tree: the stack walk (`traverse`), walks started in a leaf (`ropes`),
//! packets, wide nodes, and the queries over them (`query`: closest and any hit with the leaf tests;
//! `crossings`: every hit; `nearest`: the triangle nearest a point). Nothing here builds.

pub mod crossings;
pub mod nearest;
pub mod packet;
pub mod query;
pub mod ropes;
pub mod traverse;
pub mod wide;
