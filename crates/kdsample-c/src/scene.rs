//! Scenes (geometry given by buffers or files) and the trees built over them: build, save, load,
//! statistics, release.

use std::ffi::c_char;
use std::path::Path;

use kd::kdtree::params::MaxDepth;
use kd::{Accel, BuildParams, Geometries, Preset, SampleSpec, Scene};

use crate::status::{ApiError, ApiResult, KdsStatus, arg, guard, out, text};
use crate::threads::pool_for;
use crate::types::*;

/// Geometry to build a tree over: meshes added one by one, each given an id in order (0, 1, ...).
/// Building copies what it needs, so a scene may be changed or released once its trees are built.
pub struct KdsScene {
    parts: Vec<Part>,
}

/// One geometry: its vertices, its triangles (indices into them) and each triangle's face id.
struct Part {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    /// The id a hit reports for each triangle (for a file, the loader's: its index in the file's list).
    face_ids: Vec<u32>,
    /// Face ids run over 0..faces.
    faces: u32,
    /// Degenerate triangles a loader dropped already.
    degenerate: usize,
}

/// A tree ready for rays: immutable, so every query may run on it from any number of threads at once.
pub struct KdsTree {
    pub(crate) accel: Accel,
    pub(crate) geometries: Geometries,
}

impl KdsTree {
    /// A core hit as C sees it: geometry and its own face id, the hit's leaf.
    #[inline(always)]
    pub(crate) fn hit(&self, h: kd::RayHit, leaf: kd::StartLeaf) -> KdsHit {
        let (geom_id, prim_id) = if self.geometries.len() == 1 { (0, h.face) } else { self.geometries.locate(h.face) };
        KdsHit { t: h.t, u: h.u, v: h.v, ng: h.normal.to_array(), geom_id, prim_id, start_leaf: leaf.0 }
    }
}

/// Creates an empty scene in `*scene`.
///
/// # Safety
/// `scene` must be null or point to writable storage for a pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_scene_new(scene: *mut *mut KdsScene) -> KdsStatus {
    guard(|| {
        // SAFETY: checked and valid by this function's contract.
        let slot = unsafe { out(scene, "scene") }?;
        *slot = Box::into_raw(Box::new(KdsScene { parts: Vec::new() }));
        Ok(())
    })
}

/// Releases a scene (null: nothing). Trees built from it stay valid.
///
/// # Safety
/// `scene` must be null or a scene from `kds_scene_new` not yet released.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_scene_release(scene: *mut KdsScene) {
    if !scene.is_null() {
        // SAFETY: a pointer from `Box::into_raw` in `kds_scene_new`, released once by the contract.
        drop(unsafe { Box::from_raw(scene) });
    }
}

/// Adds a triangle mesh: `vertex_count` vertices of three floats (x, y, z) every `vertex_stride` bytes
/// from `vertices` (0: 12, tightly packed), and `triangle_count` triangles of three uint32 vertex
/// indices every `index_stride` bytes from `indices` (0: 12). Copies both. Its id (the number of
/// geometries added before it) goes to `*geom_id` unless that is null. Hits on it report the
/// triangle's index as `prim_id`. Refused, naming the vertex or triangle: a NaN or infinite coordinate,
/// an index past the vertices.
///
/// # Safety
/// `vertices` must be readable for `(vertex_count - 1) * vertex_stride + 12` bytes and `indices` for
/// `(triangle_count - 1) * index_stride + 12` bytes (any alignment); `scene` a live scene.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_scene_add_triangles(
    scene: *mut KdsScene,
    vertices: *const f32,
    vertex_count: usize,
    vertex_stride: usize,
    indices: *const u32,
    triangle_count: usize,
    index_stride: usize,
    geom_id: *mut u32,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, and a live scene by the contract.
        let scene = unsafe { out(scene, "scene") }?;
        let g = scene.parts.len();
        let what = |w: &str| format!("geometry {g}: {w}");
        // SAFETY: the spans are readable by the contract (the reader checks their sizes).
        let positions = unsafe { read_triples::<f32>(vertices, vertex_count, vertex_stride, &what("vertices")) }?;
        if let Some(i) = positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(ApiError::new(
                KdsStatus::KDS_ERROR_NON_FINITE,
                format!("{}: vertex {i} has a non-finite coordinate {:?}", what("vertices"), positions[i]),
            ));
        }
        u32::try_from(positions.len()).map_err(|_| ApiError::overflow(&what("more than 2^32 - 1 vertices")))?;
        // SAFETY: as above.
        let triangles = unsafe { read_triples::<u32>(indices, triangle_count, index_stride, &what("indices")) }?;
        let faces = u32::try_from(triangles.len())
            .ok()
            .filter(|&n| n < KDS_INVALID_ID)
            .ok_or_else(|| ApiError::overflow(&what("more than 2^32 - 2 triangles")))?;
        let n = positions.len();
        if let Some((t, &bad)) =
            triangles.iter().enumerate().find_map(|(t, tri)| tri.iter().find(|&&i| i as usize >= n).map(|i| (t, i)))
        {
            return Err(ApiError::new(
                KdsStatus::KDS_ERROR_OUT_OF_RANGE,
                format!("{}: triangle {t} has vertex index {bad}, past the {n} vertices", what("indices")),
            ));
        }
        let face_ids = (0..faces).collect();
        add_part(scene, Part { positions, triangles, face_ids, faces, degenerate: 0 }, geom_id)
    })
}

