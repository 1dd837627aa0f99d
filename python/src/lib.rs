//! Python bindings of kdsample: `kdsample.load(path)` and `kdsample.KdTree(vertices, faces)` with
//! `cast_rays` / `test_occlusion` shaped after Open3D's `RaycastingScene` (numpy in, numpy out).
//!
//! Arrays are read in place when they are C-contiguous float32 (vertices may also be float64, faces any
//! integer type); the casts release the GIL and run on the tree's threads.

mod arrays;
mod camera;
mod spatial;

use std::path::Path;

use arrays::{RayArgs, RayView, describe, read_query_points, read_query_points_f64, read_radius, read_starts, shaped};
use glam::Vec3;
use kd::kdtree::packet::LANES as PACKET;
use kd::kdtree::{BuildParams, BuilderKind, MaxDepth, Preset};
use kd::neighbours::PointTree;
use kd::sample::{SampleInfo, SampleSpec};
use kd::scene::{SceneError, builtin, load_mesh};
use kd::spheres::SphereTree;
use kd::{Accel, Geometries, Ray, RayHit, Scene, StartLeaf, TreeStats};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{
    PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use rayon::prelude::*;

/// Rays per parallel task.
const CHUNK: usize = 1024;
/// `primitive_ids` / `geometry_ids` of a ray that hits nothing (Open3D's `INVALID_ID`).
const INVALID_ID: u32 = u32::MAX;

/// A core error as the Python exception a caller expects.
fn scene_err(e: SceneError) -> PyErr {
    match &e {
        SceneError::Io { err, .. } if err.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        SceneError::Io { .. } => PyOSError::new_err(e.to_string()),
        SceneError::Folder { .. } => PyIsADirectoryError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

fn core_err(e: kd::Error) -> PyErr {
    match e {
        kd::Error::Scene(s) => scene_err(s),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// `load(path) -> (vertices float32 (V, 3), faces uint32 (F, 3))`: any mesh or point cloud kdsample
/// reads (OBJ, PLY, STL, OFF, glTF, pbrt, XYZ; .gz), or `builtin:NAME[:SIZE]`. Polygons come
/// fan-triangulated; zero-area faces are kept, so `primitive_ids` of a tree over these arrays index
/// them. A point cloud has faces of shape (0, 3).
#[pyfunction]
fn load<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyTuple>> {
    let mesh = py
        .detach(|| match path.strip_prefix("builtin:") {
            Some(rest) => {
                let (name, size) = rest.split_once(':').map_or((rest, None), |(n, s)| (n, Some(s)));
                builtin::generate(name, size)
            }
            None => load_mesh(Path::new(path)),
        })
        .map_err(scene_err)?;
    let v: Vec<[f32; 3]> = mesh.positions.iter().map(|p| p.to_array()).collect();
    let vertices = numpy::PyArray1::from_vec(py, v.into_flattened()).reshape([mesh.positions.len(), 3])?;
    let faces = numpy::PyArray1::from_vec(py, mesh.triangles.into_flattened());
    let nf = faces.len() / 3;
    let faces = faces.reshape([nf, 3])?;
    PyTuple::new(py, [vertices.into_any(), faces.into_any()])
}

/// Reads an (N, 3) float32 or float64 array as points; the error names `what`.
fn read_points(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[f32; 3]>> {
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
enum Faces {
    Triangles(Vec<[u32; 3]>),
    Polygons(Vec<Vec<u32>>),
}

impl Faces {
    fn scene(&self, positions: &[[f32; 3]]) -> kd::Result<Scene> {
        match self {
            Faces::Triangles(f) => Scene::from_indexed(positions, f),
            Faces::Polygons(f) => Scene::from_indexed(positions, f),
        }
    }
}

/// Reads an (F, K) integer array (K >= 3) as faces; negative indices are refused.
fn read_faces(a: &Bound<'_, PyAny>) -> PyResult<Faces> {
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

/// An exact SAH k-d tree over a mesh's triangles (or a point cloud's points).
///
/// `KdTree(vertices, faces=None, *, radius=None, preset=None, sample=None, refine=False, seed=0,
/// threads=None, isect_cost=None, trav_cost=None, empty_bonus=None, leaf_size=None, max_depth=None,
/// bad_refines=None)`. Without faces, a tree over the points: with `radius` (a float, or one per
/// point) rays hit each point as a sphere of that radius.
#[pyclass(module = "kdsample", frozen)]
struct KdTree {
    accel: Option<Accel>,
    stats: TreeStats,
    sample: Option<SampleInfo>,
    pool: rayon::ThreadPool,
    /// For a tree of several meshes ([`KdTree::from_meshes`]): where each mesh's faces start.
    geometries: Option<Geometries>,
    /// For a tree over points with a radius: the spheres rays hit (and its point tree).
    spheres: Option<SphereTree>,
    /// For a tree over points: the points in float64 as given, for exact point queries.
    exact: Option<spatial::ExactPoints>,
}

/// What a tree's rays hit: its triangles, or its points as spheres.
#[derive(Clone, Copy)]
enum Target<'a> {
    Surface(&'a Accel),
    Spheres(&'a SphereTree),
}

/// One mesh of `KdTree.from_meshes`: positions and faces, and borrowed.
type MeshArrays = (Vec<[f32; 3]>, Vec<Vec<u32>>);
type MeshRef<'a> = (&'a [[f32; 3]], &'a [Vec<u32>]);

/// The build parameters, sampling and thread pool of `KdTree(...)` and `KdTree.from_meshes(...)`.
struct BuildOptions {
    params: BuildParams,
    spec: Option<SampleSpec>,
    pool: rayon::ThreadPool,
}

impl BuildOptions {
    /// `builder=`: another builder than the preset's (`guided`, `exact`, `pruned`, `binned`, `sorted`, ... as
    /// `kdsample build --builder` takes them).
    fn set_builder(&mut self, builder: Option<&str>) -> PyResult<()> {
        if let Some(b) = builder {
            self.params.builder = BuilderKind::parse(b).map_err(|e| PyValueError::new_err(format!("builder: {e}")))?;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn new(
        preset: &str,
        sample: Option<f64>,
        refine: bool,
        seed: u64,
        threads: Option<usize>,
        [isect_cost, trav_cost, empty_bonus]: [Option<f32>; 3],
        leaf_size: Option<u32>,
        max_depth: Option<u32>,
        bad_refines: Option<u32>,
    ) -> PyResult<Self> {
        let preset = Preset::from_name(preset).ok_or_else(|| {
            let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            PyValueError::new_err(format!("preset: {preset:?} is not one of {}", names.join(", ")))
        })?;
        let mut params = BuildParams::preset(preset);
        if let Some(c) = isect_cost {
            params.isect_cost = c;
        }
        if let Some(c) = trav_cost {
            params.trav_cost = c;
        }
        if let Some(b) = empty_bonus {
            params.empty_bonus = b;
        }
        if let Some(l) = leaf_size {
            params.leaf_size = l;
        }
        if let Some(d) = max_depth {
            params.max_depth = MaxDepth::Fixed(d);
        }
        if let Some(r) = bad_refines {
            params.max_bad_refines = r;
        }
        params.validate().map_err(PyValueError::new_err)?;
        let spec = match sample {
            Some(p) => {
                let s = SampleSpec::new(p, seed);
                let s = if refine { s.refined() } else { s };
                s.validate().map_err(core_err)?;
                Some(s)
            }
            None if refine => return Err(PyValueError::new_err("refine=True needs sample=P (a percent)")),
            None => None,
        };
        Ok(BuildOptions { params, spec, pool: tree_pool(threads)? })
    }

    /// A triangle tree over the scene `scene()` makes, built without the GIL on the pool.
    fn surface(self, py: Python<'_>, scene: impl FnOnce() -> kd::Result<Scene> + Send) -> PyResult<KdTree> {
        let BuildOptions { params, spec, pool } = self;
        let accel = py.detach(|| pool.install(|| Accel::build_with(&scene()?, &params, spec.as_ref())));
        let accel = accel.map_err(core_err)?;
        let (stats, sample) = (accel.stats().clone(), accel.sample_info().cloned());
        Ok(KdTree { accel: Some(accel), stats, sample, pool, geometries: None, spheres: None, exact: None })
    }
}

/// A tree's thread pool: `threads` threads, or all cores for None.
fn tree_pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    if threads == Some(0) {
        return Err(PyValueError::new_err("threads: must be >= 1 (or None for all cores)"));
    }
    thread_pool(threads.unwrap_or(0), "threads")
}

/// A pool of `n` threads (0: all cores); `what` names the argument in errors.
fn thread_pool(n: usize, what: &str) -> PyResult<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| PyRuntimeError::new_err(format!("{what}: {e}")))
}

/// `e` with its message prefixed by `prefix` (same exception type).
fn prefixed(py: Python<'_>, e: PyErr, prefix: &str) -> PyErr {
    let msg = format!("{prefix}{}", e.value(py));
    if e.is_instance_of::<PyTypeError>(py) { PyTypeError::new_err(msg) } else { PyValueError::new_err(msg) }
}

#[pymethods]
impl KdTree {
    #[new]
    #[pyo3(signature = (vertices, faces=None, *, radius=None, preset=None, sample=None, refine=false, seed=0,
        threads=None, isect_cost=None, trav_cost=None, empty_bonus=None, leaf_size=None, max_depth=None,
        bad_refines=None, builder=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        vertices: &Bound<'_, PyAny>,
        faces: Option<&Bound<'_, PyAny>>,
        radius: Option<&Bound<'_, PyAny>>,
        preset: Option<&str>,
        sample: Option<f64>,
        refine: bool,
        seed: u64,
        threads: Option<usize>,
        isect_cost: Option<f32>,
        trav_cost: Option<f32>,
        empty_bonus: Option<f32>,
        leaf_size: Option<u32>,
        max_depth: Option<u32>,
        bad_refines: Option<u32>,
        builder: Option<&str>,
    ) -> PyResult<Self> {
        let has_faces = faces.is_some_and(|f| !f.is_none());
        let radius = radius.filter(|r| !r.is_none());
        if has_faces && radius.is_some() {
            return Err(PyValueError::new_err(
                "radius: only for a point cloud (faces=None); a mesh's rays hit its faces",
            ));
        }
        // Without a preset: `fast`; for points, `fast` without its empty-space bonus, which builds a
        // tree for point queries (1M uniform points: leaves of ~11 points at depth 18, where the bonus
        // spends pbrt's depth limit on empty cells and leaves ~900 points per leaf). Spheres are for
        // rays, which gain from the bonus: `fast` as it is.
        let empty_bonus = match (preset, has_faces || radius.is_some()) {
            (None, false) => empty_bonus.or(Some(0.0)),
            _ => empty_bonus,
        };
        let mut opts = BuildOptions::new(
            preset.unwrap_or("fast"),
            sample,
            refine,
            seed,
            threads,
            [isect_cost, trav_cost, empty_bonus],
            leaf_size,
            max_depth,
            bad_refines,
        )?;
        opts.set_builder(builder)?;
        let positions = read_points(vertices, "vertices")?;
        match faces {
            Some(f) if !f.is_none() => {
                let faces = read_faces(f)?;
                opts.surface(py, move || faces.scene(&positions))
            }
            _ => {
                let BuildOptions { params, spec, pool } = opts;
                let pts: Vec<Vec3> = positions.iter().map(|p| Vec3::from_array(*p)).collect();
                if let Some(i) = pts.iter().position(|p| !p.is_finite()) {
                    return Err(PyValueError::new_err(format!("vertices: point {i} has a non-finite coordinate")));
                }
                // The points as given (float64 kept, float32 widened exactly), for exact point queries;
                // finite, as the float32 copy checked above is (a non-finite float64 stays one in float32).
                let exact: Vec<f64> = match vertices.extract::<PyReadonlyArray2<f64>>() {
                    Ok(a) => a.as_array().iter().copied().collect(),
                    Err(_) => positions.iter().flat_map(|p| p.map(f64::from)).collect(),
                };
                if let Some(r) = radius {
                    let radii = read_radius(r, pts.len())?;
                    let built = py.detach(|| pool.install(|| SphereTree::build(&pts, &radii, &params, spec.as_ref())));
                    let tree = built.map_err(core_err)?;
                    let (stats, sample) = (tree.points().stats().clone(), tree.points().sample_info().cloned());
                    return Ok(KdTree {
                        accel: None,
                        stats,
                        sample,
                        pool,
                        geometries: None,
                        spheres: Some(tree),
                        exact: Some(spatial::ExactPoints::new(exact)),
                    });
                }
                // The SAH tree over the points (sampled as asked) gives the statistics: nodes, depth, SAH
                // cost, the sample's figures. Point queries use the float64 tree of `exact`.
                let built = py.detach(|| pool.install(|| PointTree::build(&pts, &params, spec.as_ref())));
                let tree = built.map_err(core_err)?;
                let (stats, sample) = (tree.stats().clone(), tree.sample_info().cloned());
                let exact = Some(spatial::ExactPoints::new(exact));
                Ok(KdTree { accel: None, stats, sample, pool, geometries: None, spheres: None, exact })
            }
        }
    }

    /// `KdTree.from_meshes([(vertices, faces), ...], **options)`: one tree over several meshes (the
    /// options of `KdTree`). Hits report the mesh as `geometry_ids` (its index in the list, as
    /// Open3D's `add_triangles` numbers them) and the face within it as `primitive_ids`.
    #[staticmethod]
    #[pyo3(signature = (meshes, *, preset="fast", sample=None, refine=false, seed=0, threads=None,
        isect_cost=None, trav_cost=None, empty_bonus=None, leaf_size=None, max_depth=None, bad_refines=None,
        builder=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_meshes(
        py: Python<'_>,
        meshes: &Bound<'_, PyAny>,
        preset: &str,
        sample: Option<f64>,
        refine: bool,
        seed: u64,
        threads: Option<usize>,
        isect_cost: Option<f32>,
        trav_cost: Option<f32>,
        empty_bonus: Option<f32>,
        leaf_size: Option<u32>,
        max_depth: Option<u32>,
        bad_refines: Option<u32>,
        builder: Option<&str>,
    ) -> PyResult<Self> {
        let mut opts = BuildOptions::new(
            preset,
            sample,
            refine,
            seed,
            threads,
            [isect_cost, trav_cost, empty_bonus],
            leaf_size,
            max_depth,
            bad_refines,
        )?;
        opts.set_builder(builder)?;
        let bad = || PyTypeError::new_err("meshes: expected a list of (vertices, faces) pairs");
        let mut parts: Vec<MeshArrays> = Vec::new();
        for (g, item) in meshes.try_iter().map_err(|_| bad())?.enumerate() {
            let item = item?;
            let (v, f): (Bound<'_, PyAny>, Bound<'_, PyAny>) = item.extract().map_err(|_| bad())?;
            let positions = read_points(&v, &format!("meshes[{g}] vertices"))?;
            let faces = match read_faces(&f).map_err(|e| prefixed(py, e, &format!("meshes[{g}] ")))? {
                Faces::Triangles(t) => t.into_iter().map(|t| t.to_vec()).collect(),
                Faces::Polygons(p) => p,
            };
            parts.push((positions, faces));
        }
        if parts.is_empty() {
            return Err(PyValueError::new_err("meshes: the list is empty"));
        }
        let geometries = std::sync::Mutex::new(None);
        let tree = opts.surface(py, || {
            let refs: Vec<MeshRef<'_>> = parts.iter().map(|(v, f)| (&v[..], &f[..])).collect();
            let (scene, g) = Scene::from_meshes(&refs)?;
            *geometries.lock().expect("not poisoned") = Some(g);
            Ok(scene)
        })?;
        Ok(KdTree { geometries: geometries.into_inner().expect("not poisoned"), ..tree })
    }

    /// The tree's statistics under the names of `kdsample build --json` (plus the sampled pipeline's
    /// fields for a sampled build).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mut v = serde_json::to_value(&self.stats).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        if let (Some(s), Some(obj)) = (&self.sample, v.as_object_mut())
            && let Ok(serde_json::Value::Object(extra)) = serde_json::to_value(s)
        {
            obj.extend(extra);
        }
        let text = v.to_string();
        py.import("json")?.call_method1("loads", (text,))
    }

    /// Closest hits of `rays` (..., 6): origin, direction; float32 is read in place, float64 and
    /// lists are converted) within [tnear, tfar] (floats, or one value per ray; default 0 and inf).
    /// Returns a dict like Open3D's `cast_rays`, shaped like the rays' leading axes: `t_hit` (inf
    /// where missed), `geometry_ids` and `primitive_ids` (uint32, 2^32 - 1 where missed; primitive ids
    /// index the faces given), `primitive_uvs` (..., 2) and `primitive_normals` (..., 3, unit, zero where
    /// missed), and `start_leaves` (uint32: the tree leaf holding each hit's point, 2^32 - 1 where missed
    /// or when `start_leaves` was given). Pass them as `start_leaves` with rays that leave those hits
    /// (shadow rays to `test_occlusion`, bounce rays here): each then starts in that leaf instead of at
    /// the root. Starts never change an answer, only the speed.
    #[pyo3(signature = (rays, tnear=None, tfar=None, start_leaves=None))]
    fn cast_rays<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        start_leaves: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let rays = args.view();
        let n = rays.len();
        let starts = read_starts(start_leaves, n)?;
        let mut t_hit = vec![f32::INFINITY; n];
        let mut ids = vec![INVALID_ID; n];
        let mut uvs = vec![0f32; 2 * n];
        let mut normals = vec![0f32; 3 * n];
        let mut leaves = vec![INVALID_ID; n];
        py.detach(|| {
            self.pool.install(|| {
                t_hit
                    .par_chunks_mut(CHUNK)
                    .zip(ids.par_chunks_mut(CHUNK))
                    .zip(uvs.par_chunks_mut(2 * CHUNK))
                    .zip(normals.par_chunks_mut(3 * CHUNK))
                    .zip(leaves.par_chunks_mut(CHUNK))
                    .enumerate()
                    .for_each(|(c, ((((t, id), uv), nr), lf))| {
                        let len = t.len();
                        let mut put = |k: usize, (hit, leaf): (Option<RayHit>, StartLeaf)| {
                            if let Some(h) = hit {
                                t[k] = h.t;
                                id[k] = h.face;
                                uv[2 * k..2 * k + 2].copy_from_slice(&[h.u, h.v]);
                                nr[3 * k..3 * k + 3].copy_from_slice(&h.normal.to_array());
                                lf[k] = leaf.0;
                            }
                        };
                        let accel = match target {
                            Target::Surface(a) => a,
                            Target::Spheres(s) => {
                                let hit = |k: usize| s.closest_hit(&rays.ray(c * CHUNK + k));
                                return (0..len).for_each(|k| put(k, (hit(k), StartLeaf::NONE)));
                            }
                        };
                        match &starts {
                            Some(s) => (0..len).for_each(|k| {
                                let i = c * CHUNK + k;
                                put(k, (accel.closest_hit_from(&rays.ray(i), StartLeaf(s[i])), StartLeaf::NONE))
                            }),
                            // From the root: packets of 8 neighbouring rays (the same answers, faster on coherent rays).
                            None if accel.packets() => (0..len).step_by(PACKET).for_each(|k| {
                                let m = PACKET.min(len - k);
                                let hits = accel.closest_hits_leaf_packet(&packet(&rays, c * CHUNK + k, m)[..m]);
                                hits.into_iter().take(m).enumerate().for_each(|(j, h)| put(k + j, h));
                            }),
                            None => (0..len).for_each(|k| put(k, accel.closest_hit_leaf(&rays.ray(c * CHUNK + k)))),
                        }
                    })
            })
        });
        let (geometry, ids): (Vec<u32>, Vec<u32>) = ids.into_iter().map(|i| self.ids(i)).unzip();
        let lead = args.lead();
        let d = PyDict::new(py);
        d.set_item("t_hit", shaped(py, t_hit, lead, &[])?)?;
        d.set_item("geometry_ids", shaped(py, geometry, lead, &[])?)?;
        d.set_item("primitive_ids", shaped(py, ids, lead, &[])?)?;
        d.set_item("primitive_uvs", shaped(py, uvs, lead, &[2])?)?;
        d.set_item("primitive_normals", shaped(py, normals, lead, &[3])?)?;
        d.set_item("start_leaves", shaped(py, leaves, lead, &[])?)?;
        Ok(d)
    }

    /// Whether each of `rays` (..., 6) is blocked within [tnear, tfar]: a bool array shaped like the
    /// rays' leading axes. `start_leaves` (from `cast_rays`) starts each ray in the leaf of the hit it
    /// leaves.
    #[pyo3(signature = (rays, tnear=None, tfar=None, start_leaves=None))]
    fn test_occlusion<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        start_leaves: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let rays = args.view();
        let starts = read_starts(start_leaves, rays.len())?;
        let accel = match target {
            Target::Surface(a) => a,
            Target::Spheres(s) => {
                let blocked = self.run(py, 0, || s.occluded(&rays.rays()))?;
                return shaped(py, blocked, args.lead(), &[]);
            }
        };
        let mut out = vec![false; rays.len()];
        py.detach(|| {
            self.pool.install(|| {
                out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, o)| match &starts {
                    Some(s) => o.iter_mut().enumerate().for_each(|(k, x)| {
                        let i = c * CHUNK + k;
                        *x = accel.any_hit_from(&rays.ray(i), StartLeaf(s[i]));
                    }),
                    None if accel.packets() => o.chunks_mut(PACKET).enumerate().for_each(|(p, x)| {
                        let (k, m) = (p * PACKET, x.len());
                        let hits = accel.occluded_packet(&packet(&rays, c * CHUNK + k, m)[..m]);
                        x.iter_mut().enumerate().for_each(|(j, x)| *x = hits >> j & 1 != 0);
                    }),
                    None => o.iter_mut().enumerate().for_each(|(k, x)| *x = accel.any_hit(&rays.ray(c * CHUNK + k))),
                })
            })
        });
        shaped(py, out, args.lead(), &[])
    }

    /// How many times each of `rays` (..., 6) crosses the surface within [tnear, tfar]: int32, shaped
    /// like the rays' leading axes (Open3D's `count_intersections`). Each triangle counts once; a ray
    /// through an edge or vertex that triangles share counts the crossing there once (the triangles
    /// that hold the ray moved infinitesimally off it count), so counts on closed meshes are exact.
    #[pyo3(signature = (rays, tnear=None, tfar=None, nthreads=0))]
    fn count_intersections<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let view = args.view();
        let counts = self.run(py, nthreads, || match target {
            Target::Surface(a) => a.count_intersections(&view.rays()),
            Target::Spheres(s) => s.count_intersections(&view.rays()),
        })?;
        shaped(py, counts.into_iter().map(|c| c as i32).collect(), args.lead(), &[])
    }

    /// Every hit of each ray within [tnear, tfar], sorted by `t` per ray (Open3D's
    /// `list_intersections`): a dict of `ray_splits` (uint32, rays + 1: ray i's hits are
    /// `ray_splits[i]:ray_splits[i + 1]`), `ray_ids`, `t_hit`, `geometry_ids`, `primitive_ids`,
    /// `primitive_uvs` (hits, 2), `primitive_normals` (hits, 3). Rays of shape (..., 6) are numbered
    /// in C order. Crossings count as in `count_intersections`.
    #[pyo3(signature = (rays, tnear=None, tfar=None, nthreads=0))]
    fn list_intersections<'py>(
        &self,
        py: Python<'py>,
        rays: &Bound<'py, PyAny>,
        tnear: Option<&Bound<'py, PyAny>>,
        tfar: Option<&Bound<'py, PyAny>>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let target = self.target()?;
        let args = RayArgs::read(rays, tnear, tfar)?;
        let view = args.view();
        let list = self.run(py, nthreads, || match target {
            Target::Surface(a) => a.list_intersections(&view.rays()),
            Target::Spheres(s) => s.list_intersections(&view.rays()),
        })?;
        let m = list.hits.len();
        let d = PyDict::new(py);
        d.set_item("ray_splits", PyArray1::from_vec(py, list.ray_splits))?;
        d.set_item("ray_ids", PyArray1::from_vec(py, list.ray_ids))?;
        d.set_item("t_hit", PyArray1::from_vec(py, list.hits.iter().map(|h| h.t).collect()))?;
        let (geometry, ids): (Vec<u32>, Vec<u32>) = list.hits.iter().map(|h| self.ids(h.face)).unzip();
        d.set_item("geometry_ids", PyArray1::from_vec(py, geometry))?;
        d.set_item("primitive_ids", PyArray1::from_vec(py, ids))?;
        let uvs: Vec<f32> = list.hits.iter().flat_map(|h| [h.u, h.v]).collect();
        d.set_item("primitive_uvs", shaped(py, uvs, &[m], &[2])?)?;
        let normals: Vec<f32> = list.hits.iter().flat_map(|h| h.normal.to_array()).collect();
        d.set_item("primitive_normals", shaped(py, normals, &[m], &[3])?)?;
        Ok(d)
    }

    /// The surface point nearest each of `query_points` (..., 3) (Open3D's `compute_closest_points`):
    /// a dict of `points` (..., 3), `geometry_ids`, `primitive_ids`, `primitive_uvs` (..., 2) and
    /// `primitive_normals` (..., 3). Exact (a k-d tree search with a shrinking ball gives what testing
    /// every triangle gives); ties go to the lower face.
    #[pyo3(signature = (query_points, nthreads=0))]
    fn compute_closest_points<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let accel = self.surface()?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let cps = self.run(py, nthreads, || accel.closest_points(&pts))?;
        let n = cps.len();
        let (mut points, mut ids, mut uvs, mut normals) =
            (Vec::with_capacity(3 * n), Vec::with_capacity(n), Vec::with_capacity(2 * n), Vec::with_capacity(3 * n));
        for c in cps {
            let c = c.expect("finite query points on a tree with triangles have a nearest point");
            points.extend(c.point.to_array());
            ids.push(c.face);
            uvs.extend([c.u, c.v]);
            normals.extend(c.normal.to_array());
        }
        let d = PyDict::new(py);
        d.set_item("points", shaped(py, points, &lead, &[3])?)?;
        let (geometry, ids): (Vec<u32>, Vec<u32>) = ids.into_iter().map(|i| self.ids(i)).unzip();
        d.set_item("geometry_ids", shaped(py, geometry, &lead, &[])?)?;
        d.set_item("primitive_ids", shaped(py, ids, &lead, &[])?)?;
        d.set_item("primitive_uvs", shaped(py, uvs, &lead, &[2])?)?;
        d.set_item("primitive_normals", shaped(py, normals, &lead, &[3])?)?;
        Ok(d)
    }

    /// The distance from each of `query_points` (..., 3) to the surface: float32 (...).
    #[pyo3(signature = (query_points, nthreads=0))]
    fn compute_distance<'py>(
        &self,
        py: Python<'py>,
        query_points: &Bound<'py, PyAny>,
        nthreads: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let accel = self.surface()?;
        let (pts, lead) = read_query_points(query_points, "query_points")?;
        let d = self.run(py, nthreads, || accel.distances(&pts))?;
        shaped(py, d, &lead, &[])
    }

    /// The distance to the surface, negative inside (see `compute_occupancy`): float32 (...).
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
        let d = self.run(py, nthreads, || accel.signed_distances(&pts, nsamples))?;
        shaped(py, d, &lead, &[])
    }

    /// 1.0 where a query point (..., 3) is inside the surface, else 0.0 (float32, as Open3D's
    /// `compute_occupancy`): the ray from the point crosses the surface an odd number of times, along
    /// each of `nsamples` fixed directions, by majority. Exact on closed meshes with one ray (crossings
    /// at edges and vertices count once); more rays vote for open meshes.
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
        let occ = self.run(py, nthreads, || accel.occupancy(&pts, nsamples))?;
        shaped(py, occ.into_iter().map(|o| o as u8 as f32).collect(), &lead, &[])
    }

    /// Saves the tree to `path` (written to a temporary file and renamed): `KdTree.load(path)` reads
    /// it back without building, with the same answers and statistics. Point trees cannot be saved.
    fn save(&self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        let accel = self.savable()?;
        let extra = self.extra();
        py.detach(|| accel.save(&path, extra)).map_err(core_err)
    }

    /// A tree `save` wrote (threads: all cores, or `threads=`).
    #[staticmethod]
    #[pyo3(signature = (path, *, threads=None))]
    fn load(py: Python<'_>, path: std::path::PathBuf, threads: Option<usize>) -> PyResult<Self> {
        let (accel, extra) = py.detach(|| Accel::load(&path)).map_err(core_err)?;
        Self::from_saved(accel, extra, threads)
    }

    /// The tree as bytes (what `save` writes); `KdTree.from_bytes` reads them. Pickling uses these.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let accel = self.savable()?;
        let bytes = py.detach(|| accel.to_bytes_with(self.extra()));
        Ok(PyBytes::new(py, &bytes))
    }

    /// A tree from `to_bytes`' bytes.
    #[staticmethod]
    #[pyo3(signature = (data, *, threads=None))]
    fn from_bytes(py: Python<'_>, data: &[u8], threads: Option<usize>) -> PyResult<Self> {
        let (accel, extra) = py.detach(|| Accel::from_bytes(data)).map_err(core_err)?;
        Self::from_saved(accel, extra, threads)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let from_bytes = py.get_type::<KdTree>().getattr("from_bytes")?;
        Ok((from_bytes, (self.to_bytes(py)?,)))
    }

    /// The `k` nearest points of each query point (..., 3), as scipy's `cKDTree.query`: `(d, i)`,
    /// float64 distances and int64 indices into the points given, shaped (...) for k = 1 and (..., k)
    /// otherwise; `inf` and `len(tree)` where the tree has fewer than `k` points. Exact; ties go to
    /// the lower index. For a tree over points.
    #[pyo3(signature = (x, k=1))]
    fn query<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, k: usize) -> PyResult<Bound<'py, PyTuple>> {
        let tree = self.exact_points()?;
        if k == 0 {
            return Err(PyValueError::new_err("k: must be >= 1"));
        }
        let (qs, lead) = read_query_points_f64(x, "x")?;
        let (d, i) = self.run(py, 0, || tree.query(&qs, k))?;
        let tail: &[usize] = if k == 1 { &[] } else { &[k] };
        PyTuple::new(py, [shaped(py, d, &lead, tail)?, shaped(py, i, &lead, tail)?])
    }

    /// The indices of the points within distance `r` of each query point, as scipy's
    /// `cKDTree.query_ball_point` (sorted): a list for one point (3,), a list of lists for (N, 3).
    fn query_ball_point<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, r: f64) -> PyResult<Bound<'py, PyAny>> {
        let tree = self.exact_points()?;
        if r.is_nan() || r < 0.0 || r.is_infinite() {
            return Err(PyValueError::new_err(format!("r: must be a finite radius >= 0, got {r}")));
        }
        let (qs, lead) = read_query_points_f64(x, "x")?;
        let lists = self.run(py, 0, || tree.within(&qs, r))?;
        if lead.is_empty() {
            return Ok(pyo3::types::PyList::new(py, &lists[0])?.into_any());
        }
        Ok(pyo3::types::PyList::new(py, lists)?.into_any())
    }

    /// Number of primitives (triangles, or points for a point tree).
    fn __len__(&self) -> usize {
        self.stats.primitives
    }

    fn __repr__(&self) -> String {
        let kind = match (&self.accel, &self.spheres) {
            (Some(_), _) => "triangles",
            (None, Some(_)) => "spheres",
            (None, None) => "points",
        };
        format!(
            "KdTree({} {kind}, {} nodes, depth {}, SAH {:.3})",
            self.stats.primitives, self.stats.nodes, self.stats.max_depth, self.stats.sah_cost
        )
    }
}

