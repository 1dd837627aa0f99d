//! The kdsample application over the core crate [`kdsample`]: [`bench`](mod@bench) (build and trace throughput),
//! [`calibrate`] (the kernel's cost per node and per test), [`experiment`] (the thesis's sweep, its
//! report and plots), [`render`] (views, rays and pictures), [`peers`] (Embree and pbrt-v3 beside us),
//! [`progress`] (progress bars and log lines of long commands) and [`output`] (files written whole).

pub mod bench;
pub mod calibrate;
pub mod experiment;
pub mod memory;
pub mod output;
pub mod peers;
pub mod progress;
pub mod render;
