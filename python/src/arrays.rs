//! Arrays as users pass them: rays (..., 6) and points (..., 3) as float32 (read in place when
//! C-contiguous), float64, integers or nested lists (converted once); per-ray ends and starts; results
//! shaped like the input's leading dimensions. Every error names the argument.

use glam::Vec3;
use kd::Ray;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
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
        let form = format!("(..., {k})");
        let arr = as_f32(a, what, &form)?;
        let shape = arr.shape().to_vec();
        if shape.last() != Some(&k) {
            return Err(PyValueError::new_err(format!("{what}: expected shape {form}, got {}", describe(a))));
        }
        let rows = Rows { arr, lead: shape[..shape.len() - 1].to_vec() };
        if let Some(i) = rows.data().iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!("{what}: row {} has a non-finite value", i / k)));
        }
        Ok(rows)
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

/// `v` as a numpy array of shape `lead + tail`.
pub fn shaped<'py, T: numpy::Element>(
    py: Python<'py>,
    v: Vec<T>,
    lead: &[usize],
    tail: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let dims: Vec<usize> = lead.iter().chain(tail).copied().collect();
    Ok(PyArray1::from_vec(py, v).reshape(dims)?.into_any())
}

/// Ray arrays read from numpy: rows of 6 floats, and per-ray or constant ends.
pub struct RayArgs<'py> {
    rays: Rows<'py>,
    tnear: End<'py>,
    tfar: End<'py>,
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
}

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
    /// Rays of any shape (..., 6) (origin, direction; a direction of 0 is refused) and their ends:
    /// floats, or one value per ray in any shape.
    pub fn read(
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        let rows = Rows::read(rays, "rays", 6)?;
        let n = rows.count();
        {
            let data = rows.data();
            if let Some(i) = (0..n).find(|&i| data[6 * i + 3..6 * i + 6].iter().all(|&d| d == 0.0)) {
                return Err(PyValueError::new_err(format!("rays: row {i} has a zero direction")));
            }
        }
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
        Ok(RayArgs { rays: rows, tnear, tfar })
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
        RayView { data: self.rays.data(), tnear: interval(&self.tnear), tfar: interval(&self.tfar) }
    }
}

impl RayView<'_> {
    pub fn len(&self) -> usize {
        self.data.len() / 6
    }

    #[inline]
    pub fn ray(&self, i: usize) -> Ray {
        let r = &self.data[6 * i..6 * i + 6];
        Ray::segment(Vec3::new(r[0], r[1], r[2]), Vec3::new(r[3], r[4], r[5]), self.tnear.at(i), self.tfar.at(i))
    }

    /// Every ray, in order.
    pub fn rays(&self) -> Vec<Ray> {
        (0..self.len()).map(|i| self.ray(i)).collect()
    }
}