impl KdTree {
    /// Runs `f` without the GIL on the tree's threads, or on `nthreads` threads when that is not 0.
    fn run<R: Send>(&self, py: Python<'_>, nthreads: usize, f: impl FnOnce() -> R + Send) -> PyResult<R> {
        if nthreads == 0 {
            return Ok(py.detach(|| self.pool.install(f)));
        }
        let pool = thread_pool(nthreads, "nthreads")?;
        Ok(py.detach(|| pool.install(f)))
    }

    /// (geometry id, primitive id) of a scene face: the mesh and its face for a tree of several
    /// meshes, else (0, face); `INVALID_ID` twice for a miss.
    #[inline]
    fn ids(&self, face: u32) -> (u32, u32) {
        match &self.geometries {
            _ if face == INVALID_ID => (INVALID_ID, INVALID_ID),
            Some(g) => g.locate(face),
            None => (0, face),
        }
    }

    /// The float64 points of a tree over points, for `query` and `query_ball_point`.
    fn exact_points(&self) -> PyResult<&spatial::ExactPoints> {
        self.exact
            .as_ref()
            .ok_or_else(|| PyValueError::new_err("this KdTree is over triangles: point queries need KdTree(points)"))
    }

    fn savable(&self) -> PyResult<&Accel> {
        self.accel
            .as_ref()
            .ok_or_else(|| PyValueError::new_err("this KdTree is over points: only triangle trees can be saved"))
    }

