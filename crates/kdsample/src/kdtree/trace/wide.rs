//! Wide k-d nodes: the finished binary tree collapsed into treelets of three levels (up to seven
//! split planes, eight cells) of 128 bytes each, stepped in one go (eight lanes with AVX2, or a
//! portable scalar loop over the same node).
//!
//! Exactness: a treelet step reproduces the binary traversal's per-node decisions (`traverse.rs`)
//! level by level: the same plane distance `(split - o) * inv`, the same `tol` slack, the same
//! clipped child ranges (near child `[tmin, min(t + tol, tmax)]`, far child `[max(t - tol, tmin),
//! tmax]`, both whole for a NaN distance), the same skipped empty children, and the cells the ray
//! passes are pushed in the binary walk's front-to-back order (each plane's near side first, by the
//! direction's sign on its axis). So the wide walk visits the binary walk's leaves with the binary
//! walk's ranges, in its order; it only checks more of them against the closest hit so far.
//!
//! A binary leaf (or empty child) above the treelet's third level is padded with NaN planes, whose
//! distance is NaN: both children visited with the whole range, exactly as if there were no plane;
//! the leaf sits in the below child, the above child is empty.

use std::mem::MaybeUninit;

use super::traverse::{Counters, LeafVisitor, RaySetup};
use crate::geometry::{Aabb, Ray};
use crate::kdtree::KdNode;
use crate::kdtree::node::{ChildOrder, Paired};

/// A cell that holds a leaf: the low bits index [`WideTree::leaves`].
const LEAF_BIT: u32 = 1 << 31;
/// An empty cell (an empty leaf, or padding): never visited.
const EMPTY: u32 = u32::MAX;

/// Which node layout the traversal walks. Both answer bit for bit alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Traversal {
    /// One 8-byte node per step (`traverse.rs`): the reference.
    Binary,
    /// Three levels per step (this file), collapsed from the binary tree on first use.
    Wide,
}

impl Traversal {
    pub const ALL: [Traversal; 2] = [Traversal::Binary, Traversal::Wide];

    /// The default: `$KDSAMPLE_TRAVERSAL` (`binary`, `wide`) when set, else binary (see docs/WIDE.md
    /// for the measurements).
    pub fn best() -> Traversal {
        match std::env::var("KDSAMPLE_TRAVERSAL").as_deref() {
            Ok("wide") => Traversal::Wide,
            _ => Traversal::Binary,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Traversal::Binary => "binary",
            Traversal::Wide => "wide",
        }
    }
}

/// One treelet. Planes in heap order (slot 0 the top plane, 1 and 2 its below and above children,
/// 3..6 theirs); cell `c` = `4 c0 + 2 c1 + c2` with `cL` = 1 for the above side at level `L`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct WideNode {
    /// Split positions of slots 0..6 (NaN for padding; lane 7 unused).
    split: [f32; 8],
    /// Split axes (0 for padding and lane 7).
    axis: [u32; 8],
    /// Each cell: a wide node's index, `LEAF_BIT | leaf index`, or `EMPTY`.
    child: [u32; 8],
    /// Per direction-sign bits (`RaySetup::neg_bits`): the cells back to front, four bits each.
    order: [u32; 8],
}

const _: () = assert!(std::mem::size_of::<WideNode>() == 128);

/// A leaf reached through a wide node: its first lane, triangle count and binary node index (for
/// start leaves and ropes).
#[derive(Clone, Copy, Debug)]
struct WideLeaf {
    first: u32,
    count: u32,
    node: u32,
}

/// The wide form of a tree: node 0 is the root treelet.
#[derive(Clone, Debug)]
pub struct WideTree {
    nodes: Vec<WideNode>,
    leaves: Vec<WideLeaf>,
}

/// Heap slot of the plane at level `l` on cell `c`'s path.
#[inline(always)]
const fn plane_slot(l: usize, c: usize) -> usize {
    match l {
        0 => 0,
        1 => 1 + (c >> 2),
        _ => 3 + (c >> 1),
    }
}

