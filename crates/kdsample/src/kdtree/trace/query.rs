//! Ray queries over triangles: closest hit and any hit through the tree, and brute force.
//!
//! `TriangleAccel` stores each leaf's triangles contiguously in leaf order as one lane block (strided
//! SoA, see [`crate::geometry::wide`]; one copy per reference), so a leaf's tests read one run of
//! memory, 4, 8 or 16 triangles at a time depending on the [`Kernel`].

use std::marker::PhantomData;
use std::sync::OnceLock;

use glam::Vec3;

#[cfg(target_arch = "x86_64")]
use super::packet::Avx8;
use super::packet::{LANES, Lanes, Packet, PacketLeaf, Scalar8, neg_bits, traverse_packet};
use super::ropes::{RestWalk, Ropes, traverse_from, traverse_from_with};
use super::traverse::{Counters, LeafVisitor, traverse_nodes, traverse_tracked};
use super::wide::{Traversal, WideTree, traverse_wide};
use crate::geometry::wide::{WideHits, push_lane_block};
use crate::geometry::{Hit, Ray, TrianglePack, WatertightRay};
use crate::kdtree::{KdNode, KdTree};

/// Which leaf-test width a [`TriangleAccel`] uses. All answer bit for bit alike; they differ in speed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Four lanes through glam's `Vec4` (SSE on x86-64): the portable path.
    Sse4,
    /// Eight lanes with AVX2, four for a leaf's last four.
    Avx2,
    /// Sixteen lanes with AVX-512F (masked past a leaf's end), AVX2 for leaves of at most eight.
    Avx512,
}

impl Kernel {
    /// Every kernel, narrowest first.
    pub const ALL: [Kernel; 3] = [Kernel::Sse4, Kernel::Avx2, Kernel::Avx512];

    /// Whether this CPU runs the kernel (detected at run time).
    pub fn is_available(self) -> bool {
        match self {
            Kernel::Sse4 => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The kernels this CPU runs.
    pub fn available() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.is_available()).collect()
    }

    /// The kernel [`TriangleAccel::new`] selects: `$KDSAMPLE_KERNEL` (`sse4`, `avx2`, `avx512`) when
    /// set and available, so that `verify` and `bench` can run every path, else AVX2 when present,
    /// else SSE. AVX-512 is opt-in: on the pbrt preset's small leaves it measured 4-6% slower than
    /// AVX2 (examples/trace_prof.rs, dragon), as only leaves of more than eight triangles use it.
    pub fn best() -> Kernel {
        let forced = std::env::var("KDSAMPLE_KERNEL").ok();
        if let Some(k) = Kernel::ALL.into_iter().find(|k| forced.as_deref() == Some(k.name()) && k.is_available()) {
            return k;
        }
        if Kernel::Avx2.is_available() { Kernel::Avx2 } else { Kernel::Sse4 }
    }

    pub fn name(self) -> &'static str {
        match self {
            Kernel::Sse4 => "sse4",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }
}

/// A k-d tree over triangles with the triangles laid out in leaf order, one lane block per leaf.
#[derive(Clone, Debug)]
pub struct TriangleAccel {
    tree: KdTree,
    /// The tree's nodes with each leaf's offset pointing at its first lane instead of `prim_indices`,
    /// so a leaf's triangles are one load away.
    nodes: Vec<KdNode>,
    /// Lane blocks of the leaves in node order: a leaf at lane `o` with `n` triangles owns
    /// `lanes[9 * o..9 * (o + n.div_ceil(4) * 4)]`.
    lanes: Vec<f32>,
    /// The primitive in each lane (`u32::MAX` for padding).
    lane_prims: Vec<u32>,
    kernel: Kernel,
    /// Which node layout the walks use.
    traversal: Traversal,
    /// Made on first use by [`Self::ropes`].
    ropes: OnceLock<Ropes>,
    /// The wide nodes, made when [`Traversal::Wide`] is selected.
    wide: OnceLock<WideTree>,
}

impl TriangleAccel {
    /// Lays out `tris` (indexed by primitive) in the leaf order of `tree`, tested with [`Kernel::best`].
    pub fn new(tree: KdTree, tris: &[[Vec3; 3]]) -> Self {
        let mut lanes = Vec::new();
        let mut lane_prims = Vec::new();
        let mut nodes = tree.nodes.clone();
        for node in nodes.iter_mut() {
            if !node.is_leaf() {
                continue;
            }
            let prims = tree.leaf_prims(node);
            *node = KdNode::leaf(node.prim_count(), lane_prims.len() as u32);
            let t: Vec<[Vec3; 3]> = prims.iter().map(|&p| tris[p as usize]).collect();
            let stride = push_lane_block(&t, &mut lanes);
            lane_prims.extend(prims.iter().copied().chain(std::iter::repeat(u32::MAX)).take(stride));
        }
        assert!(lanes.len() < u32::MAX as usize, "lane offsets fit in a node");
        let mut accel = TriangleAccel {
            tree,
            nodes,
            lanes,
            lane_prims,
            kernel: Kernel::best(),
            traversal: Traversal::Binary,
            ropes: OnceLock::new(),
            wide: OnceLock::new(),
        };
        accel.set_traversal(Traversal::best());
        accel
    }

    /// The tree the accelerator was laid out from (its statistics, nodes and leaves).
    pub fn tree(&self) -> &KdTree {
        &self.tree
    }

    /// Gives the tree back (the packed triangles are dropped).
    pub fn into_tree(self) -> KdTree {
        self.tree
    }

    /// The kernel the queries use.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Selects the leaf-test kernel (tests force each width through this). Panics if the CPU lacks it.
    pub fn set_kernel(&mut self, kernel: Kernel) {
        assert!(kernel.is_available(), "this CPU cannot run the {} kernel", kernel.name());
        self.kernel = kernel;
    }

    /// The node layout the walks use.
    pub fn traversal(&self) -> Traversal {
        self.traversal
    }

    /// Selects the node layout the walks use (the wide nodes are collapsed here, once). Every
    /// choice answers bit for bit alike; the wide walk steps with AVX2 when the leaf kernel does
    /// (`Avx2`, `Avx512`), else with the portable loop.
    pub fn set_traversal(&mut self, traversal: Traversal) {
        if traversal != Traversal::Binary {
            self.wide();
        }
        self.traversal = traversal;
    }