    /// What the Python tree keeps beside the core's: the meshes' face starts.
    fn extra(&self) -> serde_json::Value {
        match &self.geometries {
            Some(g) => serde_json::json!({ "geometry_starts": g.starts() }),
            None => serde_json::Value::Null,
        }
    }

    fn from_saved(accel: Accel, extra: serde_json::Value, threads: Option<usize>) -> PyResult<Self> {
        let pool = tree_pool(threads)?;
        let geometries = match extra.get("geometry_starts") {
            None => None,
            Some(v) => {
                let starts: Vec<u32> = serde_json::from_value(v.clone())
                    .map_err(|e| PyValueError::new_err(format!("not a saved kdsample tree: geometry starts: {e}")))?;
                Some(
                    Geometries::from_starts(starts).ok_or_else(|| {
                        PyValueError::new_err("not a saved kdsample tree: geometry starts out of order")
                    })?,
                )
            }
        };
        let (stats, sample) = (accel.stats().clone(), accel.sample_info().cloned());
        Ok(KdTree { accel: Some(accel), stats, sample, pool, geometries, spheres: None, exact: None })
    }

    fn surface(&self) -> PyResult<&Accel> {
        self.accel.as_ref().ok_or_else(|| {
            PyValueError::new_err("this KdTree is over points (no faces): surface queries need triangles")
        })
    }

