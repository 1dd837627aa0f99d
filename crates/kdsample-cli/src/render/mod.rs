//! Rendering: the standard view that benchmarks and peers trace, and a diffuse renderer.

pub mod rays;
pub mod shade;
pub mod view;

pub use view::StandardView;