    /// The wide nodes, collapsed from the binary tree on first use.
    pub fn wide(&self) -> &WideTree {
        self.wide.get_or_init(|| WideTree::new(&self.nodes))
    }

    /// Bytes of the tree plus the packed triangles, and the ropes once made.
    pub fn memory_bytes(&self) -> usize {
        self.tree.memory_bytes()
            + self.lanes.len() * 4
            + self.lane_prims.len() * 4
            + self.nodes.len() * std::mem::size_of::<KdNode>()
            + self.ropes.get().map_or(0, Ropes::memory_bytes)
            + self.wide.get().map_or(0, WideTree::memory_bytes)
    }

    /// Traverses the accelerator's own nodes as `walk` says; `leaf` gets (first lane, triangle count).
    /// Returns the leaf holding the closest hit's point when `walk` is [`Walk::Track`]; only closest-hit
    /// queries (`TRACKS`) track, so any-hit queries do not compile that loop.
    #[inline(always)]
    fn traverse<const TRACKS: bool, W: LeafTest, C: Counters, V: LeafVisitor<C>>(
        &self,
        ray: &Ray,
        walk: Walk,
        t_best: &mut f32,
        counters: &mut C,
        leaf: V,
    ) -> u32 {
        let mut at_best = NO_LEAF;
        match self.traversal {
            Traversal::Binary => {}
            Traversal::Wide => return self.traverse_wide::<TRACKS, W, C, V>(ray, walk, t_best, counters, leaf),
        }
        match walk {
            Walk::Root => traverse_nodes(&self.nodes, &self.tree.bounds, ray, t_best, counters, leaf),
            // Any-hit queries only walk from the root or from a start (`any_hit`, `any_hit_from`).
            Walk::Track if !TRACKS => unreachable!("a tracking walk of an any-hit query"),
            Walk::Track => {
                traverse_tracked::<true, C>(&self.nodes, &self.tree.bounds, ray, t_best, counters, leaf, &mut at_best)
            }
            Walk::From(start) => {
                traverse_from(&self.nodes, self.ropes(), &self.tree.bounds, ray, start, t_best, counters, leaf)
            }
        }
        at_best
    }

    /// [`Self::traverse`] over the wide nodes.
    #[inline(always)]
    fn traverse_wide<const TRACKS: bool, W: LeafTest, C: Counters, V: LeafVisitor<C>>(
        &self,
        ray: &Ray,
        walk: Walk,
        t_best: &mut f32,
        counters: &mut C,
        leaf: V,
    ) -> u32 {
        let mut at_best = NO_LEAF;
        let (wide, bounds) = (self.wide(), &self.tree.bounds);
        match walk {
            Walk::Root => {
                traverse_wide::<false, C>(W::WIDE_AVX2, wide, bounds, ray, t_best, counters, leaf, &mut at_best)
            }
            Walk::Track if !TRACKS => unreachable!("a tracking walk of an any-hit query"),
            Walk::Track => {
                traverse_wide::<true, C>(W::WIDE_AVX2, wide, bounds, ray, t_best, counters, leaf, &mut at_best)
            }
            Walk::From(start) => {
                let rest = WideRest::<W> { wide, bounds, width: PhantomData };
                traverse_from_with(&self.nodes, self.ropes(), bounds, ray, start, t_best, counters, leaf, rest)
            }
        }
        at_best
    }

    /// The ropes, made on first use (48 bytes per node): only rays started in a leaf need them.
    pub fn ropes(&self) -> &Ropes {
        self.ropes.get_or_init(|| Ropes::new(&self.nodes, &self.tree.bounds))
    }

    /// The nodes the walks use: the tree's, with each leaf's offset pointing at its first lane.
    pub(crate) fn lane_nodes(&self) -> &[KdNode] {
        &self.nodes
    }

    /// A leaf's lane block, its stride and its lanes' primitives.
    #[inline(always)]
    pub(crate) fn leaf_block(&self, first: usize, count: usize) -> (&[f32], usize, &[u32]) {
        let stride = count.div_ceil(4) * 4;
        (&self.lanes[9 * first..9 * (first + stride)], stride, &self.lane_prims[first..first + stride])
    }

    /// Closest triangle hit within `[ray.t_min, ray.t_max]`; ties in `t` go to the lower index.
    #[inline]
    pub fn closest_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> Option<Hit> {
        self.closest_walk(ray, Walk::Root, counters).0
    }

    /// [`Self::closest_hit`], and the leaf that holds the hit's point (a [`StartLeaf`] for rays
    /// leaving that point: [`Self::any_hit_from`], [`Self::closest_hit_from`]). Costs a comparison
    /// per leaf visited.
    #[inline]
    pub fn closest_hit_leaf<C: Counters>(&self, ray: &Ray, counters: &mut C) -> (Option<Hit>, StartLeaf) {
        // Make the ropes here, where starts are found, so that the first started ray is not the one
        // that pays for them (a timed shadow pass would count it).
        self.ropes();
        let (hit, leaf) = self.closest_walk(ray, Walk::Track, counters);
        (hit, StartLeaf(leaf))
    }

    /// [`Self::closest_hit`] of a ray that starts in (or near) the leaf `start`: it walks from that
    /// leaf along the ropes instead of descending from the root. The same answer for any `start`
    /// (one that does not hold the ray's start, or `StartLeaf::NONE`, descends from the root).
    #[inline]
    pub fn closest_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> Option<Hit> {
        self.closest_walk(ray, Walk::from_start(start), counters).0
    }

    /// Whether any triangle is hit within `[ray.t_min, ray.t_max]` (shadow rays); stops at the first.
    #[inline]
    pub fn any_hit<C: Counters>(&self, ray: &Ray, counters: &mut C) -> bool {
        self.any_walk(ray, Walk::Root, counters)
    }

    /// [`Self::any_hit`] of a ray that starts in (or near) the leaf `start` (see
    /// [`Self::closest_hit_from`]): a shadow ray from a hit found by [`Self::closest_hit_leaf`].
    #[inline]
    pub fn any_hit_from<C: Counters>(&self, ray: &Ray, start: StartLeaf, counters: &mut C) -> bool {
        self.any_walk(ray, Walk::from_start(start), counters)
    }