    /// What rays hit: the triangles, or the points as spheres (`KdTree(points, radius=r)`).
    fn target(&self) -> PyResult<Target<'_>> {
        match (&self.accel, &self.spheres) {
            (Some(a), _) => Ok(Target::Surface(a)),
            (None, Some(s)) => Ok(Target::Spheres(s)),
            (None, None) => Err(PyValueError::new_err(
                "this KdTree is over points (no faces): rays need triangles, or points with a radius \
                 (KdTree(points, radius=r))",
            )),
        }
    }
}

/// Up to 8 rays from `first` on, the last repeated to fill the packet.
#[inline]
fn packet(rays: &RayView<'_>, first: usize, m: usize) -> [Ray; PACKET] {
    std::array::from_fn(|j| rays.ray(first + j.min(m - 1)))
}

fn check_nsamples(n: usize) -> PyResult<()> {
    if n.is_multiple_of(2) {
        return Err(PyValueError::new_err(format!("nsamples: must be an odd number >= 1, got {n}")));
    }
    Ok(())
}

/// `brute_force_cast(vertices, faces, rays) -> (t_hit, primitive_ids)`: every ray against every
/// triangle with the same watertight test, for checking trees (slow: O(rays x triangles)).
#[pyfunction]
fn brute_force_cast<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let faces = read_faces(faces)?;
    let scene = faces.scene(&positions).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view();
    let tris = scene.triangle_soup();
    let (t, ids): (Vec<f32>, Vec<u32>) = py.detach(|| {
        (0..rays.len())
            .into_par_iter()
            .map(|i| match kd::kdtree::query::brute_closest_hit(&tris, &rays.ray(i)) {
                Some(h) => (h.t, scene.face_ids[h.prim as usize]),
                None => (f32::INFINITY, INVALID_ID),
            })
            .unzip()
    });
    PyTuple::new(py, [PyArray1::from_vec(py, t).into_any(), PyArray1::from_vec(py, ids).into_any()])
}

