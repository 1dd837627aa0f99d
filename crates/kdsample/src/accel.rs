//! The accelerator a caller uses: a scene's triangles in a k-d tree (full or sampled), single and
//! batch ray queries that answer with the caller's face index and the geometric normal.

use glam::Vec3;
use rayon::prelude::*;

use crate::geometry::{Hit, Ray};
use crate::kdtree::packet::LANES;
use crate::kdtree::query::BruteForce;
use crate::kdtree::traverse::{Counters, NoCounters};
use crate::kdtree::{BuildParams, KdTree, StartLeaf, Traversal, TreeStats, TriangleAccel};
use crate::sample::{PrimSet, SampleInfo, SampleSpec};
use crate::scene::Scene;
use crate::{Error, Result};

/// Rays per parallel task in the batch queries: large enough to amortise scheduling, small enough
/// that both cores stay busy to the end of a batch.
const CHUNK: usize = 1024;

/// What answers rays over a triangle set, its hits numbering that set's triangles ([`Hit::prim`]): our
/// trees ([`TriangleAccel`], [`Accel`]), brute force ([`BruteForce`]) and the application's peers
/// (Embree). `verify`, the renderer, `bench` and the experiment's tracer take any implementation, so a
/// peer is one `impl`. `C` counts node visits and triangle tests where the structure can (ours); others
/// leave it untouched. Generic, not `dyn`: the counters compile away in timed runs.
pub trait Accelerator: Sync {
    /// The closest hit within `[ray.t_min, ray.t_max]`; ties in `t` go to the lower triangle index.
    fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit>;
    /// Whether any triangle is hit within `[ray.t_min, ray.t_max]`.
    fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool;
    /// [`Self::closest_hit`] and a hint of where its point lies, for rays that leave it (our trees:
    /// the leaf holding it; others: [`StartLeaf::NONE`]).
    #[inline(always)]
    fn closest_hit_leaf<C: Counters>(&self, ray: &Ray, counters: &mut C) -> (Option<Hit>, StartLeaf) {
        (self.closest_hit(ray, counters), StartLeaf::NONE)
    }
    /// [`Self::closest_hit`] of a ray starting near a point that [`Self::closest_hit_leaf`] located;
    /// the hint may only make it faster, never change the answer.
    #[inline(always)]
    fn closest_hit_from<C: Counters>(&self, ray: &Ray, _start: StartLeaf, counters: &mut C) -> Option<Hit> {
        self.closest_hit(ray, counters)
    }
    /// [`Self::any_hit`] of a ray starting near a point that [`Self::closest_hit_leaf`] located.
    #[inline(always)]
    fn any_hit_from<C: Counters>(&self, ray: &Ray, _start: StartLeaf, counters: &mut C) -> bool {
        self.any_hit(ray, counters)
    }
    /// [`Self::closest_hit_leaf`] of up to 8 rays traced together, where the structure has packets
    /// (ours: [`TriangleAccel::closest_hits_packet`]); by default ray by ray.
    fn closest_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> [(Option<Hit>, StartLeaf); LANES] {
        let mut out = [(None, StartLeaf::NONE); LANES];
        for (o, r) in out.iter_mut().zip(rays) {
            *o = self.closest_hit_leaf(r, counters);
        }
        out
    }
    /// [`Self::any_hit`] of up to 8 rays traced together (bit i: ray i); by default ray by ray.
    fn any_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> u32 {
        rays.iter().enumerate().fold(0, |m, (i, r)| m | (self.any_hit(r, counters) as u32) << i)
    }
    /// Bytes the structure holds, where known.
    fn memory_bytes(&self) -> Option<usize> {
        None
    }
}

