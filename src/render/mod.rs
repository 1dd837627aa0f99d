//! Rendering: the camera and the standard view that benchmarks and peers trace.

pub mod view;

pub use view::StandardView;