/// Adds the triangles of a mesh file (OBJ, PLY, STL, OFF, glTF/GLB, pbrt-v3; optionally gzipped) or a
/// built-in scene (`builtin:NAME[:SIZE]`, as `kdsample scenes` lists). Hits on it report the
/// triangle's index in the file's triangle list as `prim_id` (polygons fan-triangulated, in file
/// order; the numbering `kdsample` and the Python module use). Errors name the file and, where there
/// is one, the line.
///
/// # Safety
/// `path` must be a NUL-terminated string; `scene` a live scene.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_scene_add_file(scene: *mut KdsScene, path: *const c_char, geom_id: *mut u32) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, and live / NUL-terminated by the contract.
        let (scene, path) = unsafe { (out(scene, "scene")?, text(path, "path")?) };
        let loaded = Scene::load(path).map_err(|e| ApiError::core(e.into()))?;
        let faces = loaded.face_ids.iter().max().map_or(0, |&f| f + 1);
        let positions = loaded.positions.iter().map(|p| p.to_array()).collect();
        let part = Part {
            positions,
            triangles: loaded.triangles,
            face_ids: loaded.face_ids,
            faces,
            degenerate: loaded.degenerate_skipped,
        };
        add_part(scene, part, geom_id)
    })
}

fn add_part(scene: &mut KdsScene, part: Part, geom_id: *mut u32) -> ApiResult {
    let id = u32::try_from(scene.parts.len()).map_err(|_| ApiError::overflow("geometries"))?;
    let total: u64 = scene.parts.iter().map(|p| u64::from(p.faces)).sum::<u64>() + u64::from(part.faces);
    if total >= u64::from(KDS_INVALID_ID) {
        return Err(ApiError::overflow("the scene's faces (more than 2^32 - 2 in all)"));
    }
    if !geom_id.is_null() {
        // SAFETY: non-null, checked for alignment; writable by the contract.
        *unsafe { out(geom_id, "geom_id") }? = id;
    }
    scene.parts.push(part);
    Ok(())
}

/// `count` triples of `T` every `stride` bytes (0: packed) from `base`, read without alignment.
///
/// # Safety
/// For `count > 0`, `base` must be readable for `(count - 1) * stride + 3 * size_of::<T>()` bytes.
unsafe fn read_triples<T: Copy>(base: *const T, count: usize, stride: usize, what: &str) -> ApiResult<Vec<[T; 3]>> {
    let item = 3 * size_of::<T>();
    let stride = if stride == 0 { item } else { stride };
    if stride < item {
        return Err(ApiError::invalid(format!("{what}: stride {stride} is below the {item} bytes of one item")));
    }
    if count == 0 {
        return Ok(Vec::new());
    }
    if base.is_null() {
        return Err(ApiError::new(KdsStatus::KDS_ERROR_NULL_POINTER, format!("{what}: is null")));
    }
    (count - 1)
        .checked_mul(stride)
        .and_then(|b| b.checked_add(item))
        .filter(|&b| b <= isize::MAX as usize && (base as usize).checked_add(b).is_some())
        .ok_or_else(|| ApiError::overflow(what))?;
    let bytes = base.cast::<u8>();
    let mut v = Vec::new();
    v.try_reserve_exact(count).map_err(|_| ApiError::overflow(what))?;
    for i in 0..count {
        // SAFETY: item i spans bytes [i * stride, i * stride + item), inside the readable span (its size
        // fits isize and the address space, checked above); read_unaligned needs no alignment.
        let p = unsafe { bytes.add(i * stride) }.cast::<T>();
        v.push(unsafe { [p.read_unaligned(), p.add(1).read_unaligned(), p.add(2).read_unaligned()] });
    }
    Ok(v)
}