/// Cell `c`'s side (1 = above) at level `l`.
#[inline(always)]
const fn side(l: usize, c: usize) -> usize {
    (c >> (2 - l)) & 1
}

#[derive(Clone, Copy)]
enum Entry {
    Node(usize),
    Empty,
}

impl WideTree {
    /// Collapses the binary tree `nodes` ([`Paired`] children, leaves holding lane offsets, as
    /// `TriangleAccel` keeps them).
    pub fn new(nodes: &[KdNode]) -> Self {
        Self::new_in::<Paired>(nodes)
    }

    /// [`Self::new`] for nodes whose children sit as `O` says.
    pub(crate) fn new_in<O: ChildOrder>(nodes: &[KdNode]) -> Self {
        let mut t = WideTree { nodes: Vec::new(), leaves: Vec::new() };
        if !nodes.is_empty() {
            t.collapse::<O>(nodes, 0);
        }
        t
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<WideNode>() + self.leaves.len() * std::mem::size_of::<WideLeaf>()
    }

    /// Number of wide nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether there are no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    fn collapse<O: ChildOrder>(&mut self, bin: &[KdNode], root: usize) -> u32 {
        let w = self.nodes.len();
        let mut node = WideNode { split: [f32::NAN; 8], axis: [0; 8], child: [EMPTY; 8], order: [0; 8] };
        self.nodes.push(node);
        let mut inner = Vec::new();
        self.fill::<O>(bin, &mut node, &mut inner, 0, Entry::Node(root));
        for (c, b) in inner {
            node.child[c] = self.collapse::<O>(bin, b);
        }
        for nb in 0..8 {
            // A cell's position front to back: its far bits, top level first.
            let mut btf = [0usize; 8];
            for c in 0..8 {
                let mut pos = 0;
                for l in 0..3 {
                    let far = side(l, c) ^ ((nb >> node.axis[plane_slot(l, c)]) & 1);
                    pos |= far << (2 - l);
                }
                btf[7 - pos] = c;
            }
            node.order[nb] = btf.iter().enumerate().fold(0, |o, (k, &c)| o | (c as u32) << (4 * k));
        }
        self.nodes[w] = node;
        w as u32
    }

    fn fill<O: ChildOrder>(
        &mut self,
        bin: &[KdNode],
        node: &mut WideNode,
        inner: &mut Vec<(usize, usize)>,
        slot: usize,
        e: Entry,
    ) {
        if slot >= 7 {
            let c = slot - 7;
            node.child[c] = match e {
                Entry::Empty => EMPTY,
                Entry::Node(b) if bin[b].is_leaf() => {
                    let n = bin[b];
                    if n.prim_count() == 0 {
                        EMPTY
                    } else {
                        self.leaves.push(WideLeaf { first: n.prim_offset(), count: n.prim_count(), node: b as u32 });
                        LEAF_BIT | (self.leaves.len() - 1) as u32
                    }
                }
                Entry::Node(b) => {
                    inner.push((c, b));
                    EMPTY // set once collapsed
                }
            };
            return;
        }
        match e {
            Entry::Node(b) if !bin[b].is_leaf() => {
                let n = bin[b];
                node.split[slot] = n.split();
                node.axis[slot] = n.axis() as u32;
                let (bi, ai) = O::children(b, &n);
                let below = if n.below_empty() { Entry::Empty } else { Entry::Node(bi) };
                let above = if n.above_empty() { Entry::Empty } else { Entry::Node(ai) };
                self.fill::<O>(bin, node, inner, 2 * slot + 1, below);
                self.fill::<O>(bin, node, inner, 2 * slot + 2, above);
            }
            _ => {
                // Padding: a NaN plane passes the whole range to both sides; the leaf goes below.
                self.fill::<O>(bin, node, inner, 2 * slot + 1, e);
                self.fill::<O>(bin, node, inner, 2 * slot + 2, Entry::Empty);
            }
        }
    }
}

