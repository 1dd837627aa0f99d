//! Ray queries over triangles: closest hit, any hit and every hit through the tree, one ray or a
//! packet, with the leaf visitors that fold a leaf's lane tests (`kernels.rs`) into the answer.
//! Brute force, the reference, is in `brute.rs`.
//!
//! `TriangleAccel` stores each leaf's triangles contiguously in leaf order as one lane block (strided
//! SoA, see [`crate::geometry::wide`]; one copy per reference), so a leaf's tests read one run of
//! memory, 4, 8 or 16 triangles at a time depending on the [`Kernel`].

use std::marker::PhantomData;
use std::sync::OnceLock;

use glam::Vec3;

pub use super::brute::{BruteForce, brute_any_hit, brute_closest_hit};
pub use super::kernels::Kernel;
#[cfg(target_arch = "x86_64")]
use super::kernels::{Avx2, Avx512};
use super::kernels::{LeafTest, Sse4};
use super::layout::{Aligned, NodeOrder, reorder, with_child_rule};
#[cfg(target_arch = "x86_64")]
use super::packet::Avx8;
use super::packet::{LANES, Lanes, Packet, PacketLeaf, Scalar8, neg_bits, traverse_packet};
use super::ropes::{BinaryRest, RestWalk, Ropes, traverse_from_with};
use super::traverse::{Counters, LeafVisitor, traverse_in, traverse_tracked};
use super::wide::{Traversal, WideTree, traverse_wide};
use crate::geometry::wide::push_lane_block;
use crate::geometry::{Hit, Ray, WatertightRay};
use crate::kdtree::node::ChildOrder;
use crate::kdtree::{KdNode, KdTree};