impl<A: Accelerator> Accelerator for &A {
    #[inline(always)]
    fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        (**self).closest_hit(ray, counters)
    }
    #[inline(always)]
    fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        (**self).any_hit(ray, counters)
    }
    #[inline(always)]
    fn closest_hit_leaf<C: Counters>(&self, ray: &Ray, counters: &mut C) -> (Option<Hit>, StartLeaf) {
        (**self).closest_hit_leaf(ray, counters)
    }
    #[inline(always)]
    fn closest_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> Option<Hit> {
        (**self).closest_hit_from(ray, start, counters)
    }
    #[inline(always)]
    fn any_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> bool {
        (**self).any_hit_from(ray, start, counters)
    }
    fn closest_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> [(Option<Hit>, StartLeaf); LANES] {
        (**self).closest_hits_packet(rays, counters)
    }
    fn any_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> u32 {
        (**self).any_hits_packet(rays, counters)
    }
    fn memory_bytes(&self) -> Option<usize> {
        (**self).memory_bytes()
    }
}

impl Accelerator for TriangleAccel {
    #[inline(always)]
    fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        TriangleAccel::closest_hit(self, ray, counters)
    }
    fn closest_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> [(Option<Hit>, StartLeaf); LANES] {
        TriangleAccel::closest_hits_packet(self, rays, counters)
    }
    fn any_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> u32 {
        TriangleAccel::any_hits_packet(self, rays, counters)
    }
    #[inline(always)]
    fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        TriangleAccel::any_hit(self, ray, counters)
    }
    #[inline(always)]
    fn closest_hit_leaf<C: Counters>(&self, ray: &Ray, counters: &mut C) -> (Option<Hit>, StartLeaf) {
        TriangleAccel::closest_hit_leaf(self, ray, counters)
    }
    #[inline(always)]
    fn closest_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> Option<Hit> {
        TriangleAccel::closest_hit_from(self, ray, start, counters)
    }
    #[inline(always)]
    fn any_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> bool {
        TriangleAccel::any_hit_from(self, ray, start, counters)
    }
    fn memory_bytes(&self) -> Option<usize> {
        Some(TriangleAccel::memory_bytes(self))
    }
}

impl Accelerator for BruteForce {
    #[inline]
    fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        counters.tests(self.len());
        BruteForce::closest_hit(self, ray)
    }
    #[inline]
    fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        counters.tests(self.len());
        BruteForce::any_hit(self, ray)
    }
}

impl Accelerator for Accel {
    #[inline(always)]
    fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        self.accel.closest_hit(ray, counters)
    }
    fn closest_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> [(Option<Hit>, StartLeaf); LANES] {
        self.accel.closest_hits_packet(rays, counters)
    }
    fn any_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> u32 {
        self.accel.any_hits_packet(rays, counters)
    }
    #[inline(always)]
    fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        self.accel.any_hit(ray, counters)
    }
    #[inline(always)]
    fn closest_hit_leaf<C: Counters>(&self, ray: &Ray, counters: &mut C) -> (Option<Hit>, StartLeaf) {
        self.accel.closest_hit_leaf(ray, counters)
    }
    #[inline(always)]
    fn closest_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> Option<Hit> {
        self.accel.closest_hit_from(ray, start, counters)
    }
    #[inline(always)]
    fn any_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> bool {
        self.accel.any_hit_from(ray, start, counters)
    }
    fn memory_bytes(&self) -> Option<usize> {
        Some(Accel::memory_bytes(self))
    }
}

/// Whether a new accelerator traces batches in packets: yes, unless `KDSAMPLE_PACKETS=0`.
fn packets_by_default() -> bool {
    std::env::var("KDSAMPLE_PACKETS").map_or(true, |v| v != "0")
}

/// A ray's closest hit as a caller sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance along the ray in units of its direction's length.
    pub t: f32,
    /// The caller's face ([`Scene::face_ids`]): the index in the loaded mesh's triangle list or in the
    /// faces given to [`Scene::from_indexed`].
    pub face: u32,
    /// The triangle's index in the scene's (non-degenerate) triangle list.
    pub prim: u32,
    /// Barycentric coordinates of the hit: the point is `(1 - u - v) p0 + u p1 + v p2` of the
    /// triangle's corners in file order (a polygon's fan triangle).
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal `(p1 - p0) x (p2 - p0)`, not flipped toward the ray.
    pub normal: Vec3,
}