/// Most cells a walk can hold: seven per wide level (the binary depth limit 62 makes at most 21
/// wide levels), plus a vector's slack.
const CAP: usize = 160;

/// The wide walk's stack, structure of arrays so that a step stores its cells with three vector
/// stores. Left uninitialised (see `traverse.rs`'s stack).
struct Stack {
    node: [MaybeUninit<u32>; CAP],
    lo: [MaybeUninit<f32>; CAP],
    hi: [MaybeUninit<f32>; CAP],
}

impl Stack {
    #[inline(always)]
    fn new() -> Self {
        Stack { node: [MaybeUninit::uninit(); CAP], lo: [MaybeUninit::uninit(); CAP], hi: [MaybeUninit::uninit(); CAP] }
    }

    #[inline(always)]
    fn set(&mut self, i: usize, node: u32, lo: f32, hi: f32) {
        self.node[i] = MaybeUninit::new(node);
        self.lo[i] = MaybeUninit::new(lo);
        self.hi[i] = MaybeUninit::new(hi);
    }

    #[inline(always)]
    fn get(&self, i: usize) -> (u32, f32, f32) {
        // SAFETY: the walk only reads slots below `sp`, each written (by `set` or a step's vector
        // stores) since the walk began.
        unsafe { (self.node[i].assume_init(), self.lo[i].assume_init(), self.hi[i].assume_init()) }
    }
}

/// For each 8-bit mask, the indices of its set bits in ascending order, four bits each.
const PACK: [u32; 256] = {
    let mut t = [0u32; 256];
    let mut m = 0;
    while m < 256 {
        let (mut k, mut b) = (0, 0);
        while b < 8 {
            if m & (1 << b) != 0 {
                t[m] |= (b as u32) << (4 * k);
                k += 1;
            }
            b += 1;
        }
        m += 1;
    }
    t
};

/// One treelet step, portable: pushes the cells the ray passes (back to front) at `sp` and returns
/// how many.
#[inline(always)]
fn step_scalar(n: &WideNode, s: &RaySetup, tmin: f32, tmax: f32, stack: &mut Stack, sp: usize) -> usize {
    let mut t = [0f32; 7];
    for (i, t) in t.iter_mut().enumerate() {
        let a = n.axis[i] as usize;
        *t = (n.split[i] - s.origin[a]) * s.inv[a];
    }
    let mut lo = [tmin; 8];
    let mut hi = [tmax; 8];
    let mut active = [true; 8];
    for c in 0..8 {
        for l in 0..3 {
            let p = plane_slot(l, c);
            let ts = t[p];
            let far = side(l, c) as u32 ^ ((s.neg_bits >> n.axis[p]) & 1) != 0;
            let (cl, ch) = (lo[c], hi[c]);
            if far {
                if ts > ch + s.tol {
                    active[c] = false; // the cell ends before the plane
                }
                lo[c] = max_or_second(ts - s.tol, cl);
            } else {
                if ts < cl - s.tol {
                    active[c] = false; // the cell starts past the plane
                }
                hi[c] = min_or_second(ts + s.tol, ch);
            }
        }
        active[c] &= n.child[c] != EMPTY;
    }
    assert!(sp + 8 <= CAP, "wide traversal stack overflow");
    let perm = n.order[s.neg_bits as usize];
    let mut count = 0;
    for k in 0..8 {
        let c = ((perm >> (4 * k)) & 7) as usize;
        if active[c] {
            stack.set(sp + count, n.child[c], lo[c], hi[c]);
            count += 1;
        }
    }
    count
}

/// The ray's constants in vector registers for [`step_avx2`].
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct RayVec {
    origin: std::arch::x86_64::__m256,
    inv: std::arch::x86_64::__m256,
    neg: std::arch::x86_64::__m256i,
    tol: std::arch::x86_64::__m256,
}

