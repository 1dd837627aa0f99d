//! `KdTree`: what it holds (triangles, no triangles, spheres or points), its construction from numpy
//! arrays with the build options, its statistics, saving and pickling. The queries live beside it:
//! rays in `rays.rs`, surface points in `surface.rs`, nearest points in `points.rs`.

use glam::Vec3;
use kd::kdtree::{BuildParams, BuilderKind, MaxDepth, Preset};
use kd::neighbours::PointTree;
use kd::sample::{SampleInfo, SampleSpec};
use kd::spheres::SphereTree;
use kd::{Accel, Geometries, Scene, TreeStats};
use numpy::PyReadonlyArray2;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use crate::arrays::{read_faces, read_points, read_radius};
use crate::errors::{core_err, prefixed};
use crate::results::INVALID_ID;
use crate::spatial::ExactPoints;

/// An exact SAH k-d tree over a mesh's triangles (or a point cloud's points).
///
/// `KdTree(vertices, faces=None, *, radius=None, preset=None, sample=None, refine=False, seed=0,
/// threads=None, isect_cost=None, trav_cost=None, empty_bonus=None, leaf_size=None, max_depth=None,
/// bad_refines=None)`. Without faces, a tree over the points: with `radius` (a float, or one per
/// point) rays hit each point as a sphere of that radius. A mesh without faces gives an empty tree,
/// which answers every query as Open3D's empty scene does: misses and infinite distances.
#[pyclass(module = "kdsample", frozen)]
pub struct KdTree {
    pub(crate) shape: Shape,
    stats: TreeStats,
    sample: Option<SampleInfo>,
    pool: rayon::ThreadPool,
    /// For a tree of several meshes ([`KdTree::from_meshes`]): where each mesh's faces start.
    geometries: Option<Geometries>,
}

/// What a tree is over.
pub(crate) enum Shape {
    /// A mesh's triangles.
    Triangles(Accel),
    /// A mesh (or meshes) without a face: every ray misses, every distance is infinite.
    NoTriangles,
    /// Points as spheres (`KdTree(points, radius=r)`), and the points in float64 for point queries.
    Spheres(SphereTree, ExactPoints),
    /// Points, in float64 as given, for exact point queries.
    Points(ExactPoints),
}