/// An exact SAH k-d tree over a scene's triangles, ready for rays.
///
/// ```
/// use kdsample::{Accel, BuildParams, Ray, SampleSpec, Scene};
/// use glam::Vec3;
/// let scene = Scene::load("builtin:tetra:2").unwrap();
/// let accel = Accel::build(&scene, &BuildParams::pbrt()).unwrap();
/// // A sampled build (10% of the triangles decide the top, the refine finishes it exactly).
/// let sampled = Accel::build_sampled(&scene, &BuildParams::pbrt(), &SampleSpec::new(10.0, 1).refined()).unwrap();
/// let c = scene.bounds.center();
/// let rays: Vec<Ray> = (0..64)
///     .map(|i| Ray::new(c + Vec3::new(0.0, 0.0, 10.0), Vec3::new(0.01 * i as f32 - 0.3, 0.1, -1.0)))
///     .collect();
/// let hits = accel.closest_hits(&rays);
/// assert_eq!(hits, sampled.closest_hits(&rays)); // every exact tree returns the same hits
/// let blocked = accel.occluded(&rays);
/// assert_eq!(blocked, hits.iter().map(Option::is_some).collect::<Vec<_>>());
/// println!("{} nodes, SAH {:.1}", accel.stats().nodes, accel.stats().sah_cost);
/// ```
#[derive(Clone, Debug)]
pub struct Accel {
    pub(crate) accel: TriangleAccel,
    pub(crate) face_ids: Vec<u32>,
    pub(crate) tris: Vec<[Vec3; 3]>,
    stats: TreeStats,
    sample: Option<SampleInfo>,
    /// Whether the batch queries from the root trace packets (see [`Self::set_packets`]).
    packets: bool,
}

impl Accel {
    /// The full build over `scene`'s triangles.
    pub fn build(scene: &Scene, params: &BuildParams) -> Result<Accel> {
        Self::build_with(scene, params, None)
    }

    /// The sampled pipeline over `scene`'s triangles (build on `spec.percent`%, refill, and refine when
    /// `spec.mode` says so).
    pub fn build_sampled(scene: &Scene, params: &BuildParams, spec: &SampleSpec) -> Result<Accel> {
        Self::build_with(scene, params, Some(spec))
    }

    /// [`Self::build`] or [`Self::build_sampled`] by whether `spec` is given.
    pub fn build_with(scene: &Scene, params: &BuildParams, spec: Option<&SampleSpec>) -> Result<Accel> {
        if scene.is_point_cloud() {
            return Err(Error::Input(format!("{}: a point cloud has no surface to trace rays against", scene.name)));
        }
        params.validate().map_err(Error::Params)?;
        let tris = scene.triangle_soup();
        let set = PrimSet::Triangles(tris);
        let (tree, stats, sample) = set.tree(params, spec, scene.degenerate_skipped)?;
        let PrimSet::Triangles(tris) = set else { unreachable!("built over triangles") };
        let accel = TriangleAccel::new(tree, &tris);
        let packets = packets_by_default();
        Ok(Accel { accel, face_ids: scene.face_ids.clone(), tris, stats, sample, packets })
    }

    /// An accelerator from saved parts ([`crate::persist`]).
    pub(crate) fn from_saved(
        accel: TriangleAccel,
        face_ids: Vec<u32>,
        tris: Vec<[Vec3; 3]>,
        stats: TreeStats,
        sample: Option<SampleInfo>,
    ) -> Accel {
        let packets = packets_by_default();
        Accel { accel, face_ids, tris, stats, sample, packets }
    }

    /// The closest hit of `ray` within `[ray.t_min, ray.t_max]`.
    #[inline]
    pub fn closest_hit(&self, ray: &Ray) -> Option<RayHit> {
        self.accel.closest_hit(ray, &mut NoCounters).map(|h| self.ray_hit(h))
    }

