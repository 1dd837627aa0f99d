//! `create_rays_pinhole`: a pinhole camera's rays as the (H, W, 6) float32 array Open3D's
//! `RaycastingScene.create_rays_pinhole` returns, from intrinsic and extrinsic matrices or from a
//! look-at view (fov, center, eye, up), with the same conventions (pixel centres, unnormalised
//! directions with camera z = 1, Open3D's look-at rotation).

use glam::{DMat3, DVec3, Vec3};
use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyDict, PyTuple};

use crate::arrays::describe;
use crate::results::shaped;

/// A float64 array of `shape` read from any array-like; `what` names it in errors.
fn matrix(a: &Bound<'_, PyAny>, what: &str, shape: &[usize]) -> PyResult<Vec<f64>> {
    let py = a.py();
    let np = py.import("numpy")?;
    let form = format!("{shape:?}").replace('[', "(").replace(']', if shape.len() == 1 { ",)" } else { ")" });
    let refuse = || PyTypeError::new_err(format!("{what}: expected numbers of shape {form}, got {}", describe(a)));
    let kwargs = [("dtype", np.getattr("float64")?)].into_py_dict(py)?;
    let arr = np.call_method("ascontiguousarray", (a,), Some(&kwargs)).map_err(|_| refuse())?;
    let arr = arr.extract::<PyReadonlyArrayDyn<f64>>().map_err(|_| refuse())?;
    if arr.shape() != shape {
        return Err(PyValueError::new_err(format!("{what}: expected shape {form}, got {}", describe(a))));
    }
    let v = arr.as_slice()?.to_vec();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("{what}: has a non-finite value")));
    }
    Ok(v)
}

fn vec3(a: &Bound<'_, PyAny>, what: &str) -> PyResult<DVec3> {
    let v = matrix(a, what, &[3])?;
    Ok(DVec3::new(v[0], v[1], v[2]))
}

/// Rays of pixel centres `(x + 0.5, y + 0.5)` through intrinsic `k` (rows) and world-to-camera
/// extrinsic `e` (rows, 4 x 4): origin `-R^T t`, direction `R^T K^-1 (x + 0.5, y + 0.5, 1)`.
fn rays_from_matrices(k: &[f64], e: &[f64], width: usize, height: usize) -> PyResult<Vec<f32>> {
    let row = |m: &[f64], n: usize, i: usize| DVec3::new(m[n * i], m[n * i + 1], m[n * i + 2]);
    let k_mat = DMat3::from_cols(row(k, 3, 0), row(k, 3, 1), row(k, 3, 2)).transpose();
    if k_mat.determinant() == 0.0 {
        return Err(PyValueError::new_err("intrinsic_matrix: is singular"));
    }
    let rt = DMat3::from_cols(row(e, 4, 0), row(e, 4, 1), row(e, 4, 2)); // R^T: its columns are R's rows
    let t = DVec3::new(e[3], e[7], e[11]);
    let origin = (-(rt * t)).as_vec3();
    let m = (rt * k_mat.inverse()).as_mat3();
    let mut out = Vec::with_capacity(width * height * 6);
    for y in 0..height {
        for x in 0..width {
            let d = m * Vec3::new(x as f32 + 0.5, y as f32 + 0.5, 1.0);
            out.extend_from_slice(&[origin.x, origin.y, origin.z, d.x, d.y, d.z]);
        }
    }
    Ok(out)
}

/// The look-at form: horizontal field of view `fov_deg`, principal point at the image centre, and
/// Open3D's rotation (rows: `normalize(up x f)`, `f x row 0`, `f = normalize(center - eye)`).
fn look_at(fov_deg: f64, center: DVec3, eye: DVec3, up: DVec3, width: usize, height: usize) -> PyResult<Vec<f32>> {
    if !(fov_deg > 0.0 && fov_deg < 180.0) {
        return Err(PyValueError::new_err(format!("fov_deg: {fov_deg} is not in (0, 180)")));
    }
    let f = 0.5 * width as f64 / (0.5 * fov_deg.to_radians()).tan();
    let k = [f, 0.0, 0.5 * width as f64, 0.0, f, 0.5 * height as f64, 0.0, 0.0, 1.0];
    let front = center - eye;
    if front.length() == 0.0 {
        return Err(PyValueError::new_err("center, eye: the camera looks at its own position"));
    }
    if up.length() == 0.0 {
        return Err(PyValueError::new_err("up: is the zero vector"));
    }
    let r2 = front / front.length();
    let r0 = (up / up.length()).cross(r2);
    if r0.length() == 0.0 {
        return Err(PyValueError::new_err("up: is parallel to the view direction (center - eye)"));
    }
    let r0 = r0 / r0.length();
    let r1 = r2.cross(r0);
    let rot = DMat3::from_cols(r0, r1, r2).transpose(); // rows r0, r1, r2
    let t = -(rot * eye);
    let e = [r0.x, r0.y, r0.z, t.x, r1.x, r1.y, r1.z, t.y, r2.x, r2.y, r2.z, t.z, 0.0, 0.0, 0.0, 1.0];
    rays_from_matrices(&k, &e, width, height)
}

