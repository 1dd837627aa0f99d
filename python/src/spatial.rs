//! The float64 point tree behind `kdsample.spatial` (scipy's `cKDTree` and `KDTree`): `_PointIndex`
//! takes arrays already checked and shaped by `kdsample/spatial.py` (C-contiguous float64 rows), runs
//! every query without the GIL on `workers` threads and returns numpy arrays and lists. scipy's
//! conventions (shapes, k lists, output types) live in the Python layer; the work lives here.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use kd::points::{Metric, PointIndex, Scratch};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyList;
use rayon::prelude::*;

/// k-nearest answers: distances (q, k) and indices (q, k).
type Answers<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>);
/// Pairs with their distances: i, j and the distance, one array each.
type Triples<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>);

/// Queries per parallel task.
const CHUNK: usize = 256;

/// A pool of `n` threads, made once per size and kept (scipy's `workers` is given per call).
fn pool(n: usize) -> PyResult<Arc<rayon::ThreadPool>> {
    static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();
    let mut pools = POOLS.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = pools.get(&n) {
        return Ok(p.clone());
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("workers: {e}")))?,
    );
    pools.insert(n, p.clone());
    Ok(p)
}

/// Runs `f` without the GIL on `workers` threads (at least one).
fn run<R: Send>(py: Python<'_>, workers: usize, f: impl FnOnce() -> R + Send) -> PyResult<R> {
    let p = pool(workers.max(1))?;
    Ok(py.detach(|| p.install(f)))
}

fn metric(p: f64) -> PyResult<Metric> {
    Metric::from_p(p).ok_or_else(|| PyValueError::new_err(format!("p: must be in [1, inf], got {p}")))
}

/// Rows of `x`, checked to have the tree's number of coordinates.
fn rows<'a>(x: &'a PyReadonlyArray2<'_, f64>, dim: usize) -> PyResult<&'a [f64]> {
    if x.shape()[1] != dim {
        return Err(PyValueError::new_err(format!(
            "x must consist of vectors of length {dim} but has shape {:?}",
            x.shape()
        )));
    }
    x.as_slice().map_err(|_| PyValueError::new_err("x: expected a C-contiguous float64 array"))
}

/// The float64 points of a `KdTree(points)` and their tree for point queries (`query`,
/// `query_ball_point`), built at the first such query: exact in float64 as the input was given (the
/// SAH tree of the same object keeps float32 points, for rays and statistics).
pub struct ExactPoints {
    data: Vec<f64>,
    tree: OnceLock<PointIndex>,
}

impl ExactPoints {
    pub fn new(data: Vec<f64>) -> Self {
        ExactPoints { data, tree: OnceLock::new() }
    }

    /// The tree (built on the calling thread's pool the first time).
    fn tree(&self) -> &PointIndex {
        self.tree.get_or_init(|| PointIndex::build(&self.data, 3, 16).expect("points checked finite"))
    }

    /// The `k` nearest of each query (row-major, 3 coordinates each): distances and indices, row by
    /// row, `inf` and `n` past the last point.
    pub fn query(&self, qs: &[f64], k: usize) -> (Vec<f64>, Vec<i64>) {
        let tree = self.tree();
        let nq = qs.len() / 3;
        let mut d = vec![f64::INFINITY; nq * k];
        let mut ids = vec![tree.len() as i64; nq * k];
        answer_in_tree_order(tree, qs, k, &mut d, &mut ids, |tree, q, s, out| {
            tree.nearest_with(q, k, Metric::Euclidean, f64::INFINITY, 0.0, s, out)
        });
        (d, ids)
    }

    /// The points within `r` of each query, by increasing index.
    pub fn within(&self, qs: &[f64], r: f64) -> Vec<Vec<u32>> {
        let tree = self.tree();
        qs.par_chunks(3)
            .with_min_len(CHUNK)
            .map_init(Vec::new, |buf, q| {
                tree.within_with(q, r, Metric::Euclidean, 0.0, buf);
                buf.iter().map(|f| f.0).collect()
            })
            .collect()
    }
}