    /// Whether anything blocks `ray` within `[ray.t_min, ray.t_max]` (stops at the first blocker).
    #[inline]
    pub fn any_hit(&self, ray: &Ray) -> bool {
        self.accel.any_hit(ray, &mut NoCounters)
    }

    /// [`Self::closest_hit`] and the leaf holding the hit's point, to start rays that leave it in
    /// ([`Self::any_hit_from`], [`Self::closest_hit_from`]: a shadow or bounce ray from that hit).
    #[inline]
    pub fn closest_hit_leaf(&self, ray: &Ray) -> (Option<RayHit>, StartLeaf) {
        let (h, leaf) = self.accel.closest_hit_leaf(ray, &mut NoCounters);
        (h.map(|h| self.ray_hit(h)), leaf)
    }

    /// [`Self::any_hit`] of a ray started in `start`: the same answer for any start, faster from the
    /// leaf [`Self::closest_hit_leaf`] gave for the hit the ray leaves.
    #[inline]
    pub fn any_hit_from(&self, ray: &Ray, start: StartLeaf) -> bool {
        self.accel.any_hit_from(ray, start, &mut NoCounters)
    }

    /// [`Self::closest_hit`] of a ray started in `start` (see [`Self::any_hit_from`]).
    #[inline]
    pub fn closest_hit_from(&self, ray: &Ray, start: StartLeaf) -> Option<RayHit> {
        self.accel.closest_hit_from(ray, start, &mut NoCounters).map(|h| self.ray_hit(h))
    }

    /// [`Self::closest_hit_leaf`] of every ray, in parallel, in ray order (as packets of 8 neighbours,
    /// unless [`Self::set_packets`] turned them off).
    pub fn closest_hits_leaf(&self, rays: &[Ray]) -> Vec<(Option<RayHit>, StartLeaf)> {
        if !self.packets {
            return rays.par_iter().with_min_len(CHUNK).map(|r| self.closest_hit_leaf(r)).collect();
        }
        rays.par_chunks(LANES)
            .with_min_len(CHUNK / LANES)
            .flat_map_iter(|c| self.closest_hits_leaf_packet(c).into_iter().take(c.len()))
            .collect()
    }

    /// [`Self::closest_hit_leaf`] of up to 8 rays traced together: rays with the same direction signs
    /// walk the tree as one packet (one node visit for all), which pays when they are neighbours (a
    /// camera's adjacent pixels, shadow rays from neighbouring hits to one light). The same answers as
    /// ray by ray.
    pub fn closest_hits_leaf_packet(&self, rays: &[Ray]) -> [(Option<RayHit>, StartLeaf); LANES] {
        self.accel.closest_hits_packet(rays, &mut NoCounters).map(|(h, s)| (h.map(|h| self.ray_hit(h)), s))
    }

    /// [`Self::any_hit`] of up to 8 rays traced together (see [`Self::closest_hits_leaf_packet`]):
    /// bit i of the result is ray i's answer.
    pub fn occluded_packet(&self, rays: &[Ray]) -> u32 {
        self.accel.any_hits_packet(rays, &mut NoCounters)
    }

    /// Whether the batch queries from the root ([`Self::closest_hits`], [`Self::closest_hits_leaf`],
    /// [`Self::occluded`]) trace packets of 8 neighbouring rays (the default, unless
    /// `KDSAMPLE_PACKETS=0`) or ray by ray. The answers are the same; packets are faster on
    /// coherent rays (dragon, standard view: primary 1.5x, shadow rays from the root 1.9x).
    pub fn set_packets(&mut self, on: bool) {
        self.packets = on;
    }

    /// See [`Self::set_packets`].
    pub fn packets(&self) -> bool {
        self.packets
    }