    #[inline(always)]
    fn closest_walk<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> (Option<Hit>, u32) {
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `set_kernel` and `new` only select a kernel whose features were detected.
            Kernel::Avx2 => unsafe { self.closest_hit_avx2(ray, walk, counters) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above (AVX-512F and AVX2 detected).
            Kernel::Avx512 => unsafe { self.closest_hit_avx512(ray, walk, counters) },
            _ => self.closest_hit_w::<Sse4, C>(ray, walk, counters),
        }
    }

    #[inline(always)]
    fn any_walk<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> bool {
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `set_kernel` and `new` only select a kernel whose features were detected.
            Kernel::Avx2 => unsafe { self.any_hit_avx2(ray, walk, counters) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above (AVX-512F and AVX2 detected).
            Kernel::Avx512 => unsafe { self.any_hit_avx512(ray, walk, counters) },
            _ => self.any_hit_w::<Sse4, C>(ray, walk, counters),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn closest_hit_avx2<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> (Option<Hit>, u32) {
        self.closest_hit_w::<Avx2, C>(ray, walk, counters)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    fn closest_hit_avx512<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> (Option<Hit>, u32) {
        self.closest_hit_w::<Avx512, C>(ray, walk, counters)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn any_hit_avx2<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> bool {
        self.any_hit_w::<Avx2, C>(ray, walk, counters)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    fn any_hit_avx512<C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> bool {
        self.any_hit_w::<Avx512, C>(ray, walk, counters)
    }

    #[inline(always)]
    fn closest_hit_w<W: LeafTest, C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> (Option<Hit>, u32) {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.closest_hit_axis::<0, W, C>(ray, &wt, walk, counters),
            1 => self.closest_hit_axis::<1, W, C>(ray, &wt, walk, counters),
            _ => self.closest_hit_axis::<2, W, C>(ray, &wt, walk, counters),
        }
    }

    #[inline(always)]
    fn any_hit_w<W: LeafTest, C: Counters>(&self, ray: &Ray, walk: Walk, counters: &mut C) -> bool {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.any_hit_axis::<0, W, C>(ray, &wt, walk, counters),
            1 => self.any_hit_axis::<1, W, C>(ray, &wt, walk, counters),
            _ => self.any_hit_axis::<2, W, C>(ray, &wt, walk, counters),
        }
    }

    #[inline(always)]
    fn closest_hit_axis<const KZ: usize, W: LeafTest, C: Counters>(
        &self,
        ray: &Ray,
        wt: &WatertightRay,
        walk: Walk,
        counters: &mut C,
    ) -> (Option<Hit>, u32) {
        let mut t_best = ray.t_max;
        let mut leaf = ClosestLeaf::<KZ, W> { accel: self, wt, t_min: ray.t_min, best: None, width: PhantomData };
        let at_best = self.traverse::<true, W, C, _>(ray, walk, &mut t_best, counters, &mut leaf);
        (leaf.best, if leaf.best.is_some() { at_best } else { NO_LEAF })
    }

    #[inline(always)]
    fn any_hit_axis<const KZ: usize, W: LeafTest, C: Counters>(
        &self,
        ray: &Ray,
        wt: &WatertightRay,
        walk: Walk,
        counters: &mut C,
    ) -> bool {
        let mut t_best = ray.t_max;
        let mut leaf =
            AnyLeaf::<KZ, W> { accel: self, wt, t_min: ray.t_min, t_max: ray.t_max, hit: false, width: PhantomData };
        self.traverse::<false, W, C, _>(ray, walk, &mut t_best, counters, &mut leaf);
        leaf.hit
    }
}

/// Every hit along a ray (see [`super::crossings`]): the walk never stops and no cell is pruned, each
/// leaf's lanes are tested with the kernel's width, and the tie rule is applied to the hits only.
impl TriangleAccel {
    /// Every triangle `ray` hits within `[ray.t_min, ray.t_max]` under the tie rule of
    /// [`WatertightRay::intersect_once`], into `hits` (cleared first), sorted by `t`, then by index;
    /// `tris` are the triangles the accelerator was made from ([`Self::new`]).
    pub fn all_hits<C: Counters>(&self, ray: &Ray, tris: &[[Vec3; 3]], hits: &mut Vec<Hit>, counters: &mut C) {
        hits.clear();
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `set_kernel` and `new` only select a kernel whose features were detected.
            Kernel::Avx2 => unsafe { self.all_hits_avx2(ray, tris, hits, counters) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above (AVX-512F and AVX2 detected).
            Kernel::Avx512 => unsafe { self.all_hits_avx512(ray, tris, hits, counters) },
            _ => self.all_hits_w::<Sse4, C>(ray, tris, hits, counters),
        }
        super::crossings::sort_unique(hits);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn all_hits_avx2<C: Counters>(&self, ray: &Ray, tris: &[[Vec3; 3]], hits: &mut Vec<Hit>, counters: &mut C) {
        self.all_hits_w::<Avx2, C>(ray, tris, hits, counters)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f")]
    fn all_hits_avx512<C: Counters>(&self, ray: &Ray, tris: &[[Vec3; 3]], hits: &mut Vec<Hit>, counters: &mut C) {
        self.all_hits_w::<Avx512, C>(ray, tris, hits, counters)
    }

    #[inline(always)]
    fn all_hits_w<W: LeafTest, C: Counters>(
        &self,
        ray: &Ray,
        tris: &[[Vec3; 3]],
        hits: &mut Vec<Hit>,
        counters: &mut C,
    ) {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.all_hits_axis::<0, W, C>(ray, &wt, tris, hits, counters),
            1 => self.all_hits_axis::<1, W, C>(ray, &wt, tris, hits, counters),
            _ => self.all_hits_axis::<2, W, C>(ray, &wt, tris, hits, counters),
        }
    }

    #[inline(always)]
    fn all_hits_axis<const KZ: usize, W: LeafTest, C: Counters>(
        &self,
        ray: &Ray,
        wt: &WatertightRay,
        tris: &[[Vec3; 3]],
        hits: &mut Vec<Hit>,
        counters: &mut C,
    ) {
        let mut t_end = ray.t_max;
        let mut leaf =
            AllLeaf::<KZ, W> { accel: self, wt, tris, t_min: ray.t_min, t_max: ray.t_max, hits, width: PhantomData };
        self.traverse::<false, W, C, _>(ray, Walk::Root, &mut t_end, counters, &mut leaf);
    }

    /// [`Self::all_hits`] of up to [`LANES`] rays, `hits[i]` for `rays[i]`, traced as packets of rays
    /// with equal direction signs (the same answers; faster on coherent rays).
    pub fn all_hits_packet<C: Counters>(
        &self,
        rays: &[Ray],
        tris: &[[Vec3; 3]],
        hits: &mut [Vec<Hit>; LANES],
        counters: &mut C,
    ) {
        assert!(rays.len() <= LANES, "at most {LANES} rays per packet");
        hits.iter_mut().for_each(Vec::clear);
        let lane_rays = LaneRays::new(rays);
        for_sign_groups(rays, |lanes| {
            if lanes.count_ones() == 1 {
                let i = lanes.trailing_zeros() as usize;
                self.all_hits(&rays[i], tris, &mut hits[i], counters);
            } else {
                match self.kernel {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: as in `closest_packet`.
                    Kernel::Avx2 | Kernel::Avx512 => unsafe {
                        self.all_packet_avx2(rays, &lane_rays, lanes, tris, hits, counters)
                    },
                    _ => self.all_packet_w::<Sse4, Scalar8, C>(rays, &lane_rays, lanes, tris, hits, counters),
                }
                let mut m = lanes;
                while m != 0 {
                    super::crossings::sort_unique(&mut hits[m.trailing_zeros() as usize]);
                    m &= m - 1;
                }
            }
        });
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn all_packet_avx2<C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        tris: &[[Vec3; 3]],
        hits: &mut [Vec<Hit>; LANES],
        counters: &mut C,
    ) {
        self.all_packet_w::<Avx2, Avx8, C>(rays, lr, lanes, tris, hits, counters)
    }

    #[inline(always)]
    fn all_packet_w<W: LeafTest, L: Lanes, C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        tris: &[[Vec3; 3]],
        hits: &mut [Vec<Hit>; LANES],
        counters: &mut C,
    ) {
        let p = Packet::new(&self.tree.bounds, rays, lanes);
        let mut t_end = lr.t_max;
        let mut leaf = AllPacket::<W> { accel: self, rays: lr, tris, hits, width: PhantomData };
        let mut unused = [NO_LEAF; LANES];
        traverse_packet::<false, L, C, _>(&self.nodes, &p, &mut t_end, counters, &mut leaf, &mut unused);
    }
}

/// Packets (see [`super::packet`]): rays grouped by direction signs, each group of two or more walking
/// the tree together; a lone ray walks alone.
impl TriangleAccel {
    /// [`Self::closest_hit_leaf`] of up to [`LANES`] rays, traced as packets of rays with equal
    /// direction signs: the same answers and start leaves, ray for ray, as the single walk's.
    /// Pays on coherent rays (a camera's neighbouring pixels), costs on incoherent ones.
    pub fn closest_hits_packet<C: Counters>(
        &self,
        rays: &[Ray],
        counters: &mut C,
    ) -> [(Option<Hit>, StartLeaf); LANES] {
        self.ropes();
        self.closest_packets::<true, C>(rays, counters)
    }

    /// [`Self::closest_hit`] of up to [`LANES`] rays as packets (see [`Self::closest_hits_packet`]);
    /// the start leaves are left at [`StartLeaf::NONE`].
    pub fn closest_hits_packet_untracked<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> [Option<Hit>; LANES] {
        self.closest_packets::<false, C>(rays, counters).map(|h| h.0)
    }

    #[inline(always)]
    fn closest_packets<const TRACK: bool, C: Counters>(
        &self,
        rays: &[Ray],
        counters: &mut C,
    ) -> [(Option<Hit>, StartLeaf); LANES] {
        assert!(rays.len() <= LANES, "at most {LANES} rays per packet");
        let mut out = [(None, StartLeaf::NONE); LANES];
        let lane_rays = LaneRays::new(rays);
        for_sign_groups(rays, |lanes| {
            let i = lanes.trailing_zeros() as usize;
            if lanes.count_ones() > 1 {
                self.closest_packet::<TRACK, C>(rays, &lane_rays, lanes, &mut out, counters);
            } else if TRACK {
                out[i] = self.closest_hit_leaf(&rays[i], counters);
            } else {
                out[i].0 = self.closest_hit(&rays[i], counters);
            }
        });
        out
    }

    /// [`Self::any_hit`] of up to [`LANES`] rays as packets (see [`Self::closest_hits_packet`]):
    /// bit i of the result is ray i's answer.
    pub fn any_hits_packet<C: Counters>(&self, rays: &[Ray], counters: &mut C) -> u32 {
        assert!(rays.len() <= LANES, "at most {LANES} rays per packet");
        let mut hits = 0;
        let lane_rays = LaneRays::new(rays);
        for_sign_groups(rays, |lanes| {
            if lanes.count_ones() == 1 {
                let i = lanes.trailing_zeros() as usize;
                hits |= (self.any_hit(&rays[i], counters) as u32) << i;
            } else {
                hits |= self.any_packet(rays, &lane_rays, lanes, counters);
            }
        });
        hits
    }

    #[inline(always)]
    fn closest_packet<const TRACK: bool, C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        out: &mut [(Option<Hit>, StartLeaf); LANES],
        counters: &mut C,
    ) {
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `set_kernel` and `new` only select a kernel whose features were detected, and
            // both AVX kernels include AVX2.
            Kernel::Avx2 | Kernel::Avx512 => unsafe {
                self.closest_packet_avx2::<TRACK, C>(rays, lr, lanes, out, counters)
            },
            _ => self.closest_packet_w::<TRACK, Sse4, Scalar8, C>(rays, lr, lanes, out, counters),
        }
    }

    #[inline(always)]
    fn any_packet<C: Counters>(&self, rays: &[Ray], lr: &LaneRays, lanes: u32, counters: &mut C) -> u32 {
        match self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `closest_packet`.
            Kernel::Avx2 | Kernel::Avx512 => unsafe { self.any_packet_avx2(rays, lr, lanes, counters) },
            _ => self.any_packet_w::<Sse4, Scalar8, C>(rays, lr, lanes, counters),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn closest_packet_avx2<const TRACK: bool, C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        out: &mut [(Option<Hit>, StartLeaf); LANES],
        counters: &mut C,
    ) {
        self.closest_packet_w::<TRACK, Avx2, Avx8, C>(rays, lr, lanes, out, counters)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn any_packet_avx2<C: Counters>(&self, rays: &[Ray], lr: &LaneRays, lanes: u32, counters: &mut C) -> u32 {
        self.any_packet_w::<Avx2, Avx8, C>(rays, lr, lanes, counters)
    }

    #[inline(always)]
    fn closest_packet_w<const TRACK: bool, W: LeafTest, L: Lanes, C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        out: &mut [(Option<Hit>, StartLeaf); LANES],
        counters: &mut C,
    ) {
        let p = Packet::new(&self.tree.bounds, rays, lanes);
        let mut t_best = lr.t_max;
        let mut leaf = ClosestPacket::<W> { accel: self, rays: lr, best: [None; LANES], width: PhantomData };
        let mut at_best = [NO_LEAF; LANES];
        traverse_packet::<TRACK, L, C, _>(&self.nodes, &p, &mut t_best, counters, &mut leaf, &mut at_best);
        let mut m = lanes;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let best = leaf.best[i];
            out[i] = (best, StartLeaf(if best.is_some() { at_best[i] } else { NO_LEAF }));
        }
    }

