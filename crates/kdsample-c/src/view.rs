//! The standard view (README's): the camera, light and rays kdsample's `bench`, the Embree peer and
//! the examples trace, so a C program's answers can be set beside the Rust library's ray for ray.

use glam::Vec3;
use kd::Ray;
use kd::scene::view::{StandardView, Up};

use crate::scene::KdsTree;
use crate::status::{ApiError, ApiResult, KdsStatus, arg, guard, read, write};
use crate::types::*;

impl From<StandardView> for KdsView {
    fn from(v: StandardView) -> Self {
        KdsView {
            eye: v.eye.to_array(),
            forward: v.forward.to_array(),
            right: v.right.to_array(),
            up: v.up.to_array(),
            tan_half: v.tan_half,
            width: v.width,
            height: v.height,
            light: v.light.to_array(),
            diag: v.diag,
        }
    }
}

impl From<KdsView> for StandardView {
    fn from(v: KdsView) -> Self {
        let f = Vec3::from_array;
        StandardView {
            eye: f(v.eye),
            forward: f(v.forward),
            right: f(v.right),
            up: f(v.up),
            tan_half: v.tan_half,
            width: v.width,
            height: v.height,
            light: f(v.light),
            diag: v.diag,
        }
    }
}

fn kds_ray(r: Ray) -> KdsRay {
    KdsRay { org: r.origin.to_array(), dir: r.dir.to_array(), tnear: r.t_min, tfar: r.t_max }
}

/// Checks a view a caller filled or changed: a size, finite vectors.
fn checked(v: KdsView) -> ApiResult<StandardView> {
    let all = [v.eye, v.forward, v.right, v.up, v.light];
    if v.width == 0 || v.height == 0 {
        return Err(ApiError::invalid(format!("view: size {} x {} (each must be at least 1)", v.width, v.height)));
    }
    if !(all.iter().flatten().all(|c| c.is_finite()) && v.tan_half.is_finite() && v.diag.is_finite()) {
        return Err(ApiError::new(KdsStatus::KDS_ERROR_NON_FINITE, "view: has a non-finite value"));
    }
    Ok(v.into())
}

/// The standard view of `tree`'s box, `width` x `height` pixels (vertical field of view 45 degrees),
/// with up axis `up` (a `KDS_UP_*`), into `*view`.
///
/// # Safety
/// `tree` must be a live tree, `view` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_standard_view(
    tree: *const KdsTree,
    up: u32,
    width: u32,
    height: u32,
    view: *mut KdsView,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let tree = unsafe { arg(tree, "tree") }?;
        let b = tree.accel.tree().bounds();
        let up = match up {
            KDS_UP_GUESS => Up::guess(&b),
            KDS_UP_X => Up::X,
            KDS_UP_Y => Up::Y,
            KDS_UP_Z => Up::Z,
            u => return Err(ApiError::invalid(format!("up: {u} is not a KDS_UP_* value (0 to 3)"))),
        };
        if width == 0 || height == 0 {
            return Err(ApiError::invalid(format!("size {width} x {height} (each must be at least 1)")));
        }
        let v = StandardView::with_up(&b, up).with_size(width, height);
        // SAFETY: as above.
        unsafe { write(view, v.into(), "view") }
    })
}

/// The primary ray through the centre of pixel (`x`, `y`) of `*view` (row 0 at the top) into `*ray`.
///
/// # Safety
/// `view` must be a valid view, `ray` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_view_primary_ray(view: *const KdsView, x: u32, y: u32, ray: *mut KdsRay) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let v = checked(unsafe { read(view, "view") }?)?;
        if x >= v.width || y >= v.height {
            let msg = format!("pixel ({x}, {y}) is outside the {} x {} view", v.width, v.height);
            return Err(ApiError::new(KdsStatus::KDS_ERROR_OUT_OF_RANGE, msg));
        }
        // SAFETY: as above.
        unsafe { write(ray, kds_ray(v.primary_ray(x, y)), "ray") }
    })
}

/// The shadow ray of `*hit` on `*primary` toward `view->light`: from the hit point pushed 1e-4 of the
/// box diagonal off the surface (toward the side the ray came from), ending at the light.
///
/// # Safety
/// `view`, `primary` and `hit` must be valid, `ray` writable (it may be `primary`'s memory).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_view_shadow_ray(
    view: *const KdsView,
    primary: *const KdsRay,
    hit: *const KdsHit,
    ray: *mut KdsRay,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (v, p, h) = unsafe { (checked(read(view, "view")?)?, read(primary, "primary")?, read(hit, "hit")?) };
        if h.geom_id == KDS_INVALID_ID {
            return Err(ApiError::invalid("hit: is a miss (no point to start a shadow ray at)"));
        }
        let primary = Ray::segment(Vec3::from_array(p.org), Vec3::from_array(p.dir), p.tnear, p.tfar);
        // SAFETY: as above.
        unsafe { write(ray, kds_ray(v.shadow_ray(&primary, h.t, Vec3::from_array(h.ng))), "ray") }
    })
}