/// Fills row `i` of `d` and `ids` (`k` columns; already `inf` and `n`) with `nearest(q_i)`'s answers,
/// the queries taken in the tree's order ([`PointIndex::locate`]) when there are many: neighbouring
/// queries then walk the same nodes one after the other. The answers do not depend on the order.
fn answer_in_tree_order(
    tree: &PointIndex,
    qs: &[f64],
    k: usize,
    d: &mut [f64],
    ids: &mut [i64],
    nearest: impl Fn(&PointIndex, &[f64], &mut Scratch, &mut Vec<(f64, u32)>) + Sync,
) {
    let dim = tree.dim();
    let nq = qs.len() / dim;
    let q_of = |i: usize| &qs[i * dim..(i + 1) * dim];
    let fill = |rows: &mut [f64], cols: &mut [i64], out: &[(f64, u32)]| {
        for (c, &(dist, i)) in out.iter().enumerate() {
            rows[c] = dist;
            cols[c] = i as i64;
        }
    };
    if nq < 4 * CHUNK {
        d.par_chunks_mut(k * CHUNK).zip(ids.par_chunks_mut(k * CHUNK)).enumerate().for_each(|(c, (d, ids))| {
            let (mut s, mut out) = (Scratch::default(), Vec::with_capacity(k));
            for r in 0..d.len() / k {
                nearest(tree, q_of(c * CHUNK + r), &mut s, &mut out);
                fill(&mut d[r * k..(r + 1) * k], &mut ids[r * k..(r + 1) * k], &out);
            }
        });
        return;
    }
    let keys: Vec<u32> = (0..nq).into_par_iter().with_min_len(CHUNK).map(|i| tree.locate(q_of(i))).collect();
    let mut order: Vec<u32> = (0..nq as u32).collect();
    order.par_sort_unstable_by_key(|&i| (keys[i as usize], i));
    // Answers in tree order, then each row copied from its place in that order.
    let (mut td, mut ti) = (vec![f64::INFINITY; nq * k], vec![tree.len() as i64; nq * k]);
    td.par_chunks_mut(k * CHUNK).zip(ti.par_chunks_mut(k * CHUNK)).zip(order.par_chunks(CHUNK)).for_each(
        |((d, ids), rows)| {
            let (mut s, mut out) = (Scratch::default(), Vec::with_capacity(k));
            for (r, &row) in rows.iter().enumerate() {
                nearest(tree, q_of(row as usize), &mut s, &mut out);
                fill(&mut d[r * k..(r + 1) * k], &mut ids[r * k..(r + 1) * k], &out);
            }
        },
    );
    let mut place = vec![0u32; nq];
    for (at, &row) in order.iter().enumerate() {
        place[row as usize] = at as u32;
    }
    d.par_chunks_mut(k).zip(ids.par_chunks_mut(k)).zip(place.par_iter()).for_each(|((d, ids), &at)| {
        let at = at as usize;
        d.copy_from_slice(&td[at * k..(at + 1) * k]);
        ids.copy_from_slice(&ti[at * k..(at + 1) * k]);
    });
}

/// A float64 k-d tree of any dimension (`kdsample::points::PointIndex`).
#[pyclass(module = "kdsample.kdsample", name = "_PointIndex", frozen)]
pub struct PyPointIndex {
    tree: PointIndex,
}

#[pymethods]
impl PyPointIndex {
    /// The tree over `data` (n, m); `boxsize` (m,) makes it periodic (0: that coordinate is not).
    #[new]
    #[pyo3(signature = (data, leafsize, boxsize=None))]
    fn new(
        py: Python<'_>,
        data: PyReadonlyArray2<'_, f64>,
        leafsize: usize,
        boxsize: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Self> {
        let dim = data.shape()[1];
        let flat = data.as_slice().map_err(|_| PyValueError::new_err("data: expected a C-contiguous float64 array"))?;
        let boxsize: Option<Vec<f64>> = boxsize.map(|b| b.as_array().to_vec());
        let tree = py
            .detach(|| match &boxsize {
                Some(b) => PointIndex::build_periodic(flat, dim, leafsize, b),
                None => PointIndex::build(flat, dim, leafsize),
            })
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyPointIndex { tree })
    }

