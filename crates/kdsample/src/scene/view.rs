//! The standard view: the exact primary and shadow rays that `kdsample bench`, the Embree peer
//! (`../shared/peers/embree_peer.c`) and the C API's example all trace, so their throughputs and
//! answers compare like for like (README's "Standard view").

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::{Aabb, Ray};
use crate::scene::Camera;

/// A world axis as "up" for the standard view (`--up`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Up {
    X,
    Y,
    Z,
}

impl Up {
    /// The up axis a scene's box suggests: its thinnest axis when that extent is below a quarter of
    /// the second thinnest (a terrain, a floor plan: look from above), else +Y (the standard view's).
    pub fn guess(b: &Aabb) -> Up {
        let e = b.extent();
        let mut axes = [(e.y, Up::Y), (e.x, Up::X), (e.z, Up::Z)];
        // Stable: on a tie Y stays first.
        axes.sort_by(|p, q| p.0.total_cmp(&q.0));
        if axes[0].0 < 0.25 * axes[1].0 { axes[0].1 } else { Up::Y }
    }

    /// The axis closest to direction `v` (either sign), ties to Y.
    pub fn nearest(v: Vec3) -> Up {
        let a = v.abs();
        if a.y >= a.x && a.y >= a.z {
            Up::Y
        } else if a.z >= a.x {
            Up::Z
        } else {
            Up::X
        }
    }

    /// The standard view's frame with this axis up: (across, up, toward the eye's side), a cyclic
    /// permutation of (X, Y, Z), so every frame is right-handed like the Y-up one.
    pub fn frame(self) -> (Vec3, Vec3, Vec3) {
        match self {
            Up::Y => (Vec3::X, Vec3::Y, Vec3::Z),
            Up::Z => (Vec3::Y, Vec3::Z, Vec3::X),
            Up::X => (Vec3::Z, Vec3::X, Vec3::Y),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Up::X => "x",
            Up::Y => "y",
            Up::Z => "z",
        }
    }
}

/// A pinhole camera and point light placed from the scene's box, as README's "Standard view" defines.
#[derive(Clone, Copy, Debug, PartialEq)]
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
        // The Y-up frame is X, Y, Z: with_up's sums are then exactly today's constants.
        Self::with_up(b, Up::Y)
    }

    /// The standard view of box `b` in the frame whose up axis is `up` ([`Up::frame`]: across a, up u,
    /// out f): eye c + d normalize(0.6 a + 0.5 u + 1.0 f), light c + d (0.3 a + 1.0 u + 0.2 f). `Up::Y`
    /// is [`StandardView::new`] exactly.
    pub fn with_up(b: &Aabb, up: Up) -> Self {
        let (a, u, f) = up.frame();
        let c = b.center();
        let d = b.extent().length();
        let eye = c + d * (0.6 * a + 0.5 * u + 1.0 * f).normalize();
        let forward = (c - eye).normalize();
        let right = forward.cross(u).normalize();
        let up = right.cross(forward);
        StandardView {
            eye,
            forward,
            right,
            up,
            tan_half: (0.5f32 * 45.0 * std::f32::consts::PI / 180.0).tan(),
            width: 1024,
            height: 1024,
            light: c + d * (0.3 * a + 1.0 * u + 0.2 * f),
            diag: d,
        }
    }

    /// A scene's own camera as a view of box `b`, 1024 x 1024: its eye, forward, right and up as the
    /// file gives them (a mirrored pbrt camera stays mirrored), its field of view vertical on this square
    /// image; light and diagonal as the standard view's of `b` whose up axis is nearest the camera's up.
    /// `None` if the camera is degenerate.
    pub fn from_camera(cam: &Camera, b: &Aabb) -> Option<Self> {
        let ok = [cam.eye, cam.forward, cam.right, cam.up].iter().all(|v| v.is_finite())
            && cam.forward != Vec3::ZERO
            && cam.fov_deg > 0.0
            && cam.fov_deg < 180.0;
        if !ok {
            return None;
        }
        let base = StandardView::with_up(b, Up::nearest(cam.up));
        Some(StandardView {
            eye: cam.eye,
            forward: cam.forward,
            right: cam.right,
            up: cam.up,
            tan_half: (0.5 * cam.fov_deg.to_radians()).tan(),
            width: 1024,
            height: 1024,
            light: base.light,
            diag: base.diag,
        })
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

    /// A square view at another resolution with its field of view across the shorter axis, as pbrt
    /// reads a camera's `fov`: as [`Self::with_size`] when wider than tall, else the horizontal angle is
    /// kept and the vertical one widens.
    pub fn with_size_shorter_axis(self, width: u32, height: u32) -> Self {
        let tan_half = if height > width { self.tan_half * height as f32 / width as f32 } else { self.tan_half };
        StandardView { width, height, tan_half, ..self }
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
