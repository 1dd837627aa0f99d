//! `KdTree(points)`'s point queries, as scipy's `cKDTree` answers them: k nearest and within a radius,
//! exact in float64 on the points as given (the float64 tree of `spatial.rs`).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};

use crate::arrays::read_query_points_f64;
use crate::results::shaped;
use crate::tree::KdTree;

#[pymethods]
impl KdTree {
    /// The `k` nearest points of each query point (..., 3), as scipy's `cKDTree.query`: `(d, i)`,
    /// float64 distances and int64 indices into the points given, shaped (...) for k = 1 and (..., k)
    /// otherwise; `inf` and `len(tree)` where the tree has fewer than `k` points. Exact; ties go to
    /// the lower index. For a tree over points.
    #[pyo3(signature = (x, k=1, nthreads=0))]
    fn query<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        k: usize,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let tree = self.exact_points()?;
        if k == 0 {
            return Err(PyValueError::new_err("k: must be >= 1"));
        }
        let (qs, lead) = read_query_points_f64(x, "x")?;
        let (d, i) = self.run(py, nthreads, || tree.query(&qs, k))?;
        let tail: &[usize] = if k == 1 { &[] } else { &[k] };
        PyTuple::new(py, [shaped(py, d, &lead, tail)?, shaped(py, i, &lead, tail)?])
    }

    /// The indices of the points within distance `r` of each query point, as scipy's
    /// `cKDTree.query_ball_point` (sorted): a list for one point (3,), a list of lists for (N, 3).
    #[pyo3(signature = (x, r, nthreads=0))]
    fn query_ball_point<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        r: f64,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let tree = self.exact_points()?;
        if r.is_nan() || r < 0.0 || r.is_infinite() {
            return Err(PyValueError::new_err(format!("r: must be a finite radius >= 0, got {r}")));
        }
        let (qs, lead) = read_query_points_f64(x, "x")?;
        let lists = self.run(py, nthreads, || tree.within(&qs, r))?;
        if lead.is_empty() {
            return Ok(PyList::new(py, &lists[0])?.into_any());
        }
        Ok(PyList::new(py, lists)?.into_any())
    }
}