/// `brute_force_list_intersections(vertices, faces, rays) -> (counts int32 (N,), t_hit, primitive_ids)`:
/// every hit of every ray by testing every triangle with the tie rule of `list_intersections`
/// (hits of ray i are the `counts[i]` after those of the rays before it, sorted by t), for checking.
#[pyfunction]
fn brute_force_list_intersections<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let scene = read_faces(faces)?.scene(&positions).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view().rays();
    let tris = scene.triangle_soup();
    let per_ray: Vec<Vec<kd::Hit>> = py.detach(|| {
        rays.par_iter()
            .map(|r| {
                let mut hits = Vec::new();
                kd::kdtree::crossings::brute_all_hits(&tris, r, &mut hits);
                hits
            })
            .collect()
    });
    let counts: Vec<i32> = per_ray.iter().map(|h| h.len() as i32).collect();
    let t: Vec<f32> = per_ray.iter().flatten().map(|h| h.t).collect();
    let ids: Vec<u32> = per_ray.iter().flatten().map(|h| scene.face_ids[h.prim as usize]).collect();
    PyTuple::new(
        py,
        [
            PyArray1::from_vec(py, counts).into_any(),
            PyArray1::from_vec(py, t).into_any(),
            PyArray1::from_vec(py, ids).into_any(),
        ],
    )
}