    #[inline(always)]
    fn any_packet_w<W: LeafTest, L: Lanes, C: Counters>(
        &self,
        rays: &[Ray],
        lr: &LaneRays,
        lanes: u32,
        counters: &mut C,
    ) -> u32 {
        let p = Packet::new(&self.tree.bounds, rays, lanes);
        let mut t_best = lr.t_max;
        let mut leaf = AnyPacket::<W> { accel: self, rays: lr, hits: 0, width: PhantomData };
        let mut unused = [NO_LEAF; LANES];
        traverse_packet::<false, L, C, _>(&self.nodes, &p, &mut t_best, counters, &mut leaf, &mut unused);
        leaf.hits
    }
}

/// Calls `f(lanes)` once per direction-sign class of `rays`, with the bits of its rays.
#[inline(always)]
fn for_sign_groups(rays: &[Ray], mut f: impl FnMut(u32)) {
    let mut signs = [0u32; LANES];
    for (s, r) in signs.iter_mut().zip(rays) {
        *s = neg_bits(r);
    }
    let mut left = (1u32 << rays.len()) - 1;
    while left != 0 {
        let s = signs[left.trailing_zeros() as usize];
        let lanes = (0..rays.len()).fold(0, |m, i| m | ((left >> i & 1 != 0 && signs[i] == s) as u32) << i);
        left &= !lanes;
        f(lanes);
    }
}