/// Fills `*options` with the defaults: the fast preset, the full build, every parameter the preset's,
/// all cores.
///
/// # Safety
/// `options` must be null or point to writable storage for a `KdsBuildOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_build_options_init(options: *mut KdsBuildOptions) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, writable by the contract.
        *unsafe { out(options, "options") }? = DEFAULT_OPTIONS;
        Ok(())
    })
}

const DEFAULT_OPTIONS: KdsBuildOptions = KdsBuildOptions {
    preset: KDS_PRESET_FAST,
    sample_percent: 0.0,
    refine: 0,
    seed: 0,
    threads: 0,
    trav_cost: -1.0,
    isect_cost: -1.0,
    empty_bonus: -1.0,
    leaf_size: 0,
    max_depth: 0,
    bad_refines: 0,
};

/// The core's parameters and sampling of `o`.
fn build_settings(o: &KdsBuildOptions) -> ApiResult<(BuildParams, Option<SampleSpec>)> {
    let preset = match o.preset {
        KDS_PRESET_FAST => Preset::Fast,
        KDS_PRESET_PBRT => Preset::Pbrt,
        KDS_PRESET_THESIS => Preset::Thesis,
        KDS_PRESET_THESIS_PBRT => Preset::ThesisPbrt,
        KDS_PRESET_THESIS_FIT => Preset::ThesisFit,
        p => return Err(ApiError::invalid(format!("options.preset: {p} is not a KDS_PRESET_* value (0 to 4)"))),
    };
    let mut params = BuildParams::preset(preset);
    let cost = |v: f32, field: &str| {
        if v.is_nan() {
            Err(ApiError::invalid(format!("options.{field}: is NaN")))
        } else {
            Ok((v >= 0.0).then_some(v))
        }
    };
    if let Some(c) = cost(o.trav_cost, "trav_cost")? {
        params.trav_cost = c;
    }
    if let Some(c) = cost(o.isect_cost, "isect_cost")? {
        params.isect_cost = c;
    }
    if let Some(b) = cost(o.empty_bonus, "empty_bonus")? {
        params.empty_bonus = b;
    }
    if o.leaf_size > 0 {
        params.leaf_size = o.leaf_size;
    }
    if o.max_depth > 0 {
        params.max_depth = MaxDepth::Fixed(o.max_depth);
    }
    if o.bad_refines > 0 {
        params.max_bad_refines = o.bad_refines;
    }
    params.validate().map_err(|e| ApiError::invalid(format!("options: {e}")))?;
    let spec = if o.sample_percent == 0.0 {
        if o.refine != 0 {
            return Err(ApiError::invalid("options.refine: needs a sample (options.sample_percent in (0, 100])"));
        }
        None
    } else {
        let s = SampleSpec::new(o.sample_percent, o.seed);
        let s = if o.refine != 0 { s.refined() } else { s };
        s.validate().map_err(|e| ApiError::invalid(format!("options.sample_percent: {e}")))?;
        Some(s)
    };
    Ok((params, spec))
}

/// Builds a tree over everything added to `scene` so far, with `options` (null: the defaults of
/// `kds_build_options_init`), into `*tree`. The scene is left as it was.
///
/// # Safety
/// `scene` must be a live scene, `options` null or a valid `KdsBuildOptions`, `tree` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_scene_build(
    scene: *const KdsScene,
    options: *const KdsBuildOptions,
    tree: *mut *mut KdsTree,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (scene, slot) = unsafe { (arg(scene, "scene")?, out(tree, "tree")?) };
        // SAFETY: as above, when non-null.
        let options = if options.is_null() { DEFAULT_OPTIONS } else { *unsafe { arg(options, "options") }? };
        let (params, spec) = build_settings(&options)?;
        let (joined, geometries) = join(&scene.parts)?;
        let accel = pool_for(options.threads)?.install(|| Accel::build_with(&joined, &params, spec.as_ref()));
        let accel = accel.map_err(ApiError::core)?;
        *slot = Box::into_raw(Box::new(KdsTree { accel, geometries }));
        Ok(())
    })
}

