//! The standard view: the exact primary and shadow rays that `kdsample bench` and the Embree peer
//! (`../shared/peers/embree_peer.c`) both trace, so their throughputs compare like for like.

use glam::Vec3;

use kdsample::geometry::{Aabb, Ray};

/// A pinhole camera and point light placed from the scene's box, as README's "Standard view" defines.
#[derive(Clone, Copy, Debug)]
pub struct StandardView {
    pub eye: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// tan(vfov / 2).
    pub tan_half: f32,
    pub width: u32,
    pub height: u32,
    pub light: Vec3,
    /// Length of the scene box's diagonal.
    pub diag: f32,
}

impl StandardView {
    /// The standard view of a scene with box `b`: 1024 x 1024, vertical field of view 45 degrees.
    pub fn new(b: &Aabb) -> Self {
        let c = b.center();
        let d = b.extent().length();
        let eye = c + d * Vec3::new(0.6, 0.5, 1.0).normalize();
        let forward = (c - eye).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        StandardView {
            eye,
            forward,
            right,
            up,
            tan_half: (0.5f32 * 45.0 * std::f32::consts::PI / 180.0).tan(),
            width: 1024,
            height: 1024,
            light: c + d * Vec3::new(0.3, 1.0, 0.2),
            diag: d,
        }
    }

    /// A custom pinhole camera at `eye` looking at `target`, `up` roughly up, vertical field of view
    /// `fov_deg`; `light` and the offset scale `diag` as in the standard view. `None` if degenerate.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, fov_deg: f32, light: Vec3, diag: f32) -> Option<Self> {
        let forward = (target - eye).try_normalize()?;
        let right = forward.cross(up).try_normalize()?;
        let up = right.cross(forward);
        if !(fov_deg > 0.0 && fov_deg < 180.0) {
            return None;
        }
        let tan_half = (0.5 * fov_deg.to_radians()).tan();
        Some(StandardView { eye, forward, right, up, tan_half, width: 1024, height: 1024, light, diag })
    }

    /// The same view with the light moved to `light`.
    pub fn with_light(self, light: Vec3) -> Self {
        StandardView { light, ..self }
    }

    /// The same view at another resolution (square pixels; the vertical field of view is kept).
    pub fn with_size(self, width: u32, height: u32) -> Self {
        StandardView { width, height, ..self }
    }

    /// The primary ray through the centre of pixel (x, y), row 0 at the top.
    #[inline]
    pub fn primary_ray(&self, x: u32, y: u32) -> Ray {
        let aspect = self.width as f32 / self.height as f32;
        let sx = (2.0 * (x as f32 + 0.5) / self.width as f32 - 1.0) * self.tan_half * aspect;
        let sy = (1.0 - 2.0 * (y as f32 + 0.5) / self.height as f32) * self.tan_half;
        Ray::new(self.eye, (self.forward + sx * self.right + sy * self.up).normalize())
    }

    /// All primary rays, row by row.
    pub fn primary_rays(&self) -> Vec<Ray> {
        (0..self.height).flat_map(|y| (0..self.width).map(move |x| self.primary_ray(x, y))).collect()
    }

    /// The shadow ray of a hit at `t` on `primary` with geometric normal `n`: from the hit point pushed
    /// off the surface by 1e-4 of the diagonal (toward the eye) to the light.
    #[inline]
    pub fn shadow_ray(&self, primary: &Ray, t: f32, n: Vec3) -> Ray {
        let n = if n.dot(primary.dir) > 0.0 { -n } else { n };
        let origin = primary.at(t) + 1e-4 * self.diag * n;
        let to_light = self.light - origin;
        let dist = to_light.length();
        Ray::segment(origin, to_light / dist, 0.0, dist)
    }
}