/// Each lane's constants of the single ray's leaf test, made once for all the sign groups of a call.
struct LaneRays {
    wts: [WatertightRay; LANES],
    t_min: [f32; LANES],
    t_max: [f32; LANES],
}

impl LaneRays {
    /// Lanes past `rays.len()` repeat the last ray; no packet uses them.
    #[inline(always)]
    fn new(rays: &[Ray]) -> LaneRays {
        let r = |i: usize| &rays[i.min(rays.len() - 1)];
        LaneRays {
            wts: std::array::from_fn(|i| WatertightRay::new(r(i))),
            t_min: std::array::from_fn(|i| r(i).t_min),
            t_max: std::array::from_fn(|i| r(i).t_max),
        }
    }
}

/// The closest-hit leaf test of a packet: each lane's rays through the single ray's test.
struct ClosestPacket<'a, W> {
    accel: &'a TriangleAccel,
    rays: &'a LaneRays,
    best: [Option<Hit>; LANES],
    width: PhantomData<W>,
}

impl<W: LeafTest, C: Counters> PacketLeaf<C> for &mut ClosestPacket<'_, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, mask: u32, t_best: &mut [f32; LANES], c: &mut C) -> u32 {
        let (block, stride, prims) = self.accel.leaf_block(first, count);
        let mut m = mask;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            c.tests(count);
            let (wt, t_min, tb, best) = (&self.rays.wts[i], self.rays.t_min[i], &mut t_best[i], &mut self.best[i]);
            match wt.dominant_axis() {
                0 => W::closest::<0>(wt, block, stride, prims, t_min, tb, best),
                1 => W::closest::<1>(wt, block, stride, prims, t_min, tb, best),
                _ => W::closest::<2>(wt, block, stride, prims, t_min, tb, best),
            }
        }
        0
    }
}

/// The any-hit leaf test of a packet: a lane is finished at its first hit.
struct AnyPacket<'a, W> {
    accel: &'a TriangleAccel,
    rays: &'a LaneRays,
    hits: u32,
    width: PhantomData<W>,
}

impl<W: LeafTest, C: Counters> PacketLeaf<C> for &mut AnyPacket<'_, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, mask: u32, t_best: &mut [f32; LANES], c: &mut C) -> u32 {
        let (block, stride, _) = self.accel.leaf_block(first, count);
        let mut m = mask;
        let mut done = 0;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let (wt, t_min, t_max) = (&self.rays.wts[i], self.rays.t_min[i], t_best[i]);
            let tested = match wt.dominant_axis() {
                0 => W::any::<0>(wt, block, stride, t_min, t_max),
                1 => W::any::<1>(wt, block, stride, t_min, t_max),
                _ => W::any::<2>(wt, block, stride, t_min, t_max),
            };
            c.tests(tested.map_or(count, |n| n.min(count)));
            if tested.is_some() {
                done |= 1 << i;
            }
        }
        self.hits |= done;
        done
    }
}

const NO_LEAF: u32 = u32::MAX;

/// Where a walk starts: from the root, from the root noting the leaf of the closest hit, or in a leaf.
#[derive(Clone, Copy)]
enum Walk {
    Root,
    Track,
    From(u32),
}