/// One core scene of all parts: vertices and triangles concatenated, face ids numbered across parts
/// (each part's from its start), degenerate triangles dropped.
fn join(parts: &[Part]) -> ApiResult<(Scene, Geometries)> {
    let empty = || {
        ApiError::new(
            KdsStatus::KDS_ERROR_EMPTY_SCENE,
            "the scene has no triangles (add them with kds_scene_add_triangles or kds_scene_add_file)",
        )
    };
    if parts.iter().all(|p| p.triangles.is_empty()) {
        return Err(empty());
    }
    let (mut positions, mut triangles, mut face_ids, mut starts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut face_base = 0u32;
    for p in parts {
        let base = u32::try_from(positions.len()).map_err(|_| ApiError::overflow("the scene's vertices"))?;
        starts.push(face_base);
        positions.extend_from_slice(&p.positions);
        triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
        face_ids.extend(p.face_ids.iter().map(|&f| f + face_base));
        face_base += p.faces;
    }
    let mut scene = Scene::from_indexed(&positions, &triangles).map_err(|e| match e {
        kd::Error::Input(m) if m.contains("degenerate") || m.contains("no faces") => {
            ApiError::new(KdsStatus::KDS_ERROR_EMPTY_SCENE, format!("the scene has no triangle of nonzero area ({m})"))
        }
        e => ApiError::core(e),
    })?;
    for id in scene.face_ids.iter_mut() {
        *id = face_ids[*id as usize];
    }
    scene.degenerate_skipped += parts.iter().map(|p| p.degenerate).sum::<usize>();
    scene.name = format!("{} geometries", parts.len());
    let geometries = Geometries::from_starts(starts).ok_or_else(|| ApiError::invalid("geometry starts"))?;
    Ok((scene, geometries))
}

/// Releases a tree (null: nothing).
///
/// # Safety
/// `tree` must be null or a tree from `kds_scene_build` / `kds_tree_load` not yet released, and no
/// other thread may be using it.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_tree_release(tree: *mut KdsTree) {
    if !tree.is_null() {
        // SAFETY: a pointer from `Box::into_raw` in build or load, released once by the contract.
        drop(unsafe { Box::from_raw(tree) });
    }
}

/// Saves a built tree to `path` (written to a temporary file beside it, then renamed: a reader never
/// sees half a file). The Python module's `KdTree.load` reads it too, and `kds_tree_load` reads its.
///
/// # Safety
/// `tree` must be a live tree, `path` a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_tree_save(tree: *const KdsTree, path: *const c_char) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, path) = unsafe { (arg(tree, "tree")?, text(path, "path")?) };
        let extra = serde_json::json!({ "geometry_starts": tree.geometries.starts() });
        tree.accel.save(Path::new(path), extra).map_err(ApiError::core)
    })
}

/// Loads a tree `kds_tree_save` (or the Python module, or `kdsample build --save`) wrote, into `*tree`.
///
/// # Safety
/// `path` must be a NUL-terminated string, `tree` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_tree_load(path: *const c_char, tree: *mut *mut KdsTree) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (path, slot) = unsafe { (text(path, "path")?, out(tree, "tree")?) };
        let (accel, extra) = Accel::load(Path::new(path)).map_err(|e| match e {
            kd::Error::Input(m) => ApiError::new(KdsStatus::KDS_ERROR_FORMAT, m),
            e => ApiError::core(e),
        })?;
        let format =
            |m: String| ApiError::new(KdsStatus::KDS_ERROR_FORMAT, format!("{path}: not a saved kdsample tree: {m}"));
        let starts: Vec<u32> = match extra.get("geometry_starts") {
            None => vec![0],
            Some(v) => serde_json::from_value(v.clone()).map_err(|e| format(format!("geometry starts: {e}")))?,
        };
        let geometries =
            Geometries::from_starts(starts).ok_or_else(|| format("geometry starts out of order".into()))?;
        *slot = Box::into_raw(Box::new(KdsTree { accel, geometries }));
        Ok(())
    })
}

/// The tree's statistics into `*stats`.
///
/// # Safety
/// `tree` must be a live tree, `stats` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_tree_stats(tree: *const KdsTree, stats: *mut KdsTreeStats) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, slot) = unsafe { (arg(tree, "tree")?, out(stats, "stats")?) };
        let s = tree.accel.stats();
        let b = tree.accel.tree().bounds();
        *slot = KdsTreeStats {
            triangles: s.primitives as u64,
            degenerate_skipped: s.degenerate_skipped as u64,
            geometries: tree.geometries.len() as u32,
            max_depth: s.max_depth,
            nodes: s.nodes as u64,
            inner_nodes: s.inner_nodes as u64,
            leaves: s.leaves as u64,
            empty_leaves: s.empty_leaves as u64,
            prim_refs: s.prim_refs as u64,
            sah_cost: s.sah_cost,
            memory_bytes: tree.accel.memory_bytes() as u64,
            build_seconds: s.build_seconds,
            sample_percent: tree.accel.sample_info().map_or(100.0, |i| i.sample_percent),
            bounds_lo: b.lo.to_array(),
            bounds_hi: b.hi.to_array(),
        };
        Ok(())
    })
}
