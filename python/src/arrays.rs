//! Arrays as users pass them, read and checked in one place: a mesh's vertices and faces, rays (..., 6)
//! and points (..., 3) as float32 (read in place when C-contiguous), float64, integers or nested lists
//! (converted once), per-ray ends and starts, radii. Every error names the argument. A ray that cannot
//! be traced (a zero direction or a non-finite value) is not an error: it answers as a miss, as in
//! Open3D, so one bad row does not fail a batch.

use glam::Vec3;
use kd::Ray;
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::IntoPyDict;

/// What an argument holds, for error messages: `float64 of shape (3, 5)`, or its type.
pub fn describe(a: &Bound<'_, PyAny>) -> String {
    let dtype = a.getattr("dtype").map(|d| d.to_string()).unwrap_or_else(|_| a.get_type().to_string());
    let shape = a.getattr("shape").map(|s| s.to_string()).unwrap_or_default();
    if shape.is_empty() { dtype } else { format!("{dtype} of shape {shape}") }
}

/// `a` as a C-contiguous float32 numpy array: itself when it already is one, else one converted
/// copy (float64, integers, nested lists). Booleans, strings and objects are refused.
fn as_f32<'py>(a: &Bound<'py, PyAny>, what: &str, form: &str) -> PyResult<PyReadonlyArrayDyn<'py, f32>> {
    as_contiguous(a, what, form, "float32")
}

/// `a` as a C-contiguous numpy array of `T` (numpy's name `dtype`): itself when it already is one,
/// else one converted copy of a float, integer or nested-list input; anything else is refused.
fn as_contiguous<'py, T: numpy::Element>(
    a: &Bound<'py, PyAny>,
    what: &str,
    form: &str,
    dtype: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, T>> {
    if let Ok(x) = a.extract::<PyReadonlyArrayDyn<'py, T>>()
        && x.is_c_contiguous()
    {
        return Ok(x);
    }
    let py = a.py();
    let refuse = || {
        PyTypeError::new_err(format!(
            "{what}: expected a float32 or float64 array of shape {form}, got {}",
            describe(a)
        ))
    };
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (a,)).map_err(|_| refuse())?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        return Err(refuse());
    }
    let kwargs = [("dtype", np.getattr(dtype)?)].into_py_dict(py)?;
    let conv = np.call_method("ascontiguousarray", (arr,), Some(&kwargs))?;
    conv.extract::<PyReadonlyArrayDyn<'py, T>>().map_err(|_| refuse())
}

/// A float32 array of shape (..., k): `lead` is the shape without the last axis.
pub struct Rows<'py> {
    arr: PyReadonlyArrayDyn<'py, f32>,
    pub lead: Vec<usize>,
}

impl<'py> Rows<'py> {
    /// Reads `a` as rows of `k` finite floats; `what` names the argument in errors.
    pub fn read(a: &Bound<'py, PyAny>, what: &str, k: usize) -> PyResult<Self> {
        let rows = Self::read_any(a, what, k)?;
        if let Some(i) = rows.data().iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!("{what}: row {} has a non-finite value", i / k)));
        }
        Ok(rows)
    }

    /// Reads `a` as rows of `k` floats, finite or not.
    fn read_any(a: &Bound<'py, PyAny>, what: &str, k: usize) -> PyResult<Self> {
        let form = format!("(..., {k})");
        let arr = as_f32(a, what, &form)?;
        let shape = arr.shape().to_vec();
        if shape.last() != Some(&k) {
            return Err(PyValueError::new_err(format!("{what}: expected shape {form}, got {}", describe(a))));
        }
        Ok(Rows { arr, lead: shape[..shape.len() - 1].to_vec() })
    }

    pub fn data(&self) -> &[f32] {
        self.arr.as_slice().expect("as_f32 returns C-contiguous arrays")
    }

    /// Number of rows.
    pub fn count(&self) -> usize {
        self.lead.iter().product()
    }
}

/// Points (..., 3) as vectors; `what` names the argument.
pub fn read_query_points(a: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<Vec3>, Vec<usize>)> {
    let rows = Rows::read(a, what, 3)?;
    let pts = rows.data().chunks_exact(3).map(|r| Vec3::new(r[0], r[1], r[2])).collect();
    Ok((pts, rows.lead))
}

/// Points (..., 3) in float64 (float32 and integers widened exactly), row-major, and the leading shape.
pub fn read_query_points_f64(a: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let x = as_contiguous::<f64>(a, what, "(..., 3)", "float64")?;
    let shape = x.shape().to_vec();
    if shape.last() != Some(&3) {
        return Err(PyValueError::new_err(format!("{what}: expected shape (..., 3), got {}", describe(a))));
    }
    let data = x.as_slice()?.to_vec();
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!("{what}: row {} has a non-finite value", i / 3)));
    }
    Ok((data, shape[..shape.len() - 1].to_vec()))
}