impl Walk {
    /// In `start`, or straight from the root when there is none (not through the ropes' fallback,
    /// which would set the ray up twice).
    #[inline(always)]
    fn from_start(start: StartLeaf) -> Walk {
        if start == StartLeaf::NONE { Walk::Root } else { Walk::From(start.0) }
    }
}

/// A leaf of a [`TriangleAccel`] to start rays in: the leaf that held a closest hit's point
/// ([`TriangleAccel::closest_hit_leaf`]). A hint: it speeds up rays leaving that point and never
/// changes an answer; it belongs to the accelerator that gave it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StartLeaf(pub u32);

impl StartLeaf {
    /// No leaf known: start from the root.
    pub const NONE: StartLeaf = StartLeaf(NO_LEAF);
}

/// The all-hits packet leaf test: every lane's hits that the tie rule owns; no lane is ever done.
struct AllPacket<'a, W> {
    accel: &'a TriangleAccel,
    rays: &'a LaneRays,
    tris: &'a [[Vec3; 3]],
    hits: &'a mut [Vec<Hit>; LANES],
    width: PhantomData<W>,
}

impl<W: LeafTest, C: Counters> PacketLeaf<C> for &mut AllPacket<'_, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, mask: u32, _: &mut [f32; LANES], c: &mut C) -> u32 {
        let (block, stride, prims) = self.accel.leaf_block(first, count);
        let mut m = mask;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            c.tests(count);
            let (wt, t_min, t_max) = (&self.rays.wts[i], self.rays.t_min[i], self.rays.t_max[i]);
            let mut keep = owned_hits(wt, prims, self.tris, &mut self.hits[i]);
            match wt.dominant_axis() {
                0 => W::each::<0>(wt, block, stride, t_min, t_max, &mut keep),
                1 => W::each::<1>(wt, block, stride, t_min, t_max, &mut keep),
                _ => W::each::<2>(wt, block, stride, t_min, t_max, &mut keep),
            }
        }
        0
    }
}

/// The callback of [`LeafTest::each`] that keeps a leaf's hits the tie rule owns. Only a hit on an
/// edge or corner needs the rule (and the triangle's corners, a cache miss): an edge function of 0
/// makes the reported u or v exactly 0, or u + v 1 within rounding.
#[inline(always)]
fn owned_hits<'a>(
    wt: &'a WatertightRay,
    prims: &'a [u32],
    tris: &'a [[Vec3; 3]],
    hits: &'a mut Vec<Hit>,
) -> impl FnMut(usize, f32, f32, f32) + 'a {
    move |lane, t, u, v| {
        let prim = prims[lane];
        let on_edge = u == 0.0 || v == 0.0 || u + v > 0.9999;
        if !on_edge || {
            let [a, b, c] = tris[prim as usize];
            wt.owns_hit(a, b, c)
        } {
            hits.push(Hit { t, prim, u, v });
        }
    }
}

/// The closest-hit leaf test: folds each leaf's hits into `best`.
struct ClosestLeaf<'a, const KZ: usize, W> {
    accel: &'a TriangleAccel,
    wt: &'a WatertightRay,
    t_min: f32,
    best: Option<Hit>,
    width: PhantomData<W>,
}

impl<const KZ: usize, W: LeafTest, C: Counters> LeafVisitor<C> for &mut ClosestLeaf<'_, KZ, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, t_best: &mut f32, c: &mut C) -> bool {
        c.tests(count);
        let (block, stride, prims) = self.accel.leaf_block(first, count);
        W::closest::<KZ>(self.wt, block, stride, prims, self.t_min, t_best, &mut self.best);
        false
    }
}

/// The any-hit leaf test: ends the walk at the first leaf with a hit.
struct AnyLeaf<'a, const KZ: usize, W> {
    accel: &'a TriangleAccel,
    wt: &'a WatertightRay,
    t_min: f32,
    t_max: f32,
    hit: bool,
    width: PhantomData<W>,
}

impl<const KZ: usize, W: LeafTest, C: Counters> LeafVisitor<C> for &mut AnyLeaf<'_, KZ, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, _: &mut f32, c: &mut C) -> bool {
        let (block, stride, _) = self.accel.leaf_block(first, count);
        match W::any::<KZ>(self.wt, block, stride, self.t_min, self.t_max) {
            Some(tested) => {
                c.tests(tested.min(count));
                self.hit = true;
                true
            }
            None => {
                c.tests(count);
                false
            }
        }
    }
}

/// The all-hits leaf test: keeps every hit the tie rule owns; never ends the walk.
struct AllLeaf<'a, const KZ: usize, W> {
    accel: &'a TriangleAccel,
    wt: &'a WatertightRay,
    tris: &'a [[Vec3; 3]],
    t_min: f32,
    t_max: f32,
    hits: &'a mut Vec<Hit>,
    width: PhantomData<W>,
}

impl<const KZ: usize, W: LeafTest, C: Counters> LeafVisitor<C> for &mut AllLeaf<'_, KZ, W> {
    #[inline(always)]
    fn leaf(&mut self, first: usize, count: usize, _: &mut f32, c: &mut C) -> bool {
        c.tests(count);
        let (block, stride, prims) = self.accel.leaf_block(first, count);
        let mut keep = owned_hits(self.wt, prims, self.tris, self.hits);
        W::each::<KZ>(self.wt, block, stride, self.t_min, self.t_max, &mut keep);
        false
    }
}

/// Folds the hits of lanes `j..` of a leaf into the closest hit so far.
#[inline(always)]
fn take_hits<const W: usize>(h: &WideHits<W>, prims: &[u32], j: usize, t_best: &mut f32, best: &mut Option<Hit>) {
    let mut mask = h.mask;
    while mask != 0 {
        let lane = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        let (t, prim) = (h.t[lane], prims[j + lane]);
        if t <= *t_best && better(t, prim, best) {
            *t_best = t;
            *best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
        }
    }
}

/// The wide walk from the root, for the rest of a ropes walk's ray.
struct WideRest<'a, W> {
    wide: &'a WideTree,
    bounds: &'a crate::geometry::Aabb,
    width: PhantomData<W>,
}