#[cfg(target_arch = "x86_64")]
impl RayVec {
    /// # Safety
    /// The CPU must support AVX2 (call only from `#[target_feature(enable = "avx2")]` code).
    #[inline(always)]
    unsafe fn new(s: &RaySetup) -> Self {
        use std::arch::x86_64::*;
        let [ox, oy, oz] = s.origin;
        let [ix, iy, iz] = s.inv;
        let n = |a: usize| -(((s.neg_bits >> a) & 1) as i32);
        // SAFETY: AVX is implied by the caller's AVX2.
        unsafe {
            RayVec {
                origin: _mm256_setr_ps(ox, oy, oz, 0.0, 0.0, 0.0, 0.0, 0.0),
                inv: _mm256_setr_ps(ix, iy, iz, 1.0, 1.0, 1.0, 1.0, 1.0),
                neg: _mm256_setr_epi32(n(0), n(1), n(2), 0, 0, 0, 0, 0),
                tol: _mm256_set1_ps(s.tol),
            }
        }
    }
}

/// One treelet step with AVX2: the seven plane distances at once, the three levels' ranges in
/// registers, the cells ordered back to front and packed with a permutation. Same answers as
/// [`step_scalar`], lane for lane the same arithmetic.
///
/// # Safety
/// The CPU must support AVX2 (call only from `#[target_feature(enable = "avx2")]` code).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn step_avx2(
    n: &WideNode,
    r: &RayVec,
    neg_bits: u32,
    tmin: f32,
    tmax: f32,
    stack: &mut Stack,
    sp: usize,
) -> (usize, (u32, f32, f32)) {
    use std::arch::x86_64::*;
    // SAFETY: AVX2 per the caller; the loads read the node's own aligned 32-byte arrays; the stores
    // write slots `sp..sp + 8` of the stack arrays, in bounds by the assert.
    unsafe {
        let split = _mm256_load_ps(n.split.as_ptr());
        let axis = _mm256_load_si256(n.axis.as_ptr().cast());
        let o = _mm256_permutevar8x32_ps(r.origin, axis);
        let iv = _mm256_permutevar8x32_ps(r.inv, axis);
        let t = _mm256_mul_ps(_mm256_sub_ps(split, o), iv);
        let negp = _mm256_permutevar8x32_epi32(r.neg, axis);
        let tol = r.tol;
        let mut lo = _mm256_set1_ps(tmin);
        let mut hi = _mm256_set1_ps(tmax);
        let mut cut = _mm256_setzero_ps();
        macro_rules! level {
            ($idx:expr, $side:expr) => {{
                let idx = $idx;
                let ts = _mm256_permutevar8x32_ps(t, idx);
                let far = _mm256_castsi256_ps(_mm256_xor_si256($side, _mm256_permutevar8x32_epi32(negp, idx)));
                let near_hi = _mm256_min_ps(_mm256_add_ps(ts, tol), hi);
                let far_lo = _mm256_max_ps(_mm256_sub_ps(ts, tol), lo);
                let cut_near = _mm256_cmp_ps::<_CMP_LT_OQ>(ts, _mm256_sub_ps(lo, tol));
                let cut_far = _mm256_cmp_ps::<_CMP_GT_OQ>(ts, _mm256_add_ps(hi, tol));
                cut = _mm256_or_ps(cut, _mm256_blendv_ps(cut_near, cut_far, far));
                lo = _mm256_blendv_ps(lo, far_lo, far);
                hi = _mm256_blendv_ps(near_hi, hi, far);
            }};
        }
        level!(_mm256_setzero_si256(), _mm256_setr_epi32(0, 0, 0, 0, -1, -1, -1, -1));
        level!(_mm256_setr_epi32(1, 1, 1, 1, 2, 2, 2, 2), _mm256_setr_epi32(0, 0, -1, -1, 0, 0, -1, -1));
        level!(_mm256_setr_epi32(3, 3, 4, 4, 5, 5, 6, 6), _mm256_setr_epi32(0, -1, 0, -1, 0, -1, 0, -1));
        let child = _mm256_load_si256(n.child.as_ptr().cast());
        let empty = _mm256_castsi256_ps(_mm256_cmpeq_epi32(child, _mm256_set1_epi32(-1)));
        let skip = _mm256_or_ps(cut, empty);
        let shifts = _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28);
        let order = n.order[neg_bits as usize];
        let perm = _mm256_srlv_epi32(_mm256_set1_epi32(order as i32), shifts);
        let m = !_mm256_movemask_ps(_mm256_permutevar8x32_ps(skip, perm)) as usize & 0xff;
        let count = m.count_ones() as usize;
        if count == 0 {
            return (0, (0, 0.0, 0.0));
        }
        if count > 1 {
            // The cells but the nearest go on the stack, back to front: packed with a permutation.
            let pack = _mm256_srlv_epi32(_mm256_set1_epi32(PACK[m] as i32), shifts);
            let idx = _mm256_permutevar8x32_epi32(perm, pack);
            assert!(sp + 8 <= CAP, "wide traversal stack overflow");
            _mm256_storeu_si256(stack.node.as_mut_ptr().add(sp).cast(), _mm256_permutevar8x32_epi32(child, idx));
            _mm256_storeu_ps(stack.lo.as_mut_ptr().add(sp).cast(), _mm256_permutevar8x32_ps(lo, idx));
            _mm256_storeu_ps(stack.hi.as_mut_ptr().add(sp).cast(), _mm256_permutevar8x32_ps(hi, idx));
        }
        // The nearest cell (the highest bit of `m`), picked by branches: the predictor then fetches
        // the next node while the step's arithmetic is still being checked, as the binary walk's
        // branches do. Each arm carries an empty `asm!` so that the compiler keeps the branches
        // instead of computing the index (which the next node's load would wait on). Measured
        // against reading the nearest cell back from the stack: 1.52x (dragon primary rays).
        macro_rules! pick {
            ($k:literal) => {{
                std::arch::asm!(concat!("/* wide pick ", $k, " */"), options(nomem, nostack, preserves_flags));
                (order >> (4 * $k)) & 7
            }};
        }
        let cell = if m & 0xf0 != 0 {
            if m & 0xc0 != 0 {
                if m & 0x80 != 0 { pick!(7) } else { pick!(6) }
            } else if m & 0x20 != 0 {
                pick!(5)
            } else {
                pick!(4)
            }
        } else if m & 0x0c != 0 {
            if m & 0x08 != 0 { pick!(3) } else { pick!(2) }
        } else if m & 0x02 != 0 {
            pick!(1)
        } else {
            pick!(0)
        };
        let lane = _mm256_set1_epi32(cell as i32);
        let next_lo = _mm256_cvtss_f32(_mm256_permutevar8x32_ps(lo, lane));
        let next_hi = _mm256_cvtss_f32(_mm256_permutevar8x32_ps(hi, lane));
        (count, (n.child[cell as usize], next_lo, next_hi))
    }
}