/// What a tree's rays meet: its triangles, its points as spheres, or nothing.
#[derive(Clone, Copy)]
pub(crate) enum Target<'a> {
    Surface(&'a Accel),
    Spheres(&'a SphereTree),
    Nothing,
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
        builder: Option<&str>,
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
        // `builder=`: another builder than the preset's (as `kdsample build --builder` takes them).
        if let Some(b) = builder {
            params.builder = BuilderKind::parse(b).map_err(|e| PyValueError::new_err(format!("builder: {e}")))?;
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

    /// A triangle tree over the scene `scene()` makes, built without the GIL on the pool (an empty
    /// tree when `empty`: no faces to build over).
    fn surface(
        self,
        py: Python<'_>,
        empty: bool,
        scene: impl FnOnce() -> kd::Result<Scene> + Send,
    ) -> PyResult<KdTree> {
        let BuildOptions { params, spec, pool } = self;
        if empty {
            let stats = TreeStats::default();
            return Ok(KdTree { shape: Shape::NoTriangles, stats, sample: None, pool, geometries: None });
        }
        let accel = py.detach(|| pool.install(|| Accel::build_with(&scene()?, &params, spec.as_ref())));
        let accel = accel.map_err(core_err)?;
        let (stats, sample) = (accel.stats().clone(), accel.sample_info().cloned());
        Ok(KdTree { shape: Shape::Triangles(accel), stats, sample, pool, geometries: None })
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
        let faces = faces.filter(|f| !f.is_none());
        let radius = radius.filter(|r| !r.is_none());
        if faces.is_some() && radius.is_some() {
            return Err(PyValueError::new_err(
                "radius: only for a point cloud (faces=None); a mesh's rays hit its faces",
            ));
        }
        // Without a preset: `fast`; for points, `fast` without its empty-space bonus, which builds a
        // tree for point queries (1M uniform points: leaves of ~11 points at depth 18, where the bonus
        // spends pbrt's depth limit on empty cells and leaves ~900 points per leaf). Spheres are for
        // rays, which gain from the bonus: `fast` as it is.
        let empty_bonus = match (preset, faces.is_some() || radius.is_some()) {
            (None, false) => empty_bonus.or(Some(0.0)),
            _ => empty_bonus,
        };
        let opts = BuildOptions::new(
            preset.unwrap_or("fast"),
            sample,
            refine,
            seed,
            threads,
            [isect_cost, trav_cost, empty_bonus],
            leaf_size,
            max_depth,
            bad_refines,
            builder,
        )?;
        let positions = read_points(vertices, "vertices")?;
        let Some(f) = faces else { return KdTree::over_points(py, opts, vertices, positions, radius) };
        let faces = read_faces(f)?;
        opts.surface(py, faces.is_empty(), move || faces.scene(&positions))
    }

    /// `KdTree.from_meshes([(vertices, faces), ...], **options)`: one tree over several meshes (the
    /// options of `KdTree`). Hits report the mesh as `geometry_ids` (its index in the list, as
    /// Open3D's `add_triangles` numbers them) and the face within it as `primitive_ids`. No meshes, or
    /// meshes without faces, give an empty tree.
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
        let opts = BuildOptions::new(
            preset,
            sample,
            refine,
            seed,
            threads,
            [isect_cost, trav_cost, empty_bonus],
            leaf_size,
            max_depth,
            bad_refines,
            builder,
        )?;
        let bad = || PyTypeError::new_err("meshes: expected a list of (vertices, faces) pairs");
        let mut parts: Vec<MeshArrays> = Vec::new();
        for (g, item) in meshes.try_iter().map_err(|_| bad())?.enumerate() {
            let item = item?;
            let (v, f): (Bound<'_, PyAny>, Bound<'_, PyAny>) = item.extract().map_err(|_| bad())?;
            let positions = read_points(&v, &format!("meshes[{g}] vertices"))?;
            let faces = read_faces(&f).map_err(|e| prefixed(py, e, &format!("meshes[{g}] ")))?;
            parts.push((positions, faces.into_polygons()));
        }
        let empty = parts.iter().all(|(_, f)| f.is_empty());
        let geometries = std::sync::Mutex::new(None);
        let tree = opts.surface(py, empty, || {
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

    /// Pickling: a triangle tree as its bytes, an empty one as the empty mesh it was made from.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        if let Shape::NoTriangles = self.shape {
            let np = py.import("numpy")?;
            let v = np.call_method1("zeros", ((0, 3), "float32"))?;
            let f = np.call_method1("zeros", ((0, 3), "uint32"))?;
            return Ok((py.get_type::<KdTree>().into_any(), PyTuple::new(py, [v, f])?));
        }
        let from_bytes = py.get_type::<KdTree>().getattr("from_bytes")?;
        Ok((from_bytes, PyTuple::new(py, [self.to_bytes(py)?])?))
    }

    /// Number of primitives (triangles, or points for a point tree).
    fn __len__(&self) -> usize {
        self.stats.primitives
    }

    fn __repr__(&self) -> String {
        let kind = match &self.shape {
            Shape::Triangles(_) | Shape::NoTriangles => "triangles",
            Shape::Spheres(..) => "spheres",
            Shape::Points(_) => "points",
        };
        format!(
            "KdTree({} {kind}, {} nodes, depth {}, SAH {:.3})",
            self.stats.primitives, self.stats.nodes, self.stats.max_depth, self.stats.sah_cost
        )
    }
}

impl KdTree {
    /// A tree over points (no faces): spheres with `radius`, else points for point queries.
    fn over_points(
        py: Python<'_>,
        opts: BuildOptions,
        vertices: &Bound<'_, PyAny>,
        positions: Vec<[f32; 3]>,
        radius: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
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
        let exact = ExactPoints::new(exact);
        if let Some(r) = radius {
            let radii = read_radius(r, pts.len())?;
            let built = py.detach(|| pool.install(|| SphereTree::build(&pts, &radii, &params, spec.as_ref())));
            let tree = built.map_err(core_err)?;
            let (stats, sample) = (tree.points().stats().clone(), tree.points().sample_info().cloned());
            return Ok(KdTree { shape: Shape::Spheres(tree, exact), stats, sample, pool, geometries: None });
        }
        // The SAH tree over the points (sampled as asked) gives the statistics: nodes, depth, SAH cost,
        // the sample's figures. Point queries use the float64 tree of `exact`.
        let built = py.detach(|| pool.install(|| PointTree::build(&pts, &params, spec.as_ref())));
        let tree = built.map_err(core_err)?;
        let (stats, sample) = (tree.stats().clone(), tree.sample_info().cloned());
        Ok(KdTree { shape: Shape::Points(exact), stats, sample, pool, geometries: None })
    }

    /// Runs `f` without the GIL on the tree's threads, or on `nthreads` threads when that is not 0.
    pub(crate) fn run<R: Send>(&self, py: Python<'_>, nthreads: usize, f: impl FnOnce() -> R + Send) -> PyResult<R> {
        if nthreads == 0 {
            return Ok(py.detach(|| self.pool.install(f)));
        }
        let pool = thread_pool(nthreads, "nthreads")?;
        Ok(py.detach(|| pool.install(f)))
    }

    /// (geometry id, primitive id) of a scene face: the mesh and its face for a tree of several
    /// meshes, else (0, face); `INVALID_ID` twice for a miss.
    #[inline]
    pub(crate) fn ids(&self, face: u32) -> (u32, u32) {
        match &self.geometries {
            _ if face == INVALID_ID => (INVALID_ID, INVALID_ID),
            Some(g) => g.locate(face),
            None => (0, face),
        }
    }

    /// The float64 points of a tree over points, for `query` and `query_ball_point`.
    pub(crate) fn exact_points(&self) -> PyResult<&ExactPoints> {
        match &self.shape {
            Shape::Points(e) | Shape::Spheres(_, e) => Ok(e),
            _ => Err(PyValueError::new_err("this KdTree is over triangles: point queries need KdTree(points)")),
        }
    }

    fn savable(&self) -> PyResult<&Accel> {
        match &self.shape {
            Shape::Triangles(a) => Ok(a),
            Shape::NoTriangles => Err(PyValueError::new_err(
                "this KdTree has no triangles: an empty tree cannot be saved (it pickles, as the empty mesh)",
            )),
            _ => Err(PyValueError::new_err("this KdTree is over points: only triangle trees can be saved")),
        }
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
        Ok(KdTree { shape: Shape::Triangles(accel), stats, sample, pool, geometries })
    }

    /// The triangles of a surface tree: None for an empty one; an error for a tree over points.
    pub(crate) fn surface(&self) -> PyResult<Option<&Accel>> {
        match &self.shape {
            Shape::Triangles(a) => Ok(Some(a)),
            Shape::NoTriangles => Ok(None),
            _ => Err(PyValueError::new_err("this KdTree is over points (no faces): surface queries need triangles")),
        }
    }

    /// What rays meet: the triangles, the points as spheres (`KdTree(points, radius=r)`), or nothing.
    pub(crate) fn target(&self) -> PyResult<Target<'_>> {
        match &self.shape {
            Shape::Triangles(a) => Ok(Target::Surface(a)),
            Shape::Spheres(s, _) => Ok(Target::Spheres(s)),
            Shape::NoTriangles => Ok(Target::Nothing),
            Shape::Points(_) => Err(PyValueError::new_err(
                "this KdTree is over points (no faces): rays need triangles, or points with a radius \
                 (KdTree(points, radius=r))",
            )),
        }
    }
}