/// Binds `args` then `kwargs` to `names` (in order); every name must be given once.
fn bind<'py>(
    args: &Bound<'py, PyTuple>,
    kwargs: Option<&Bound<'py, PyDict>>,
    names: &[&str],
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let form = names.join(", ");
    if args.len() > names.len() {
        return Err(PyTypeError::new_err(format!(
            "create_rays_pinhole({form}): takes {} arguments, got {}",
            names.len(),
            args.len()
        )));
    }
    let mut got: Vec<Option<Bound<'py, PyAny>>> = args.iter().map(Some).collect();
    got.resize(names.len(), None);
    if let Some(kw) = kwargs {
        for (key, value) in kw.iter() {
            let key: String = key.extract()?;
            let Some(i) = names.iter().position(|n| *n == key) else {
                return Err(PyTypeError::new_err(format!("create_rays_pinhole({form}): unexpected argument {key:?}")));
            };
            if got[i].is_some() {
                return Err(PyTypeError::new_err(format!("create_rays_pinhole: {key} given twice")));
            }
            got[i] = Some(value);
        }
    }
    got.into_iter()
        .zip(names)
        .map(|(v, n)| v.ok_or_else(|| PyTypeError::new_err(format!("create_rays_pinhole({form}): {n} is missing"))))
        .collect()
}

fn pixels(a: &Bound<'_, PyAny>, what: &str) -> PyResult<usize> {
    let n: i64 =
        a.extract().map_err(|_| PyTypeError::new_err(format!("{what}: expected an int, got {}", describe(a))))?;
    if n < 1 {
        return Err(PyValueError::new_err(format!("{what}: must be >= 1, got {n}")));
    }
    usize::try_from(n).map_err(|_| PyValueError::new_err(format!("{what}: {n} is too large")))
}

/// `create_rays_pinhole(fov_deg, center, eye, up, width_px, height_px)` or
/// `create_rays_pinhole(intrinsic_matrix, extrinsic_matrix, width_px, height_px)`: a pinhole camera's
/// rays, (height_px, width_px, 6) float32, as Open3D's `RaycastingScene.create_rays_pinhole` makes
/// them (pass them to `cast_rays` as they are). `fov_deg` is the horizontal field of view; the
/// extrinsic matrix maps world to camera coordinates.
#[pyfunction]
#[pyo3(signature = (*args, **kwargs))]
pub fn create_rays_pinhole<'py>(
    py: Python<'py>,
    args: &Bound<'py, PyTuple>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let matrices = kwargs.is_some_and(|k| k.contains("intrinsic_matrix").unwrap_or(false))
        || args.get_item(0).is_ok_and(|a| a.extract::<f64>().is_err());
    let (rays, w, h) = if matrices {
        let a = bind(args, kwargs, &["intrinsic_matrix", "extrinsic_matrix", "width_px", "height_px"])?;
        let (w, h) = (pixels(&a[2], "width_px")?, pixels(&a[3], "height_px")?);
        let k = matrix(&a[0], "intrinsic_matrix", &[3, 3])?;
        let e = matrix(&a[1], "extrinsic_matrix", &[4, 4])?;
        (py.detach(|| rays_from_matrices(&k, &e, w, h))?, w, h)
    } else {
        let a = bind(args, kwargs, &["fov_deg", "center", "eye", "up", "width_px", "height_px"])?;
        let fov: f64 = a[0]
            .extract()
            .map_err(|_| PyTypeError::new_err(format!("fov_deg: expected a float, got {}", describe(&a[0]))))?;
        let (center, eye, up) = (vec3(&a[1], "center")?, vec3(&a[2], "eye")?, vec3(&a[3], "up")?);
        let (w, h) = (pixels(&a[4], "width_px")?, pixels(&a[5], "height_px")?);
        (py.detach(|| look_at(fov, center, eye, up, w, h))?, w, h)
    };
    shaped(py, rays, &[h, w], &[6])
}