/// `radius`: one float for every point, or an array of one per point (`n`).
pub fn read_radius(a: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f32>> {
    if let Ok(r) = a.extract::<f64>() {
        return Ok(vec![r as f32]);
    }
    let arr = as_f32(a, "radius", "(N,) or a float")?;
    if arr.shape().len() != 1 {
        return Err(PyValueError::new_err(format!("radius: expected a float or shape ({n},), got {}", describe(a))));
    }
    if arr.len() != n {
        return Err(PyValueError::new_err(format!("radius: expected {n} values (one per point), got {}", arr.len())));
    }
    Ok(arr.as_slice().expect("as_f32 returns C-contiguous arrays").to_vec())
}

/// Ray arrays read from numpy: rows of 6 floats, and per-ray or constant ends.
pub struct RayArgs<'py> {
    rays: Rows<'py>,
    tnear: End<'py>,
    tfar: End<'py>,
    /// One flag per ray when some cannot be traced (they answer as misses); empty when all can.
    untraceable: Vec<bool>,
}

enum End<'py> {
    Const(f32),
    PerRay(PyReadonlyArrayDyn<'py, f32>),
}

/// `start_leaves`: None, or one uint32 per ray (as `cast_rays` returns them; any value is safe).
pub fn read_starts(a: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Option<Vec<u32>>> {
    let Some(a) = a.filter(|a| !a.is_none()) else { return Ok(None) };
    let err = || {
        PyTypeError::new_err(format!(
            "start_leaves: expected a uint32 numpy array with one value per ray (cast_rays' start_leaves), got {}",
            describe(a)
        ))
    };
    let flat = a.call_method0("ravel").map_err(|_| err())?;
    let arr = flat.extract::<PyReadonlyArray1<u32>>().map_err(|_| err())?;
    one_per_ray("start_leaves", n, arr.len())?;
    Ok(Some(arr.as_array().to_vec()))
}

/// Checks that a per-ray argument `what` holds one value for each of `n` rays.
pub fn one_per_ray(what: &str, n: usize, len: usize) -> PyResult<()> {
    if len != n {
        return Err(PyValueError::new_err(format!("{what}: expected {n} values (one per ray), got {len}")));
    }
    Ok(())
}

/// Slices of [`RayArgs`], free of the GIL's lifetime, for the parallel casts.
#[derive(Clone, Copy)]
pub struct RayView<'a> {
    data: &'a [f32],
    tnear: Interval<'a>,
    tfar: Interval<'a>,
    untraceable: &'a [bool],
}

/// What an untraceable ray is traced as: an empty interval (t from 1 to 0), which no triangle, sphere
/// or cell can meet, so every query answers it as a miss (no hit, not occluded, no crossings).
const MISS: Ray = Ray { origin: Vec3::ZERO, dir: Vec3::Z, t_min: 1.0, t_max: 0.0 };

#[derive(Clone, Copy)]
enum Interval<'a> {
    Const(f32),
    PerRay(&'a [f32]),
}

impl Interval<'_> {
    #[inline]
    fn at(&self, i: usize) -> f32 {
        match self {
            Interval::Const(v) => *v,
            Interval::PerRay(a) => a[i],
        }
    }
}

impl<'py> RayArgs<'py> {
    /// Rays of any shape (..., 6) (origin, direction) and their ends: floats, or one value per ray in
    /// any shape. A ray with a zero direction or a non-finite value answers as a miss.
    pub fn read(
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        let rows = Rows::read_any(rays, "rays", 6)?;
        let n = rows.count();
        let traceable = |r: &[f32]| r.iter().all(|v| v.is_finite()) && r[3..].iter().any(|&d| d != 0.0);
        let data = rows.data();
        let untraceable = match data.chunks_exact(6).position(|r| !traceable(r)) {
            None => Vec::new(),
            Some(_) => data.chunks_exact(6).map(|r| !traceable(r)).collect(),
        };
        let end = |a: Option<&Bound<'py, PyAny>>, what: &str, default: f32| -> PyResult<End<'py>> {
            let Some(a) = a.filter(|a| !a.is_none()) else { return Ok(End::Const(default)) };
            if let Ok(v) = a.extract::<f32>() {
                if v.is_nan() {
                    return Err(PyValueError::new_err(format!("{what}: NaN")));
                }
                return Ok(End::Const(v));
            }
            let arr = as_f32(a, what, "(N,) (one per ray) or a float")?;
            one_per_ray(what, n, arr.len())?;
            if let Some(i) = arr.as_slice().expect("contiguous").iter().position(|v| v.is_nan()) {
                return Err(PyValueError::new_err(format!("{what}: value {i} is NaN")));
            }
            Ok(End::PerRay(arr))
        };
        let tnear = end(tnear, "tnear", 0.0)?;
        let tfar = end(tfar, "tfar", f32::INFINITY)?;
        Ok(RayArgs { rays: rows, tnear, tfar, untraceable })
    }

    /// The rays' leading shape (the input's shape without its last axis).
    pub fn lead(&self) -> &[usize] {
        &self.rays.lead
    }