impl<W: LeafTest, C: Counters, V: LeafVisitor<C>> RestWalk<C, V> for WideRest<'_, W> {
    #[inline(always)]
    fn rest(self, ray: &Ray, t_best: &mut f32, counters: &mut C, leaf: V) {
        let mut unused = 0;
        traverse_wide::<false, C>(W::WIDE_AVX2, self.wide, self.bounds, ray, t_best, counters, leaf, &mut unused)
    }
}

/// A leaf-test width: tests a whole leaf's lane block for the closest hit or for any hit.
trait LeafTest {
    /// Whether the wide traversal steps with AVX2 under this kernel (its code runs with AVX2).
    const WIDE_AVX2: bool;
    /// Folds the leaf's hits within `[t_min, *t_best]` into `best`, lowering `t_best`.
    fn closest<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        prims: &[u32],
        t_min: f32,
        t_best: &mut f32,
        best: &mut Option<Hit>,
    );
    /// The number of lanes tested up to and including the first hit, if any hits.
    fn any<const KZ: usize>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, t_max: f32) -> Option<usize>;
    /// Calls `f(lane, t, u, v)` for every lane of the leaf hit within `[t_min, t_max]`.
    fn each<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
        f: &mut impl FnMut(usize, f32, f32, f32),
    );
}

/// Calls `f` for the hit lanes of lanes `j..` of a leaf.
#[inline(always)]
fn each_hit<const W: usize>(h: &WideHits<W>, j: usize, f: &mut impl FnMut(usize, f32, f32, f32)) {
    let mut mask = h.mask;
    while mask != 0 {
        let lane = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        f(j + lane, h.t[lane], h.u[lane], h.v[lane]);
    }
}

/// Four lanes at a time through glam.
struct Sse4;

impl LeafTest for Sse4 {
    const WIDE_AVX2: bool = false;
    #[inline(always)]
    fn closest<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        prims: &[u32],
        t_min: f32,
        t_best: &mut f32,
        best: &mut Option<Hit>,
    ) {
        let mut j = 0;
        while j < stride {
            let h = wt.intersect_block4::<KZ>(block, stride, j, t_min, *t_best);
            take_hits(&h, prims, j, t_best, best);
            j += 4;
        }
    }

    #[inline(always)]
    fn any<const KZ: usize>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, t_max: f32) -> Option<usize> {
        // Plain loops, not iterator adapters: those are not always inlined, and out of line they lose
        // the caller's target features.
        let mut j = 0;
        while j < stride {
            if wt.intersect_block4::<KZ>(block, stride, j, t_min, t_max).mask != 0 {
                return Some(j + 4);
            }
            j += 4;
        }
        None
    }

    #[inline(always)]
    fn each<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
        f: &mut impl FnMut(usize, f32, f32, f32),
    ) {
        let mut j = 0;
        while j < stride {
            each_hit(&wt.intersect_block4::<KZ>(block, stride, j, t_min, t_max), j, f);
            j += 4;
        }
    }
}

/// Eight lanes at a time with AVX2; only instantiated inside `#[target_feature(enable = "avx2")]`
/// functions, which are only called after the feature was detected.
#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl LeafTest for Avx2 {
    const WIDE_AVX2: bool = true;
    #[inline(always)]
    fn closest<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        prims: &[u32],
        t_min: f32,
        t_best: &mut f32,
        best: &mut Option<Hit>,
    ) {
        let mut j = 0;
        while j + 8 <= stride {
            // SAFETY: this is only reached from `closest_hit_avx2` / `closest_hit_avx512`, which are
            // only called once AVX2 was detected (see `Kernel::is_available`).
            let h = unsafe { wt.intersect_block8::<KZ>(block, stride, j, t_min, *t_best) };
            take_hits(&h, prims, j, t_best, best);
            j += 8;
        }
        if j < stride {
            let h = wt.intersect_block4::<KZ>(block, stride, j, t_min, *t_best);
            take_hits(&h, prims, j, t_best, best);
        }
    }

    #[inline(always)]
    fn any<const KZ: usize>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, t_max: f32) -> Option<usize> {
        let mut j = 0;
        while j + 8 <= stride {
            // SAFETY: as in `closest`: AVX2 was detected before any caller could get here.
            if unsafe { wt.intersect_block8::<KZ>(block, stride, j, t_min, t_max) }.mask != 0 {
                return Some(j + 8);
            }
            j += 8;
        }
        (j < stride && wt.intersect_block4::<KZ>(block, stride, j, t_min, t_max).mask != 0).then_some(stride)
    }

    #[inline(always)]
    fn each<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
        f: &mut impl FnMut(usize, f32, f32, f32),
    ) {
        let mut j = 0;
        while j + 8 <= stride {
            // SAFETY: as in `closest`: AVX2 was detected before any caller could get here.
            each_hit(&unsafe { wt.intersect_block8::<KZ>(block, stride, j, t_min, t_max) }, j, f);
            j += 8;
        }
        if j < stride {
            each_hit(&wt.intersect_block4::<KZ>(block, stride, j, t_min, t_max), j, f);
        }
    }
}

/// Sixteen lanes at a time with AVX-512F for leaves of more than eight triangles, else as [`Avx2`].
#[cfg(target_arch = "x86_64")]
struct Avx512;

#[cfg(target_arch = "x86_64")]
impl LeafTest for Avx512 {
    const WIDE_AVX2: bool = true;
    #[inline(always)]
    fn closest<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        prims: &[u32],
        t_min: f32,
        t_best: &mut f32,
        best: &mut Option<Hit>,
    ) {
        if stride <= 8 {
            return Avx2::closest::<KZ>(wt, block, stride, prims, t_min, t_best, best);
        }
        let mut j = 0;
        while j < stride {
            // SAFETY: only reached from `*_avx512`, called once AVX-512F was detected.
            let h = unsafe { wt.intersect_block16::<KZ>(block, stride, j, t_min, *t_best) };
            take_hits(&h, prims, j, t_best, best);
            j += 16;
        }
    }

    #[inline(always)]
    fn any<const KZ: usize>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, t_max: f32) -> Option<usize> {
        if stride <= 8 {
            return Avx2::any::<KZ>(wt, block, stride, t_min, t_max);
        }
        let mut j = 0;
        while j < stride {
            // SAFETY: only reached from `any_hit_avx512`, called once AVX-512F was detected.
            if unsafe { wt.intersect_block16::<KZ>(block, stride, j, t_min, t_max) }.mask != 0 {
                return Some(j + 16);
            }
            j += 16;
        }
        None
    }

    #[inline(always)]
    fn each<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
        f: &mut impl FnMut(usize, f32, f32, f32),
    ) {
        if stride <= 8 {
            return Avx2::each::<KZ>(wt, block, stride, t_min, t_max, f);
        }
        let mut j = 0;
        while j < stride {
            // SAFETY: only reached from `*_avx512`, called once AVX-512F was detected.
            each_hit(&unsafe { wt.intersect_block16::<KZ>(block, stride, j, t_min, t_max) }, j, f);
            j += 16;
        }
    }
}

