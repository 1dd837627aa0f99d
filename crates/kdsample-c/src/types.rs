//! The plain structs and constants of the header: rays, hits, build options, statistics, views.

/// The id of nothing: a missed ray's `geom_id` and `prim_id`, and a start leaf meaning "the root".
pub const KDS_INVALID_ID: u32 = u32::MAX;

/// Preset `fast` (`KdsBuildOptions.preset`, as `kdsample build --preset`; docs/GUIDE.md): tuned to
/// kdsample's kernel, the fastest rays, the guided builder. The default.
pub const KDS_PRESET_FAST: u32 = 0;
/// pbrt-v3's KdTreeAccel: isect 80, trav 1, empty bonus 0.5, leaf at 1, depth 8 + 1.3 log2 N.
pub const KDS_PRESET_PBRT: u32 = 1;
/// The thesis's builder (sorted points, index splits, leaf at 1..32, depth 50).
pub const KDS_PRESET_THESIS: u32 = 2;
/// pbrt's builder with the thesis's depth 50 and leaf 32.
pub const KDS_PRESET_THESIS_PBRT: u32 = 3;
/// The thesis's builder with the bounds that reproduce its node counts (leaf at 1, depth 19).
pub const KDS_PRESET_THESIS_FIT: u32 = 4;

/// Up axis of `kds_standard_view`: the one the scene's box suggests (its thinnest axis when flat, else
/// +Y). The others: +X, +Y, +Z.
pub const KDS_UP_GUESS: u32 = 0;
pub const KDS_UP_X: u32 = 1;
pub const KDS_UP_Y: u32 = 2;
pub const KDS_UP_Z: u32 = 3;

/// A ray: the points `org + t * dir` for `tnear <= t <= tfar` (tfar may be INFINITY). `dir` need not be
/// unit length; t is in units of its length. A ray with a NaN or infinite coordinate, a zero `dir`, a
/// NaN bound, `tnear < 0` or `tnear > tfar` misses everything (no error: one bad ray in a batch does
/// not fail the others).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KdsRay {
    pub org: [f32; 3],
    pub dir: [f32; 3],
    pub tnear: f32,
    pub tfar: f32,
}

/// A closest hit. On a miss `geom_id` and `prim_id` are `KDS_INVALID_ID`, `t` is INFINITY and
/// `start_leaf` is `KDS_INVALID_ID`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdsHit {
    /// Distance along the ray, in units of its direction's length.
    pub t: f32,
    /// Barycentric coordinates: the point is `(1 - u - v) p0 + u p1 + v p2` of the triangle's corners
    /// as given (a polygon's fan triangle, for files).
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal `(p1 - p0) x (p2 - p0)`, not turned toward the ray.
    pub ng: [f32; 3],
    /// The geometry (the order of `kds_scene_add_*` calls, from 0) and its triangle: the index in the
    /// triangles given, or for a file in its triangle list (polygons fan-triangulated, in file order).
    pub geom_id: u32,
    pub prim_id: u32,
    /// The tree leaf holding the hit point: pass it to `kds_occluded1_from` / `kds_intersect1_from` for
    /// a ray leaving the hit (shadow, bounce) to start there. A hint for this tree only; any start gives
    /// the same answer.
    pub start_leaf: u32,
}

impl KdsHit {
    /// A miss.
    pub const MISS: KdsHit = KdsHit {
        t: f32::INFINITY,
        u: 0.0,
        v: 0.0,
        ng: [0.0; 3],
        geom_id: KDS_INVALID_ID,
        prim_id: KDS_INVALID_ID,
        start_leaf: KDS_INVALID_ID,
    };
}

/// How to build a tree. Fill it with `kds_build_options_init`, then change what you need: a negative
/// cost, or a count of 0, keeps the preset's value.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdsBuildOptions {
    /// One of `KDS_PRESET_*` (default `KDS_PRESET_FAST`).
    pub preset: u32,
    /// Sampled construction: build on this percent of the triangles (shuffled with `seed`), refill the
    /// leaves with all of them. 0 (the default): the full build.
    pub sample_percent: f64,
    /// Nonzero: refine the sampled tree (split its leaves again over all triangles). Needs a sample.
    pub refine: i32,
    /// The shuffle's seed.
    pub seed: u64,
    /// Threads of the build: 0 (the default) for all cores.
    pub threads: u32,
    /// The SAH costs (pbrt's names); negative: the preset's.
    pub trav_cost: f32,
    pub isect_cost: f32,
    pub empty_bonus: f32,
    /// Leaf at this many triangles or fewer; 0: the preset's.
    pub leaf_size: u32,
    /// Depth limit; 0: the preset's rule.
    pub max_depth: u32,
    /// Splits that cost more than a leaf allowed on a path (pbrt's bad refines); 0: the preset's.
    pub bad_refines: u32,
}

/// A built tree's statistics (the names of `kdsample build --json`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KdsTreeStats {
    /// Triangles in the tree (degenerate ones are dropped: `degenerate_skipped`).
    pub triangles: u64,
    pub degenerate_skipped: u64,
    /// Geometries (`kds_scene_add_*` calls).
    pub geometries: u32,
    pub max_depth: u32,
    pub nodes: u64,
    pub inner_nodes: u64,
    pub leaves: u64,
    pub empty_leaves: u64,
    /// Triangle references in leaves (a triangle straddling a split is in both children).
    pub prim_refs: u64,
    /// The tree's SAH cost under its build's costs.
    pub sah_cost: f64,
    /// Bytes of the tree, its packed leaf triangles and face map.
    pub memory_bytes: u64,
    /// Seconds the build took.
    pub build_seconds: f64,
    /// The percent of triangles the tree was built on (100 for a full build).
    pub sample_percent: f64,
    /// The tree's box.
    pub bounds_lo: [f32; 3],
    pub bounds_hi: [f32; 3],
}

/// A pinhole camera and point light placed from a tree's box: kdsample's standard view (README), the
/// rays its `bench` and the Embree peer trace. Fill it with `kds_standard_view`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KdsView {
    pub eye: [f32; 3],
    pub forward: [f32; 3],
    pub right: [f32; 3],
    pub up: [f32; 3],
    /// tan(vertical field of view / 2).
    pub tan_half: f32,
    pub width: u32,
    pub height: u32,
    pub light: [f32; 3],
    /// The box's diagonal (shadow rays start 1e-4 of it off the surface).
    pub diag: f32,
}