/// `brute_force_closest_points(vertices, faces, points) -> (points (N, 3), primitive_ids)`: the nearest
/// surface point of each query point by testing every triangle, for checking.
#[pyfunction]
fn brute_force_closest_points<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    points: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let positions = read_points(vertices, "vertices")?;
    let scene = read_faces(faces)?.scene(&positions).map_err(core_err)?;
    let (pts, _) = read_query_points(points, "points")?;
    let tris = scene.triangle_soup();
    let near: Vec<Option<kd::kdtree::nearest::Nearest>> =
        py.detach(|| pts.par_iter().map(|&p| kd::kdtree::nearest::brute_nearest_triangle(&tris, p)).collect());
    let mut out = Vec::with_capacity(3 * pts.len());
    let mut ids = Vec::with_capacity(pts.len());
    for n in near {
        let n = n.ok_or_else(|| PyValueError::new_err("faces: no triangle to be near"))?;
        out.extend(n.point.to_array());
        ids.push(scene.face_ids[n.prim as usize]);
    }
    PyTuple::new(py, [shaped(py, out, &[pts.len()], &[3])?, PyArray1::from_vec(py, ids).into_any()])
}

/// `brute_force_spheres(points, radius, rays) -> (t_hit, primitive_ids, counts int32)`: each ray's
/// first hit and its number of crossings with every point's sphere (`KdTree(points, radius=r)`'s
/// answers), by testing every sphere, for checking.
#[pyfunction]
fn brute_force_spheres<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    radius: &Bound<'py, PyAny>,
    rays: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyTuple>> {
    let centers: Vec<Vec3> = read_points(points, "points")?.into_iter().map(Vec3::from_array).collect();
    let radii = read_radius(radius, centers.len())?;
    let spheres = kd::spheres::spheres_from(&centers, &radii).map_err(core_err)?;
    let args = RayArgs::read(rays, None, None)?;
    let rays = args.view().rays();
    let (first, counts): (Vec<Option<RayHit>>, Vec<i32>) = py.detach(|| {
        rays.par_iter()
            .map(|r| {
                let all = kd::spheres::brute_all_spheres(&spheres, r);
                (kd::spheres::brute_closest_sphere(&spheres, r), all.len() as i32)
            })
            .unzip()
    });
    let (t, ids): (Vec<f32>, Vec<u32>) =
        first.iter().map(|h| h.map_or((f32::INFINITY, INVALID_ID), |h| (h.t, h.prim))).unzip();
    PyTuple::new(
        py,
        [
            PyArray1::from_vec(py, t).into_any(),
            PyArray1::from_vec(py, ids).into_any(),
            PyArray1::from_vec(py, counts).into_any(),
        ],
    )
}

#[pymodule]
#[pyo3(name = "kdsample")]
fn kdsample_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(brute_force_cast, m)?)?;
    m.add_function(wrap_pyfunction!(brute_force_list_intersections, m)?)?;
    m.add_function(wrap_pyfunction!(brute_force_closest_points, m)?)?;
    m.add_function(wrap_pyfunction!(brute_force_spheres, m)?)?;
    m.add_function(wrap_pyfunction!(camera::create_rays_pinhole, m)?)?;
    m.add_class::<KdTree>()?;
    m.add_class::<spatial::PyPointIndex>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("INVALID_ID", INVALID_ID)?;
    // The wheel wraps this module in a package (for its type stubs) whose `__init__` re-exports
    // `__all__`: list everything, `__version__` included.
    let names = [
        "load",
        "KdTree",
        "create_rays_pinhole",
        "brute_force_cast",
        "brute_force_list_intersections",
        "brute_force_closest_points",
        "brute_force_spheres",
        "INVALID_ID",
        "__version__",
    ];
    m.add("__all__", names.to_vec())?;
    Ok(())
}
