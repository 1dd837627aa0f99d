//! `KdTree`'s surface queries, after Open3D's `RaycastingScene`: the nearest surface point, distances
//! (signed or not) and occupancy of query points (..., 3). Exact; a tree without triangles answers
//! infinite distances and points outside.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::read_query_points;
use crate::results::{Columns, shaped};
use crate::tree::KdTree;

fn check_nsamples(n: usize) -> PyResult<()> {
    if n.is_multiple_of(2) {
        return Err(PyValueError::new_err(format!("nsamples: must be an odd number >= 1, got {n}")));
    }
    Ok(())
}

#[pymethods]
impl KdTree {
    /// The surface point nearest each of `query_points` (..., 3) (Open3D's `compute_closest_points`):
    /// a dict of `points` (..., 3), `geometry_ids`, `primitive_ids`, `primitive_uvs` (..., 2) and
    /// `primitive_normals` (..., 3). Exact (a k-d tree search with a shrinking ball gives what testing
    /// every triangle gives); ties go to the lower face. Without triangles: points at infinity and
    /// invalid ids.
    #[pyo3(signature = (query_points, nthreads=0))]
    fn compute_closest_points<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let accel = self.surface()?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let n = pts.len();
        let (mut cols, mut points) = (Columns::misses(n), vec![f32::INFINITY; 3 * n]);
        if let Some(accel) = accel {
            let cps = self.run(py, nthreads, || accel.closest_points(&pts))?;
            let mut rows = cols.rows();
            for (k, c) in cps.iter().enumerate() {
                let c = c.as_ref().expect("finite query points on a tree with triangles have a nearest point");
                points[3 * k..3 * k + 3].copy_from_slice(&c.point.to_array());
                rows.put_point(k, c);
            }
        }
        let d = PyDict::new(py);
        d.set_item("points", shaped(py, points, &lead, &[3])?)?;
        cols.faces_into(py, &d, &lead, |f| self.ids(f))?;
        Ok(d)
    }

    /// The distance from each of `query_points` (..., 3) to the surface: float32 (...); inf without
    /// triangles.
    #[pyo3(signature = (query_points, nthreads=0))]
    fn compute_distance<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let accel = self.surface()?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let d = match accel {
            Some(a) => self.run(py, nthreads, || a.distances(&pts))?,
            None => vec![f32::INFINITY; pts.len()],
        };
        shaped(py, d, &lead, &[])
    }

    /// The distance to the surface, negative inside (see `compute_occupancy`): float32 (...); inf
    /// without triangles.
    #[pyo3(signature = (query_points, nthreads=0, nsamples=1))]
    fn compute_signed_distance<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
        nsamples: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let accel = self.surface()?;
        check_nsamples(nsamples)?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let d = match accel {
            Some(a) => self.run(py, nthreads, || a.signed_distances(&pts, nsamples))?,
            None => vec![f32::INFINITY; pts.len()],
        };
        shaped(py, d, &lead, &[])
    }

    /// 1.0 where a query point (..., 3) is inside the surface, else 0.0 (float32, as Open3D's
    /// `compute_occupancy`): the ray from the point crosses the surface an odd number of times, along
    /// each of `nsamples` fixed directions, by majority. Exact on closed meshes with one ray (crossings
    /// at edges and vertices count once); more rays vote for open meshes. 0.0 without triangles.
    #[pyo3(signature = (query_points, nthreads=0, nsamples=1))]
    fn compute_occupancy<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
        nsamples: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let accel = self.surface()?;
        check_nsamples(nsamples)?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let occ = match accel {
            Some(a) => self.run(py, nthreads, || a.occupancy(&pts, nsamples))?,
            None => vec![false; pts.len()],
        };
        shaped(py, occ.into_iter().map(|o| o as u8 as f32).collect(), &lead, &[])
    }
}