    /// [`Self::any_hit_from`] of every ray with its start (`starts[i]` for `rays[i]`; rays past the
    /// end of `starts` start from the root), in parallel, in ray order.
    pub fn occluded_from(&self, rays: &[Ray], starts: &[StartLeaf]) -> Vec<bool> {
        let start = |i: usize| starts.get(i).copied().unwrap_or(StartLeaf::NONE);
        rays.par_iter().enumerate().with_min_len(CHUNK).map(|(i, r)| self.any_hit_from(r, start(i))).collect()
    }

    /// [`Self::closest_hit_from`] of every ray with its start (as [`Self::occluded_from`]).
    pub fn closest_hits_from(&self, rays: &[Ray], starts: &[StartLeaf]) -> Vec<Option<RayHit>> {
        let start = |i: usize| starts.get(i).copied().unwrap_or(StartLeaf::NONE);
        rays.par_iter().enumerate().with_min_len(CHUNK).map(|(i, r)| self.closest_hit_from(r, start(i))).collect()
    }

    /// [`Self::closest_hit`] of every ray, in parallel (rayon, chunks of 1024 rays), in ray order
    /// (as packets of 8 neighbours unless [`Self::set_packets`] turned them off).
    pub fn closest_hits(&self, rays: &[Ray]) -> Vec<Option<RayHit>> {
        if !self.packets {
            return rays.par_iter().with_min_len(CHUNK).map(|r| self.closest_hit(r)).collect();
        }
        rays.par_chunks(LANES)
            .with_min_len(CHUNK / LANES)
            .flat_map_iter(|c| {
                let hits = self.accel.closest_hits_packet_untracked(c, &mut NoCounters);
                hits.into_iter().take(c.len()).map(|h| h.map(|h| self.ray_hit(h)))
            })
            .collect()
    }

    /// [`Self::any_hit`] of every ray, in parallel, in ray order (as packets of 8 neighbours unless
    /// [`Self::set_packets`] turned them off).
    pub fn occluded(&self, rays: &[Ray]) -> Vec<bool> {
        if !self.packets {
            return rays.par_iter().with_min_len(CHUNK).map(|r| self.any_hit(r)).collect();
        }
        rays.par_chunks(LANES)
            .with_min_len(CHUNK / LANES)
            .flat_map_iter(|c| {
                let hits = self.occluded_packet(c);
                (0..c.len()).map(move |i| hits >> i & 1 != 0)
            })
            .collect()
    }

    /// The tree's statistics (the names of `kdsample build --json`).
    pub fn stats(&self) -> &TreeStats {
        &self.stats
    }

    /// The sampled pipeline's stages and timings (None for a full build).
    pub fn sample_info(&self) -> Option<&SampleInfo> {
        self.sample.as_ref()
    }

    /// The k-d tree.
    pub fn tree(&self) -> &KdTree {
        self.accel.tree()
    }

    /// The low-level accelerator (queries with counters, kernel selection).
    pub fn triangle_accel(&self) -> &TriangleAccel {
        &self.accel
    }

    /// The node layout the queries walk ([`Traversal::Binary`] by default, `$KDSAMPLE_TRAVERSAL`).
    pub fn traversal(&self) -> Traversal {
        self.accel.traversal()
    }

    /// Selects the node layout the queries walk; every choice gives the same answers.
    pub fn set_traversal(&mut self, traversal: Traversal) {
        self.accel.set_traversal(traversal)
    }

    /// Bytes of the tree, the packed leaf triangles and the face map.
    pub fn memory_bytes(&self) -> usize {
        self.accel.memory_bytes() + self.face_ids.len() * 4 + std::mem::size_of_val(self.tris.as_slice())
    }

    pub(crate) fn ray_hit(&self, h: Hit) -> RayHit {
        let [p0, p1, p2] = self.tris[h.prim as usize];
        RayHit {
            t: h.t,
            face: self.face_ids[h.prim as usize],
            prim: h.prim,
            u: h.u,
            v: h.v,
            normal: (p1 - p0).cross(p2 - p0).normalize_or_zero(),
        }
    }
}