    pub fn view(&self) -> RayView<'_> {
        fn interval<'a>(e: &'a End<'_>) -> Interval<'a> {
            match e {
                End::Const(v) => Interval::Const(*v),
                End::PerRay(a) => Interval::PerRay(a.as_slice().expect("as_f32 returns contiguous arrays")),
            }
        }
        RayView {
            data: self.rays.data(),
            tnear: interval(&self.tnear),
            tfar: interval(&self.tfar),
            untraceable: &self.untraceable,
        }
    }
}

impl RayView<'_> {
    pub fn len(&self) -> usize {
        self.data.len() / 6
    }

    /// Ray `i` (an untraceable one as a ray that meets nothing).
    #[inline]
    pub fn ray(&self, i: usize) -> Ray {
        if !self.untraceable.is_empty() && self.untraceable[i] {
            return MISS;
        }
        let r = &self.data[6 * i..6 * i + 6];
        Ray::segment(Vec3::new(r[0], r[1], r[2]), Vec3::new(r[3], r[4], r[5]), self.tnear.at(i), self.tfar.at(i))
    }

    /// Every ray, in order.
    pub fn rays(&self) -> Vec<Ray> {
        (0..self.len()).map(|i| self.ray(i)).collect()
    }
}

/// Reads an (N, 3) float32 or float64 array as points; the error names `what`.
pub fn read_points(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; 3]>> {
    if let Ok(a) = a.extract::<PyReadonlyArray2<f32>>() {
        check_cols(a.shape(), 3, what)?;
        return Ok(a.as_array().rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect());
    }
    if let Ok(a) = a.extract::<PyReadonlyArray2<f64>>() {
        check_cols(a.shape(), 3, what)?;
        return Ok(a.as_array().rows().into_iter().map(|r| [r[0] as f32, r[1] as f32, r[2] as f32]).collect());
    }
    Err(PyTypeError::new_err(format!(
        "{what}: expected a float32 or float64 numpy array of shape (N, 3), got {}",
        describe(a)
    )))
}

/// Faces read from numpy: triangles (F, 3), the common case, without a per-face allocation, or
/// polygons (F, K).
pub enum Faces {
    Triangles(Vec<[u32; 3]>),
    Polygons(Vec<Vec<u32>>),
}

impl Faces {
    pub fn scene(&self, positions: &[[f32; 3]]) -> kd::Result<kd::Scene> {
        match self {
            Faces::Triangles(f) => kd::Scene::from_indexed(positions, f),
            Faces::Polygons(f) => kd::Scene::from_indexed(positions, f),
        }
    }

    pub fn is_empty(&self) -> bool {
        match self {
            Faces::Triangles(f) => f.is_empty(),
            Faces::Polygons(f) => f.is_empty(),
        }
    }

    /// The faces as polygons (for several meshes in one scene).
    pub fn into_polygons(self) -> Vec<Vec<u32>> {
        match self {
            Faces::Triangles(t) => t.into_iter().map(|t| t.to_vec()).collect(),
            Faces::Polygons(p) => p,
        }
    }
}

/// Reads an (F, K) integer array (K >= 3) as faces; negative indices are refused.
pub fn read_faces(a: &Bound<'_, PyAny>) -> PyResult<Faces> {
    fn index<T: Copy + std::fmt::Display>(f: usize, i: T) -> PyResult<u32>
    where
        u32: TryFrom<T>,
    {
        u32::try_from(i)
            .map_err(|_| PyValueError::new_err(format!("faces: face {f} has vertex index {i}, not in [0, 2^32)")))
    }
    macro_rules! try_int {
        ($t:ty) => {
            if let Ok(a) = a.extract::<PyReadonlyArray2<$t>>() {
                let shape = a.shape();
                if shape[1] < 3 {
                    return Err(PyValueError::new_err(format!(
                        "faces: expected shape (F, 3) (or (F, K) polygons, K >= 3), got ({}, {})",
                        shape[0], shape[1]
                    )));
                }
                let arr = a.as_array();
                if shape[1] == 3 {
                    return arr
                        .rows()
                        .into_iter()
                        .enumerate()
                        .map(|(f, r)| Ok([index(f, r[0])?, index(f, r[1])?, index(f, r[2])?]))
                        .collect::<PyResult<_>>()
                        .map(Faces::Triangles);
                }
                return arr
                    .rows()
                    .into_iter()
                    .enumerate()
                    .map(|(f, r)| r.iter().map(|&i| index(f, i)).collect())
                    .collect::<PyResult<_>>()
                    .map(Faces::Polygons);
            }
        };
    }
    try_int!(u32);
    try_int!(i32);
    try_int!(i64);
    try_int!(u64);
    try_int!(u16);
    try_int!(i16);
    try_int!(u8);
    Err(PyTypeError::new_err(format!("faces: expected an integer numpy array of shape (F, 3), got {}", describe(a))))
}

fn check_cols(shape: &[usize], k: usize, what: &str) -> PyResult<()> {
    if shape[1] != k {
        return Err(PyValueError::new_err(format!(
            "{what}: expected shape (N, {k}), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    Ok(())
}