/// Visits the leaves of the wide tree `w` (root cell `bounds`) that the ray passes through, front
/// to back, as [`super::traverse::traverse_tracked`] does on the binary tree it was collapsed from
/// (the same leaves' hits, the same tracked leaf's role: `*leaf_at_best` is a binary node index).
/// `avx2` (a constant at every call) steps with eight lanes: only inside `#[target_feature(enable =
/// "avx2")]` code on a CPU that has it.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the binary walk's inputs
pub(crate) fn traverse_wide<const TRACK: bool, C: Counters>(
    avx2: bool,
    w: &WideTree,
    bounds: &Aabb,
    ray: &Ray,
    t_best: &mut f32,
    counters: &mut C,
    mut leaf: impl LeafVisitor<C>,
    leaf_at_best: &mut u32,
) {
    let Some(s) = RaySetup::new(bounds, ray) else { return };
    if w.nodes.is_empty() {
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = avx2;
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `avx2` is only set by callers inside AVX2 code (see the doc).
    let rv = if avx2 { Some(unsafe { RayVec::new(&s) }) } else { None };
    let tol = s.tol;
    let mut stack = Stack::new();
    let mut sp = 0;
    let (mut node, mut tmin, mut tmax) = (0u32, s.t0, s.t1);
    loop {
        counters.node();
        if node & LEAF_BIT != 0 {
            let l = w.leaves[(node & !LEAF_BIT) as usize];
            if leaf.leaf(l.first as usize, l.count as usize, t_best, counters) {
                return;
            }
            if TRACK && *t_best >= tmin - tol && *t_best <= tmax + tol {
                *leaf_at_best = l.node;
            }
        } else {
            let n = &w.nodes[node as usize];
            #[cfg(target_arch = "x86_64")]
            let count = match rv {
                Some(rv) => {
                    // SAFETY: as for `rv`.
                    let (count, next) = unsafe { step_avx2(n, &rv, s.neg_bits, tmin, tmax, &mut stack, sp) };
                    if count > 0 {
                        sp += count - 1;
                        (node, tmin, tmax) = next;
                        continue;
                    }
                    count
                }
                None => step_scalar(n, &s, tmin, tmax, &mut stack, sp),
            };
            #[cfg(not(target_arch = "x86_64"))]
            let count = step_scalar(n, &s, tmin, tmax, &mut stack, sp);
            if count > 0 {
                // The nearest cell is the last pushed: go on with it without a check, as the binary
                // walk descends into its near child.
                sp += count - 1;
                (node, tmin, tmax) = stack.get(sp);
                continue;
            }
        }
        // Pop the next cell that starts within the closest hit so far.
        loop {
            if sp == 0 {
                return;
            }
            sp -= 1;
            (node, tmin, tmax) = stack.get(sp);
            if tmin <= *t_best {
                break;
            }
        }
    }
}

/// `max(a, b)`, or `b` when either is NaN (as `traverse.rs`'s, and as `maxps`).
#[inline(always)]
fn max_or_second(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `min(a, b)`, or `b` when either is NaN (as `minps`).
#[inline(always)]
fn min_or_second(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pack_lists_set_bits() {
        assert_eq!(PACK[0b1010_0110], 1 | 2 << 4 | 5 << 8 | 7 << 12);
        assert_eq!(PACK[0xff], 0x7654_3210);
    }

    #[test]
    fn a_single_leaf_is_padded_into_cell_zero() {
        let w = WideTree::new(&[KdNode::leaf(3, 5)]);
        assert_eq!(w.nodes.len(), 1);
        assert_eq!(w.nodes[0].child, [LEAF_BIT, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY]);
        assert!(w.nodes[0].split[..7].iter().all(|s| s.is_nan()));
        assert_eq!((w.leaves[0].first, w.leaves[0].count, w.leaves[0].node), (5, 3, 0));
    }

    #[test]
    fn order_is_front_to_back_per_sign() {
        // Three planes on x, y, z at the top three levels: with all signs positive the order front to
        // back is cell 0..7, so back to front 7..0; a negative x sign swaps the top level.
        let mut nodes = vec![KdNode::leaf(1, 0); 15];
        // Heap slots to a depth-first binary tree: build node by node.
        let mut i = 0;
        fn build(nodes: &mut [KdNode], i: &mut usize, depth: usize) {
            let me = *i;
            *i += 1;
            if depth == 3 {
                nodes[me] = KdNode::leaf(1, me as u32);
                return;
            }
            build(nodes, i, depth + 1);
            let above = *i;
            build(nodes, i, depth + 1);
            nodes[me] = KdNode::inner(depth, 0.5, above as u32, false);
        }
        build(&mut nodes, &mut i, 0);
        let (nodes, _) = super::super::layout::reorder(&nodes, super::super::layout::NodeOrder::Treelets);
        let w = WideTree::new(&nodes);
        assert_eq!(w.nodes.len(), 1);
        assert_eq!(w.nodes[0].order[0], 0x0123_4567);
        assert_eq!(w.nodes[0].order[1], 0x4567_0123);
    }
}
