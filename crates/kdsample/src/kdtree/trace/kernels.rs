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

/// A leaf-test width: tests a whole leaf's lane block for the closest hit or for any hit.
pub(crate) trait LeafTest {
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
pub(crate) struct Sse4;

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
pub(crate) struct Avx2;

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
pub(crate) struct Avx512;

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
pub(crate) fn better(t: f32, prim: u32, best: &Option<Hit>) -> bool {
    match best {
        None => true,
        Some(h) => t < h.t || (t == h.t && prim < h.prim),
    }
}