#[inline(always)]
fn better(t: f32, prim: u32, best: &Option<Hit>) -> bool {
    match best {
        None => true,
        Some(h) => t < h.t || (t == h.t && prim < h.prim),
    }
}

/// Closest hit by testing every triangle: the reference the tree must agree with.
pub fn brute_closest_hit(tris: &[[Vec3; 3]], ray: &Ray) -> Option<Hit> {
    let wt = WatertightRay::new(ray);
    let mut best: Option<Hit> = None;
    for (p, [a, b, c]) in tris.iter().enumerate() {
        let t_max = best.map_or(ray.t_max, |h| h.t);
        if let Some((t, u, v)) = wt.intersect(*a, *b, *c, ray.t_min, t_max)
            && better(t, p as u32, &best)
        {
            best = Some(Hit { t, prim: p as u32, u, v });
        }
    }
    best
}

/// Any hit by testing every triangle.
pub fn brute_any_hit(tris: &[[Vec3; 3]], ray: &Ray) -> bool {
    let wt = WatertightRay::new(ray);
    tris.iter().any(|[a, b, c]| wt.intersect(*a, *b, *c, ray.t_min, ray.t_max).is_some())
}

/// Brute force over four-wide packs: tests every triangle like [`brute_closest_hit`] (lane-for-lane the
/// same arithmetic), about three times faster, so that verification can afford large scenes.
pub struct BruteForce {
    packs: Vec<TrianglePack>,
    len: usize,
}

impl BruteForce {
    pub fn new(tris: &[[Vec3; 3]]) -> Self {
        BruteForce { packs: tris.chunks(4).map(TrianglePack::new).collect(), len: tris.len() }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Same answer as [`brute_closest_hit`].
    pub fn closest_hit(&self, ray: &Ray) -> Option<Hit> {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.closest_axis::<0>(ray, &wt),
            1 => self.closest_axis::<1>(ray, &wt),
            _ => self.closest_axis::<2>(ray, &wt),
        }
    }

    /// Same answer as [`brute_any_hit`].
    pub fn any_hit(&self, ray: &Ray) -> bool {
        let wt = WatertightRay::new(ray);
        match wt.dominant_axis() {
            0 => self.packs.iter().any(|p| wt.intersect4_axis::<0>(p, ray.t_min, ray.t_max).mask != 0),
            1 => self.packs.iter().any(|p| wt.intersect4_axis::<1>(p, ray.t_min, ray.t_max).mask != 0),
            _ => self.packs.iter().any(|p| wt.intersect4_axis::<2>(p, ray.t_min, ray.t_max).mask != 0),
        }
    }

    /// [`Self::closest_hit`] of every ray in `rays`, the same answers, with the triangles read in
    /// cache-sized blocks shared by all the rays (a large scene's packs do not fit in cache, so one ray
    /// at a time streams them all from memory). Each ray still tests the packs in order with its own
    /// shrinking `t_max`, so its answer is bit for bit [`Self::closest_hit`]'s.
    pub fn closest_hits(&self, rays: &[Ray]) -> Vec<Option<Hit>> {
        self.closest_hits_in_blocks(rays, 2048) // 2048 packs: 288 KiB
    }

    /// [`Self::closest_hits`] with `block` packs per block.
    pub fn closest_hits_in_blocks(&self, rays: &[Ray], block: usize) -> Vec<Option<Hit>> {
        assert!(block > 0, "blocks of at least one pack");
        let wts: Vec<WatertightRay> = rays.iter().map(WatertightRay::new).collect();
        let mut best: Vec<Option<Hit>> = vec![None; rays.len()];
        let mut t_best: Vec<f32> = rays.iter().map(|r| r.t_max).collect();
        for (b, packs) in self.packs.chunks(block).enumerate() {
            let base = b * block;
            for (r, ray) in rays.iter().enumerate() {
                let (wt, best, t_best) = (&wts[r], &mut best[r], &mut t_best[r]);
                match wt.dominant_axis() {
                    0 => self.closest_in::<0>(packs, base, ray, wt, best, t_best),
                    1 => self.closest_in::<1>(packs, base, ray, wt, best, t_best),
                    _ => self.closest_in::<2>(packs, base, ray, wt, best, t_best),
                }
            }
        }
        best
    }

    #[inline]
    fn closest_in<const KZ: usize>(
        &self,
        packs: &[TrianglePack],
        base: usize,
        ray: &Ray,
        wt: &WatertightRay,
        best: &mut Option<Hit>,
        t_best: &mut f32,
    ) {
        for (k, pack) in packs.iter().enumerate() {
            let h = wt.intersect4_axis::<KZ>(pack, ray.t_min, *t_best);
            let mut mask = h.mask;
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let (t, prim) = (h.t[lane], (4 * (base + k) + lane) as u32);
                if (prim as usize) < self.len && t <= *t_best && better(t, prim, best) {
                    *t_best = t;
                    *best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
                }
            }
        }
    }

    fn closest_axis<const KZ: usize>(&self, ray: &Ray, wt: &WatertightRay) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_best = ray.t_max;
        for (k, pack) in self.packs.iter().enumerate() {
            let h = wt.intersect4_axis::<KZ>(pack, ray.t_min, t_best);
            let mut mask = h.mask;
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let (t, prim) = (h.t[lane], (4 * k + lane) as u32);
                if (prim as usize) < self.len && t <= t_best && better(t, prim, &best) {
                    t_best = t;
                    best = Some(Hit { t, prim, u: h.u[lane], v: h.v[lane] });
                }
            }
        }
        best
    }
}
