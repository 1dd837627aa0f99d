//! A scene's own camera, as its file defines it: pbrt's `Camera "perspective"` (placed by `LookAt` and
//! the other transforms before it) and glTF's perspective camera nodes. Renderers look through it
//! when present instead of the standard view.

use glam::{DMat4, DVec4, Vec3};

/// A pinhole camera in world space.
///
/// `forward`, `up` and `right` are unit vectors taken from the file's camera-to-world transform as
/// they are (none recomputed from the others), so a handedness flip in the file (pbrt's common
/// `Scale -1 1 1`) shows as pbrt shows it: image x runs along `right`, image y (upward) along `up`.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub right: Vec3,
    /// Field of view in degrees, pbrt's meaning: the angle across the image's shorter axis. A glTF
    /// camera's `yfov` is the vertical angle; the two agree for square images (the experiment's views,
    /// the default 1024 x 1024 render) and for images wider than tall.
    pub fov_deg: f32,
    /// Where it came from, for messages and reports: `pbrt Camera "perspective" (scene.pbrt line 8)`.
    pub source: String,
}

impl Camera {
    /// The camera of camera-to-world transform `m` (camera at its origin): eye `m (0,0,0,1)`, forward
    /// `m (0,0,fwd_z,0)`, up `m (0,1,0,0)`, right `m (1,0,0,0)`, each direction normalised. pbrt looks
    /// along camera +z (`fwd_z` 1), glTF along -z (`fwd_z` -1). `None` if the transform is not finite
    /// or collapses a direction.
    pub fn from_transform(m: &DMat4, fwd_z: f64, fov_deg: f32, source: String) -> Option<Camera> {
        let p = *m * DVec4::new(0.0, 0.0, 0.0, 1.0);
        if !(p.is_finite() && p.w != 0.0) {
            return None;
        }
        let dir = |v: DVec4| (*m * v).truncate().try_normalize().map(|d| d.as_vec3());
        let eye = (p.truncate() / p.w).as_vec3();
        let forward = dir(DVec4::new(0.0, 0.0, fwd_z, 0.0))?;
        let up = dir(DVec4::new(0.0, 1.0, 0.0, 0.0))?;
        let right = dir(DVec4::new(1.0, 0.0, 0.0, 0.0))?;
        (eye.is_finite() && fov_deg > 0.0 && fov_deg < 180.0).then_some(Camera {
            eye,
            forward,
            up,
            right,
            fov_deg,
            source,
        })
    }
}
