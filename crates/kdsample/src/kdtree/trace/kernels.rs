//! The leaf tests: a leaf's whole lane block tested for the closest hit, for any hit, or for every
//! hit, four, eight or sixteen lanes at a time (the [`Kernel`]); all answer bit for bit alike.

use crate::geometry::wide::WideHits;
use crate::geometry::{Hit, WatertightRay};

/// Which leaf-test width a `TriangleAccel` uses. All answer bit for bit alike; they differ in speed.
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

    /// The kernel `TriangleAccel::new` selects: `$KDSAMPLE_KERNEL` (`sse4`, `avx2`, `avx512`) when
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

/// Folds the hits of lanes `j..` of a leaf into the closest hit so far.
#[inline(always)]
pub(crate) fn take_hits<const W: usize>(
    h: &WideHits<W>,
    prims: &[u32],
    j: usize,
    t_best: &mut f32,
    best: &mut Option<Hit>,
) {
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

/// What a leaf test does with each group of lanes it tested: the one place the closest-hit,
/// any-hit and every-hit queries differ, so that each width's loop is written once.
pub(crate) trait Fold {
    /// The far end of the interval the next group is tested in (the closest hit shrinks it).
    fn t_max(&self) -> f32;
    /// Takes the hits of the group starting at lane `j`; `true` ends the leaf's test.
    fn take<const W: usize>(&mut self, h: &WideHits<W>, j: usize) -> bool;
}

/// The closest hit: every group tested up to the closest hit so far.
struct Closest<'a> {
    prims: &'a [u32],
    t_best: &'a mut f32,
    best: &'a mut Option<Hit>,
}

impl Fold for Closest<'_> {
    #[inline(always)]
    fn t_max(&self) -> f32 {
        *self.t_best
    }
    #[inline(always)]
    fn take<const W: usize>(&mut self, h: &WideHits<W>, j: usize) -> bool {
        take_hits(h, self.prims, j, self.t_best, self.best);
        false
    }
}

/// Any hit: stops at the first group that hits, remembering how many lanes were tested.
struct First {
    t_max: f32,
    stride: usize,
    tested: Option<usize>,
}

impl Fold for First {
    #[inline(always)]
    fn t_max(&self) -> f32 {
        self.t_max
    }
    #[inline(always)]
    fn take<const W: usize>(&mut self, h: &WideHits<W>, j: usize) -> bool {
        let hit = h.mask != 0;
        if hit {
            self.tested = Some((j + W).min(self.stride));
        }
        hit
    }
}

/// Every hit, handed to `f(lane, t, u, v)`.
struct Each<'a, F> {
    t_max: f32,
    f: &'a mut F,
}

impl<F: FnMut(usize, f32, f32, f32)> Fold for Each<'_, F> {
    #[inline(always)]
    fn t_max(&self) -> f32 {
        self.t_max
    }
    #[inline(always)]
    fn take<const W: usize>(&mut self, h: &WideHits<W>, j: usize) -> bool {
        let mut mask = h.mask;
        while mask != 0 {
            let lane = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            (self.f)(j + lane, h.t[lane], h.u[lane], h.v[lane]);
        }
        false
    }
}

/// A leaf-test width: how a leaf's lane block is cut into groups of lanes tested at once. The
/// queries over it (closest, any, every hit) are written once, as [`Fold`]s.
pub(crate) trait LeafTest {
    /// Whether the wide traversal steps with AVX2 under this kernel (its code runs with AVX2).
    const WIDE_AVX2: bool;

    /// Tests the leaf's lanes group by group, in order, each group within `[t_min, fold.t_max()]`,
    /// handing its hits to `fold` until `fold` says stop. Plain loops, not iterator adapters: those
    /// are not always inlined, and out of line they lose the caller's target features.
    fn fold<const KZ: usize, F: Fold>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, fold: &mut F);

    /// Folds the leaf's hits within `[t_min, *t_best]` into `best`, lowering `t_best`.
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
        Self::fold::<KZ, _>(wt, block, stride, t_min, &mut Closest { prims, t_best, best });
    }

    /// The number of lanes tested up to and including the first hit, if any hits.
    #[inline(always)]
    fn any<const KZ: usize>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, t_max: f32) -> Option<usize> {
        let mut first = First { t_max, stride, tested: None };
        Self::fold::<KZ, _>(wt, block, stride, t_min, &mut first);
        first.tested
    }

    /// Calls `f(lane, t, u, v)` for every lane of the leaf hit within `[t_min, t_max]`.
    #[inline(always)]
    fn each<const KZ: usize>(
        wt: &WatertightRay,
        block: &[f32],
        stride: usize,
        t_min: f32,
        t_max: f32,
        f: &mut impl FnMut(usize, f32, f32, f32),
    ) {
        Self::fold::<KZ, _>(wt, block, stride, t_min, &mut Each { t_max, f });
    }
}

/// Four lanes at a time through glam.
pub(crate) struct Sse4;

impl LeafTest for Sse4 {
    const WIDE_AVX2: bool = false;
    #[inline(always)]
    fn fold<const KZ: usize, F: Fold>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, fold: &mut F) {
        let mut j = 0;
        while j < stride {
            if fold.take(&wt.intersect_block4::<KZ>(block, stride, j, t_min, fold.t_max()), j) {
                return;
            }
            j += 4;
        }
    }
}

/// Eight lanes at a time with AVX2, four for a leaf's last four; only instantiated inside
/// `#[target_feature(enable = "avx2")]` functions, which are only called after the feature was detected.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl LeafTest for Avx2 {
    const WIDE_AVX2: bool = true;
    #[inline(always)]
    fn fold<const KZ: usize, F: Fold>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, fold: &mut F) {
        let mut j = 0;
        while j + 8 <= stride {
            // SAFETY: this is only reached from the `*_avx2` / `*_avx512` entry points, which are
            // only called once AVX2 was detected (see `Kernel::is_available`).
            let h = unsafe { wt.intersect_block8::<KZ>(block, stride, j, t_min, fold.t_max()) };
            if fold.take(&h, j) {
                return;
            }
            j += 8;
        }
        if j < stride {
            fold.take(&wt.intersect_block4::<KZ>(block, stride, j, t_min, fold.t_max()), j);
        }
    }
}

/// Sixteen lanes at a time with AVX-512F (masked past a leaf's end) for leaves of more than eight
/// triangles, else as [`Avx2`].
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx512;

#[cfg(target_arch = "x86_64")]
impl LeafTest for Avx512 {
    const WIDE_AVX2: bool = true;
    #[inline(always)]
    fn fold<const KZ: usize, F: Fold>(wt: &WatertightRay, block: &[f32], stride: usize, t_min: f32, fold: &mut F) {
        if stride <= 8 {
            return Avx2::fold::<KZ, F>(wt, block, stride, t_min, fold);
        }
        let mut j = 0;
        while j < stride {
            // SAFETY: only reached from the `*_avx512` entry points, called once AVX-512F was detected.
            let h = unsafe { wt.intersect_block16::<KZ>(block, stride, j, t_min, fold.t_max()) };
            if fold.take(&h, j) {
                return;
            }
            j += 16;
        }
    }
}

#[inline(always)]
pub(crate) fn better(t: f32, prim: u32, best: &Option<Hit>) -> bool {
    match best {
        None => true,
        Some(h) => t < h.t || (t == h.t && prim < h.prim),
    }
}
