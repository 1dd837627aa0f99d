//! Results as numpy arrays, built in one place: arrays shaped like the input's leading axes, and the
//! hit columns Open3D's dicts hold (`t_hit`, `geometry_ids`, `primitive_ids`, `primitive_uvs`,
//! `primitive_normals`), written in place by parallel chunks.

use kd::RayHit;
use kd::surface::ClosestPoint;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;

/// `primitive_ids` / `geometry_ids` of a ray that hits nothing (Open3D's `INVALID_ID`).
pub const INVALID_ID: u32 = u32::MAX;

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

/// The surface columns of hits or closest points, one row each: a distance (`t_hit`, or a point's
/// coordinates), the caller's face, barycentrics and the unit normal; a miss is `inf`, `INVALID_ID`
/// and zeros.
pub struct Columns {
    pub t: Vec<f32>,
    pub face: Vec<u32>,
    pub uv: Vec<f32>,
    pub normal: Vec<f32>,
}

/// A chunk of [`Columns`]' rows, for one parallel task.
pub struct ColumnsMut<'a> {
    t: &'a mut [f32],
    face: &'a mut [u32],
    uv: &'a mut [f32],
    normal: &'a mut [f32],
}

impl Columns {
    /// `n` misses.
    pub fn misses(n: usize) -> Self {
        Columns { t: vec![f32::INFINITY; n], face: vec![INVALID_ID; n], uv: vec![0.0; 2 * n], normal: vec![0.0; 3 * n] }
    }

    /// The hits in order.
    pub fn of_hits(hits: &[RayHit]) -> Self {
        let mut c = Columns::misses(hits.len());
        c.chunks_mut(4096).enumerate().for_each(|(k, mut rows)| {
            for (j, h) in hits[k * 4096..].iter().take(rows.len()).enumerate() {
                rows.put(j, h);
            }
        });
        c
    }

    pub fn len(&self) -> usize {
        self.face.len()
    }

    /// Every row, to fill in order on one thread.
    pub fn rows(&mut self) -> ColumnsMut<'_> {
        ColumnsMut { t: &mut self.t, face: &mut self.face, uv: &mut self.uv, normal: &mut self.normal }
    }

    /// Rows in parallel chunks of `chunk`.
    pub fn chunks_mut(&mut self, chunk: usize) -> impl IndexedParallelIterator<Item = ColumnsMut<'_>> {
        self.t
            .par_chunks_mut(chunk)
            .zip(self.face.par_chunks_mut(chunk))
            .zip(self.uv.par_chunks_mut(2 * chunk))
            .zip(self.normal.par_chunks_mut(3 * chunk))
            .map(|(((t, face), uv), normal)| ColumnsMut { t, face, uv, normal })
    }

    /// The dict of `t_key` (the distances) and the face columns, shaped like `lead`; `ids` maps a face
    /// to its (geometry id, primitive id).
    pub fn into_dict<'py>(
        mut self,
        py: Python<'py>,
        t_key: &str,
        lead: &[usize],
        ids: impl Fn(u32) -> (u32, u32),
    ) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item(t_key, shaped(py, std::mem::take(&mut self.t), lead, &[])?)?;
        self.faces_into(py, &d, lead, ids)?;
        Ok(d)
    }

    /// Sets `geometry_ids`, `primitive_ids`, `primitive_uvs` and `primitive_normals` in `d`.
    pub fn faces_into(
        self,
        py: Python<'_>,
        d: &Bound<'_, PyDict>,
        lead: &[usize],
        ids: impl Fn(u32) -> (u32, u32),
    ) -> PyResult<()> {
        let (geometry, prims): (Vec<u32>, Vec<u32>) =
            self.face.into_iter().map(|f| if f == INVALID_ID { (INVALID_ID, INVALID_ID) } else { ids(f) }).unzip();
        d.set_item("geometry_ids", shaped(py, geometry, lead, &[])?)?;
        d.set_item("primitive_ids", shaped(py, prims, lead, &[])?)?;
        d.set_item("primitive_uvs", shaped(py, self.uv, lead, &[2])?)?;
        d.set_item("primitive_normals", shaped(py, self.normal, lead, &[3])?)?;
        Ok(())
    }
}

impl ColumnsMut<'_> {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Row `k` is the hit `h`.
    #[inline]
    pub fn put(&mut self, k: usize, h: &RayHit) {
        self.t[k] = h.t;
        self.face[k] = h.face;
        self.uv[2 * k..2 * k + 2].copy_from_slice(&[h.u, h.v]);
        self.normal[3 * k..3 * k + 3].copy_from_slice(&h.normal.to_array());
    }

    /// Row `k` is the closest point `c` (its distance in `t`; the point is the caller's).
    #[inline]
    pub fn put_point(&mut self, k: usize, c: &ClosestPoint) {
        self.t[k] = c.distance;
        self.face[k] = c.face;
        self.uv[2 * k..2 * k + 2].copy_from_slice(&[c.u, c.v]);
        self.normal[3 * k..3 * k + 3].copy_from_slice(&c.normal.to_array());
    }
}