    /// The lows and highs of every coordinate (zeros for no points): scipy's `mins` and `maxes`.
    fn bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (lo, hi) = self.tree.bounds();
        let zeros = vec![0.0; self.tree.dim()];
        let (lo, hi) = if lo.is_empty() { (zeros.clone(), zeros) } else { (lo.to_vec(), hi.to_vec()) };
        (PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi))
    }

    /// Number of nodes (scipy's `size`).
    #[getter]
    fn size(&self) -> usize {
        self.tree.node_count()
    }

    /// The node table: split axis (-1 for a leaf), split value, leaf-order start and end, right child
    /// (-1 for a leaf); and the point indices in leaf order.
    #[allow(clippy::type_complexity)]
    fn nodes<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<i64>>,
        Bound<'py, PyArray1<i64>>,
    ) {
        let (mut axis, mut split, mut a, mut b, mut right) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (ax, s, lo, hi, r) in self.tree.node_table() {
            axis.push(ax.map_or(-1, |x| x as i64));
            split.push(s);
            a.push(lo as i64);
            b.push(hi as i64);
            right.push(if ax.is_some() { r as i64 } else { -1 });
        }
        let perm: Vec<i64> = self.tree.leaf_order().0.iter().map(|&i| i as i64).collect();
        (
            PyArray1::from_vec(py, axis),
            PyArray1::from_vec(py, split),
            PyArray1::from_vec(py, a),
            PyArray1::from_vec(py, b),
            PyArray1::from_vec(py, right),
            PyArray1::from_vec(py, perm),
        )
    }

    /// The `k` nearest of each row of `x` within `upper`: distances (q, k) and indices (q, k), missing
    /// neighbours as infinity and `n`.
    #[allow(clippy::too_many_arguments)]
    fn query<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        k: usize,
        eps: f64,
        p: f64,
        upper: f64,
        workers: usize,
    ) -> PyResult<Answers<'py>> {
        let (m, dim, n) = (metric(p)?, self.tree.dim(), self.tree.len() as i64);
        let qs = rows(&x, dim)?;
        let nq = x.shape()[0];
        let mut d = vec![f64::INFINITY; nq * k];
        let mut ids = vec![n; nq * k];
        if k > 0 && dim > 0 {
            run(py, workers, || {
                answer_in_tree_order(&self.tree, qs, k, &mut d, &mut ids, |tree, q, s, out| {
                    tree.nearest_with(q, k, m, upper, eps, s, out)
                })
            })?;
        }
        Ok((PyArray1::from_vec(py, d).reshape([nq, k])?, PyArray1::from_vec(py, ids).reshape([nq, k])?))
    }

    /// The points within `r[i]` of each row `i` of `x`: a list of lists of indices (increasing), or
    /// their counts as an int64 array when `return_length`.
    #[allow(clippy::too_many_arguments)]
    fn ball_point<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        r: PyReadonlyArray1<'py, f64>,
        p: f64,
        eps: f64,
        workers: usize,
        return_length: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (m, dim) = (metric(p)?, self.tree.dim());
        let qs = rows(&x, dim)?;
        let r = r.as_slice()?;
        let nq = x.shape()[0];
        let qs_of = |i: usize| &qs[i * dim..(i + 1) * dim];
        if return_length {
            let counts: Vec<i64> = run(py, workers, || {
                (0..nq)
                    .into_par_iter()
                    .with_min_len(CHUNK)
                    .map(|i| self.tree.count_within(qs_of(i), r[i], m, eps) as i64)
                    .collect()
            })?;
            return Ok(PyArray1::from_vec(py, counts).into_any());
        }
        let lists: Vec<Vec<u32>> = run(py, workers, || {
            (0..nq)
                .into_par_iter()
                .with_min_len(CHUNK)
                .map_init(Vec::new, |buf, i| {
                    self.tree.within_with(qs_of(i), r[i], m, eps, buf);
                    buf.iter().map(|f| f.0).collect()
                })
                .collect()
        })?;
        Ok(PyList::new(py, lists)?.into_any())
    }

    /// For each point of this tree, the points of `other` within `r`: a list of lists.
    fn ball_tree<'py>(
        &self,
        py: Python<'py>,
        other: &PyPointIndex,
        r: f64,
        p: f64,
        eps: f64,
        workers: usize,
    ) -> PyResult<Bound<'py, PyList>> {
        let m = metric(p)?;
        let lists = run(py, workers, || self.tree.ball_tree(&other.tree, r, m, eps))?;
        PyList::new(py, lists)
    }

    /// Pairs `i < j` within `r`, in the tree's leaf order, as an int64 array (pairs, 2).
    fn pairs<'py>(
        &self,
        py: Python<'py>,
        r: f64,
        p: f64,
        eps: f64,
        workers: usize,
    ) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let m = metric(p)?;
        let pairs = run(py, workers, || self.tree.pairs(r, m, eps))?;
        let flat: Vec<i64> = pairs.iter().flat_map(|&(i, j)| [i as i64, j as i64]).collect();
        PyArray1::from_vec(py, flat).reshape([pairs.len(), 2])
    }

    /// Weighted pair counts with `other` in the bands of the increasing `radii` (not cumulative).
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (other, radii, p, w_self, w_other, workers))]
    fn count_bands<'py>(
        &self,
        py: Python<'py>,
        other: &PyPointIndex,
        radii: PyReadonlyArray1<'py, f64>,
        p: f64,
        w_self: Option<PyReadonlyArray1<'py, f64>>,
        w_other: Option<PyReadonlyArray1<'py, f64>>,
        workers: usize,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let m = metric(p)?;
        let radii = radii.as_slice()?;
        let ws = w_self.as_ref().map(|w| w.as_slice()).transpose()?;
        let wo = w_other.as_ref().map(|w| w.as_slice()).transpose()?;
        if ws.is_some_and(|w| w.len() != self.tree.len()) || wo.is_some_and(|w| w.len() != other.tree.len()) {
            return Err(PyValueError::new_err("weights: one weight per point of each tree"));
        }
        let bands = run(py, workers, || self.tree.count_bands(&other.tree, radii, m, ws, wo))?;
        Ok(PyArray1::from_vec(py, bands))
    }

    /// Every (i, j, distance) with `other` within `max_distance`, sorted by (i, j): three arrays.
    fn distances<'py>(
        &self,
        py: Python<'py>,
        other: &PyPointIndex,
        max_distance: f64,
        p: f64,
        workers: usize,
    ) -> PyResult<Triples<'py>> {
        let m = metric(p)?;
        let t = run(py, workers, || self.tree.distances_within(&other.tree, max_distance, m))?;
        let i: Vec<i64> = t.iter().map(|t| t.0 as i64).collect();
        let j: Vec<i64> = t.iter().map(|t| t.1 as i64).collect();
        let v: Vec<f64> = t.iter().map(|t| t.2).collect();
        Ok((PyArray1::from_vec(py, i), PyArray1::from_vec(py, j), PyArray1::from_vec(py, v)))
    }
}
