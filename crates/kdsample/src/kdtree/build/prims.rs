//! The primitives a builder takes: what it needs of them (bounds, and bounds clipped to a cell), for
//! triangles, points and spheres.

use glam::Vec3;

use crate::geometry::{Aabb, Sphere, clip_triangle_bounds};

/// What the builder needs of its primitives.
pub trait Primitives: Sync {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Bounds of primitive `i`.
    fn bounds(&self, i: u32) -> Aabb;
    /// Conservative bounds of the part of primitive `i` inside `cell`, or `None` if it misses the cell.
    fn clip(&self, i: u32, cell: &Aabb) -> Option<Aabb>;
}

/// Triangles given by their corners.
pub struct Triangles<'a>(pub &'a [[Vec3; 3]]);

impl Primitives for Triangles<'_> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn bounds(&self, i: u32) -> Aabb {
        Aabb::from_points(&self.0[i as usize])
    }
    fn clip(&self, i: u32, cell: &Aabb) -> Option<Aabb> {
        clip_triangle_bounds(&self.0[i as usize], cell)
    }
}

/// Points as zero-size primitives.
pub struct Points<'a>(pub &'a [Vec3]);

impl Primitives for Points<'_> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn bounds(&self, i: u32) -> Aabb {
        let p = self.0[i as usize];
        Aabb::new(p, p)
    }
    fn clip(&self, i: u32, cell: &Aabb) -> Option<Aabb> {
        let p = self.0[i as usize];
        cell.contains(p).then_some(Aabb::new(p, p))
    }
}

/// Spheres (point clouds as ray targets), filed under their padded boxes.
pub struct Spheres<'a>(pub &'a [Sphere]);

impl Primitives for Spheres<'_> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn bounds(&self, i: u32) -> Aabb {
        self.0[i as usize].bounds()
    }
    fn clip(&self, i: u32, cell: &Aabb) -> Option<Aabb> {
        self.0[i as usize].clip(cell)
    }
}