/// A k-d tree over triangles with the triangles laid out in leaf order, one lane block per leaf.
#[derive(Clone, Debug)]
pub struct TriangleAccel {
    tree: KdTree,
    /// The tree's nodes with each leaf's offset pointing at its first lane instead of `prim_indices`,
    /// so a leaf's triangles are one load away, as [`Paired`](crate::kdtree::node::Paired) children in the order `order`
    /// (cache-line treelets by default, see [`super::layout`]).
    nodes: Aligned<KdNode>,
    order: NodeOrder,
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
        Self::with_order(tree, tris, NodeOrder::best())
    }

    /// [`Self::new`] with the nodes laid out in `order`.
    pub fn with_order(tree: KdTree, tris: &[[Vec3; 3]], order: NodeOrder) -> Self {
        let mut lanes = Vec::new();
        let mut lane_prims = Vec::new();
        let mut nodes = tree.nodes.clone();
        for node in nodes.iter_mut().filter(|n| n.is_leaf()) {
            let prims = tree.leaf_prims(node);
            *node = KdNode::leaf(node.prim_count(), lane_prims.len() as u32);
            let t: Vec<[Vec3; 3]> = prims.iter().map(|&p| tris[p as usize]).collect();
            let stride = push_lane_block(&t, &mut lanes);
            lane_prims.extend(prims.iter().copied().chain(std::iter::repeat(u32::MAX)).take(stride));
        }
        assert!(lanes.len() < u32::MAX as usize, "lane offsets fit in a node");
        let (nodes, _) = reorder(&nodes, order);
        let mut accel = TriangleAccel {
            tree,
            nodes: Aligned::new(&nodes, KdNode::leaf(0, 0)),
            order,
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

    /// The order the accelerator's nodes are laid out in.
    pub fn node_order(&self) -> NodeOrder {
        self.order
    }

    /// Whether `start` is one this accelerator can walk from: [`StartLeaf::NONE`] (the root) or one of
    /// its leaves. A start from elsewhere (another tree, a caller's garbage) must be refused before a
    /// `*_from` query, which trusts it; the C API checks every start with this.
    pub fn is_start_leaf(&self, start: StartLeaf) -> bool {
        start == StartLeaf::NONE || self.nodes.as_slice().get(start.0 as usize).is_some_and(|n| n.is_leaf())
    }

    /// The leaves a walk can start in ([`StartLeaf`]s: every non-empty leaf of the accelerator).
    pub fn start_leaves(&self) -> Vec<StartLeaf> {
        let nodes = self.nodes.as_slice();
        let mut out = Vec::new();
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = nodes[i];
            if n.is_leaf() {
                out.push(StartLeaf(i as u32));
            } else {
                let (b, a) = self.children(i, &n);
                stack.extend([a, b]);
            }
        }
        out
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
        self.wide.get_or_init(|| with_child_rule!(self.order, O => WideTree::new_in::<O>(self.nodes.as_slice())))
    }

    /// Bytes of the tree plus the nodes and packed triangles, and the ropes and wide nodes once made.
    pub fn memory_bytes(&self) -> usize {
        self.tree.memory_bytes()
            + self.lanes.len() * 4
            + self.lane_prims.len() * 4
            + self.ropes.get().map_or(0, Ropes::memory_bytes)
            + std::mem::size_of_val(self.nodes.as_slice())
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
        match self.traversal {
            Traversal::Binary => {}
            Traversal::Wide => return self.traverse_wide::<TRACKS, W, C, V>(ray, walk, t_best, counters, leaf),
        }
        with_child_rule!(self.order, O => self.traverse_binary::<TRACKS, O, C, V>(ray, walk, t_best, counters, leaf))
    }

    /// [`Self::traverse`] over the binary nodes, ordered as `O` says.
    #[inline(always)]
    fn traverse_binary<const TRACKS: bool, O: ChildOrder, C: Counters, V: LeafVisitor<C>>(
        &self,
        ray: &Ray,
        walk: Walk,
        t_best: &mut f32,
        counters: &mut C,
        leaf: V,
    ) -> u32 {
        let mut at_best = NO_LEAF;
        let (nodes, bounds) = (self.nodes.as_slice(), &self.tree.bounds);
        match walk {
            Walk::Root => traverse_in::<O, C>(nodes, bounds, ray, t_best, counters, leaf),
            // Any-hit queries only walk from the root or from a start (`any_hit`, `any_hit_from`).
            Walk::Track if !TRACKS => unreachable!("a tracking walk of an any-hit query"),
            Walk::Track => traverse_tracked::<true, O, C>(nodes, bounds, ray, t_best, counters, leaf, &mut at_best),
            Walk::From(start) => {
                let rest = BinaryRest::<O> { nodes, bounds, order: PhantomData };
                traverse_from_with::<O, C, V>(nodes, self.ropes(), bounds, ray, start, t_best, counters, leaf, rest)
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
                let (nodes, cells) = (self.nodes.as_slice(), self.ropes());
                with_child_rule!(self.order, O => traverse_from_with::<O, C, V>(
                    nodes, cells, bounds, ray, start, t_best, counters, leaf, rest,
                ))
            }
        }
        at_best
    }

    /// The nodes the walks use: the tree's, with each leaf's offset pointing at its first lane.
    pub(crate) fn lane_nodes(&self) -> &[KdNode] {
        self.nodes.as_slice()
    }

    /// The ropes, made on first use (48 bytes per node): only rays started in a leaf need them.
    pub fn ropes(&self) -> &Ropes {
        self.ropes.get_or_init(
            || with_child_rule!(self.order, O => Ropes::new_in::<O>(self.nodes.as_slice(), &self.tree.bounds)),
        )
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
        self.packet_walk::<false, L, C, _>(&p, &mut t_end, counters, &mut leaf, &mut unused);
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
        self.packet_walk::<TRACK, L, C, _>(&p, &mut t_best, counters, &mut leaf, &mut at_best);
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
        self.packet_walk::<false, L, C, _>(&p, &mut t_best, counters, &mut leaf, &mut unused);
        leaf.hits
    }
}

impl TriangleAccel {
    /// [`traverse_packet`] over the accelerator's nodes, in their order.
    #[inline(always)]
    fn packet_walk<const TRACK: bool, L: Lanes, C: Counters, V: PacketLeaf<C>>(
        &self,
        p: &Packet,
        t_best: &mut [f32; LANES],
        counters: &mut C,
        leaf: V,
        at_best: &mut [u32; LANES],
    ) {
        let nodes = self.nodes.as_slice();
        with_child_rule!(self.order, O => traverse_packet::<TRACK, O, L, C, V>(nodes, p, t_best, counters, leaf, at_best))
    }

    /// The child rule of the accelerator's nodes: (below, above) of inner node `n` at `i`.
    pub(crate) fn children(&self, i: usize, n: &KdNode) -> (usize, usize) {
        with_child_rule!(self.order, O => O::children(i, n))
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
