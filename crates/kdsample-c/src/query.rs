//! Ray queries: closest and any hit for one ray, for a ray started in a known leaf, for packets of up
//! to 8 rays, and for arrays of rays on all threads (or a given count).

use glam::Vec3;
use kd::{Ray, StartLeaf};
use rayon::prelude::*;

use crate::scene::KdsTree;
use crate::status::{ApiError, ApiResult, KdsStatus, arg, disjoint, guard, read, slice, slice_mut, write};
use crate::threads::pool_for;
use crate::types::{KDS_INVALID_ID, KdsHit, KdsRay};

/// Batch flags: rays traced in packets of 8 neighbours (a camera's adjacent pixels, shadow rays of
/// neighbouring hits): the default, the same answers as one by one, faster on coherent rays.
pub const KDS_BATCH_DEFAULT: u32 = 0;
/// Batch flags: rays traced one by one (incoherent rays: bounces, random directions).
pub const KDS_BATCH_ONE_BY_ONE: u32 = 1;

/// Rays per parallel task of a batch.
const CHUNK: usize = 1024;
/// Rays in a packet.
const LANES: usize = 8;

/// The core ray of `r`, or None for a ray that misses by definition (see [`KdsRay`]).
#[inline(always)]
fn core_ray(r: &KdsRay) -> Option<Ray> {
    let (o, d) = (Vec3::from_array(r.org), Vec3::from_array(r.dir));
    // NaN bounds fail the comparisons. (A branch-free test on the bits measured no fewer instructions.)
    let ok = o.is_finite() && d.is_finite() && d != Vec3::ZERO && r.tnear >= 0.0 && r.tnear <= r.tfar;
    ok.then(|| Ray::segment(o, d, r.tnear, r.tfar))
}

/// `start` as a start leaf of `tree`, refused when it is neither `KDS_INVALID_ID` nor one of its leaves.
#[inline(always)]
fn start_leaf(tree: &KdsTree, start: u32, what: &dyn Fn() -> String) -> ApiResult<StartLeaf> {
    let s = StartLeaf(start);
    if tree.accel.triangle_accel().is_start_leaf(s) {
        Ok(s)
    } else {
        Err(ApiError::new(
            KdsStatus::KDS_ERROR_OUT_OF_RANGE,
            format!("{}: {start} is not a leaf of this tree (use a hit's start_leaf, or KDS_INVALID_ID)", what()),
        ))
    }
}

#[inline(always)]
fn closest(tree: &KdsTree, ray: &KdsRay) -> KdsHit {
    match core_ray(ray) {
        Some(r) => match tree.accel.closest_hit_leaf(&r) {
            (Some(h), leaf) => tree.hit(h, leaf),
            (None, _) => KdsHit::MISS,
        },
        None => KdsHit::MISS,
    }
}

#[inline(always)]
fn closest_from(tree: &KdsTree, ray: &KdsRay, start: StartLeaf) -> KdsHit {
    let Some(r) = core_ray(ray) else { return KdsHit::MISS };
    if start == StartLeaf::NONE {
        return closest(tree, ray);
    }
    // A walk from a leaf tracks no leaf of its own: the hit's `start_leaf` is KDS_INVALID_ID.
    match tree.accel.closest_hit_from(&r, start) {
        Some(h) => KdsHit { start_leaf: KDS_INVALID_ID, ..tree.hit(h, StartLeaf::NONE) },
        None => KdsHit::MISS,
    }
}

#[inline(always)]
fn occluded_ray(tree: &KdsTree, ray: &KdsRay, start: StartLeaf) -> bool {
    core_ray(ray).is_some_and(|r| tree.accel.any_hit_from(&r, start))
}

/// The closest hit of `*ray` into `*hit` (a miss: `geom_id == KDS_INVALID_ID`), with the leaf of the
/// hit point in `hit->start_leaf`.
///
/// # Safety
/// `tree` must be a live tree, `ray` a valid ray, `hit` writable (they may be the same memory).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_intersect1(tree: *const KdsTree, ray: *const KdsRay, hit: *mut KdsHit) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, ray) = unsafe { (arg(tree, "tree")?, read(ray, "ray")?) };
        // SAFETY: as above.
        unsafe { write(hit, closest(tree, &ray), "hit") }
    })
}

/// Whether anything blocks `*ray` (within `[tnear, tfar]`) into `*occluded` (1 or 0); stops at the
/// first blocker.
///
/// # Safety
/// `tree` must be a live tree, `ray` a valid ray, `occluded` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_occluded1(tree: *const KdsTree, ray: *const KdsRay, occluded: *mut u8) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, ray) = unsafe { (arg(tree, "tree")?, read(ray, "ray")?) };
        // SAFETY: as above.
        unsafe { write(occluded, u8::from(occluded_ray(tree, &ray, StartLeaf::NONE)), "occluded") }
    })
}

/// `kds_intersect1` of a ray that starts in leaf `start_leaf` (a hit's `start_leaf`, for a ray leaving
/// that hit, such as a bounce; `KDS_INVALID_ID`: the root). The same answer as from the root, but for
/// `hit->start_leaf`: a walk from a leaf does not track the hit's leaf, so it is KDS_INVALID_ID unless
/// the walk started at the root.
///
/// # Safety
/// As `kds_intersect1`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_intersect1_from(
    tree: *const KdsTree,
    ray: *const KdsRay,
    start_leaf: u32,
    hit: *mut KdsHit,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, ray) = unsafe { (arg(tree, "tree")?, read(ray, "ray")?) };
        let start = self::start_leaf(tree, start_leaf, &|| "start_leaf".into())?;
        // SAFETY: as above.
        unsafe { write(hit, closest_from(tree, &ray, start), "hit") }
    })
}

/// `kds_occluded1` of a ray that starts in leaf `start_leaf` (a shadow ray from a hit: pass the hit's
/// `start_leaf`; `KDS_INVALID_ID`: the root). The same answer as from the root, faster from the hit's leaf.
///
/// # Safety
/// As `kds_occluded1`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_occluded1_from(
    tree: *const KdsTree,
    ray: *const KdsRay,
    start_leaf: u32,
    occluded: *mut u8,
) -> KdsStatus {
    guard(|| {
        // SAFETY: checked, valid by the contract.
        let (tree, ray) = unsafe { (arg(tree, "tree")?, read(ray, "ray")?) };
        let start = self::start_leaf(tree, start_leaf, &|| "start_leaf".into())?;
        // SAFETY: as above.
        unsafe { write(occluded, u8::from(occluded_ray(tree, &ray, start)), "occluded") }
    })
}

/// The valid rays of a packet, packed, and where each came from.
fn packet(rays: &[KdsRay]) -> ([Ray; LANES], [usize; LANES], usize) {
    let mut packed = [Ray::new(Vec3::ZERO, Vec3::X); LANES];
    let mut from = [0; LANES];
    let mut n = 0;
    for (i, r) in rays.iter().enumerate() {
        if let Some(r) = core_ray(r) {
            (packed[n], from[n]) = (r, i);
            n += 1;
        }
    }
    (packed, from, n)
}

fn closest8(tree: &KdsTree, rays: &[KdsRay], hits: &mut [KdsHit]) {
    let (packed, from, n) = packet(rays);
    hits.fill(KdsHit::MISS);
    if n == 0 {
        return;
    }
    let out = tree.accel.closest_hits_leaf_packet(&packed[..n]);
    for (k, (h, leaf)) in out.into_iter().take(n).enumerate() {
        if let Some(h) = h {
            hits[from[k]] = tree.hit(h, leaf);
        }
    }
}

fn occluded8(tree: &KdsTree, rays: &[KdsRay]) -> u32 {
    let (packed, from, n) = packet(rays);
    if n == 0 {
        return 0;
    }
    let bits = tree.accel.occluded_packet(&packed[..n]);
    (0..n).filter(|&k| bits >> k & 1 != 0).fold(0, |m, k| m | 1 << from[k])
}

fn packet_size(count: usize) -> ApiResult {
    if count > LANES {
        return Err(ApiError::invalid(format!("count: {count} rays, a packet holds at most {LANES}")));
    }
    Ok(())
}

/// `kds_intersect1` of `count` (at most 8) rays traced together: rays with the same direction signs
/// walk the tree as one packet, which pays for neighbours (adjacent pixels). The same answers.
///
/// # Safety
/// `rays` must hold `count` rays and `hits` room for `count` hits, not overlapping.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_intersect8(
    tree: *const KdsTree,
    rays: *const KdsRay,
    count: usize,
    hits: *mut KdsHit,
) -> KdsStatus {
    guard(|| {
        packet_size(count)?;
        // SAFETY: checked, valid by the contract.
        let (tree, rays, hits) =
            unsafe { (arg(tree, "tree")?, slice(rays, count, "rays")?, slice_mut(hits, count, "hits")?) };
        disjoint(rays, hits, "hits")?;
        closest8(tree, rays, hits);
        Ok(())
    })
}

/// `kds_occluded1` of `count` (at most 8) rays traced together: bit i of `*mask` is ray i's answer.
///
/// # Safety
/// `rays` must hold `count` rays, `mask` be writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_occluded8(
    tree: *const KdsTree,
    rays: *const KdsRay,
    count: usize,
    mask: *mut u32,
) -> KdsStatus {
    guard(|| {
        packet_size(count)?;
        // SAFETY: checked, valid by the contract.
        let (tree, rays) = unsafe { (arg(tree, "tree")?, slice(rays, count, "rays")?) };
        // SAFETY: as above.
        unsafe { write(mask, occluded8(tree, rays), "mask") }
    })
}

fn batch_flags(flags: u32) -> ApiResult<bool> {
    match flags {
        KDS_BATCH_DEFAULT => Ok(true),
        KDS_BATCH_ONE_BY_ONE => Ok(false),
        f => Err(ApiError::invalid(format!("flags: {f} is not a KDS_BATCH_* value"))),
    }
}

/// The start leaves of a batch (all the root for a null array), each checked.
///
/// # Safety
/// A non-null `starts` must hold `count` values.
unsafe fn batch_starts<'a>(tree: &KdsTree, starts: *const u32, count: usize) -> ApiResult<Option<&'a [u32]>> {
    if starts.is_null() {
        return Ok(None);
    }
    // SAFETY: valid by the contract.
    let starts = unsafe { slice(starts, count, "start_leaves") }?;
    if let Some(i) = starts.par_iter().position_any(|&s| !tree.accel.triangle_accel().is_start_leaf(StartLeaf(s))) {
        start_leaf(tree, starts[i], &|| format!("start_leaves[{i}]"))?;
    }
    Ok(Some(starts))
}

/// `kds_intersect1` of `count` rays into `hits`, in parallel on `threads` threads (0: all cores), in
/// packets of 8 neighbours unless `flags` is `KDS_BATCH_ONE_BY_ONE`.
///
/// # Safety
/// `rays` must hold `count` rays and `hits` room for `count` hits, not overlapping.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_intersect(
    tree: *const KdsTree,
    rays: *const KdsRay,
    count: usize,
    hits: *mut KdsHit,
    flags: u32,
    threads: u32,
) -> KdsStatus {
    // SAFETY: the contracts are this function's.
    guard(|| unsafe { intersect_batch(tree, rays, std::ptr::null(), count, hits, flags, threads) })
}

/// `kds_intersect1_from` of `count` rays, ray i started in `start_leaves[i]` (null: every ray from the
/// root), as `kds_intersect` (one by one: a walk from a leaf is a single ray's).
///
/// # Safety
/// As `kds_intersect`, and a non-null `start_leaves` must hold `count` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_intersect_from(
    tree: *const KdsTree,
    rays: *const KdsRay,
    start_leaves: *const u32,
    count: usize,
    hits: *mut KdsHit,
    threads: u32,
) -> KdsStatus {
    // SAFETY: the contracts are this function's.
    guard(|| unsafe { intersect_batch(tree, rays, start_leaves, count, hits, KDS_BATCH_ONE_BY_ONE, threads) })
}

/// # Safety
/// As `kds_intersect_from`.
unsafe fn intersect_batch(
    tree: *const KdsTree,
    rays: *const KdsRay,
    starts: *const u32,
    count: usize,
    hits: *mut KdsHit,
    flags: u32,
    threads: u32,
) -> ApiResult {
    // SAFETY: the caller's contract.
    unsafe { batch(tree, rays, starts, count, (hits, "hits"), flags, threads, closest_from, closest8) }
}

/// A batch of `count` rays into `out` (named `out.1` in errors), in parallel on `threads` threads: ray
/// i by `from` from `starts[i]` (a null `starts`: from the root, in packets of 8 by `packet` unless
/// `flags` says one by one). The one body of the closest and any-hit batches.
///
/// # Safety
/// As `kds_intersect_from`, with `out.0` room for `count` items.
#[allow(clippy::too_many_arguments)]
unsafe fn batch<T: Send>(
    tree: *const KdsTree,
    rays: *const KdsRay,
    starts: *const u32,
    count: usize,
    out: (*mut T, &str),
    flags: u32,
    threads: u32,
    from: impl Fn(&KdsTree, &KdsRay, StartLeaf) -> T + Sync,
    packet: impl Fn(&KdsTree, &[KdsRay], &mut [T]) + Sync,
) -> ApiResult {
    let packets = batch_flags(flags)?;
    // SAFETY: valid by the caller's contract.
    let (out, what) = out;
    let (tree, rays, out) = unsafe { (arg(tree, "tree")?, slice(rays, count, "rays")?, slice_mut(out, count, what)?) };
    disjoint(rays, out, what)?;
    // SAFETY: as above.
    let starts = unsafe { batch_starts(tree, starts, count) }?;
    let pool = pool_for(threads)?;
    pool.install(|| {
        let tasks = out.par_chunks_mut(CHUNK).zip(rays.par_chunks(CHUNK)).enumerate();
        tasks.for_each(|(c, (out, rays))| match starts {
            Some(starts) => {
                let starts = &starts[c * CHUNK..c * CHUNK + rays.len()];
                for ((o, r), &s) in out.iter_mut().zip(rays).zip(starts) {
                    *o = from(tree, r, StartLeaf(s));
                }
            }
            None if packets => {
                for (o, r) in out.chunks_mut(LANES).zip(rays.chunks(LANES)) {
                    packet(tree, r, o);
                }
            }
            None => {
                for (o, r) in out.iter_mut().zip(rays) {
                    *o = from(tree, r, StartLeaf::NONE);
                }
            }
        })
    });
    Ok(())
}

/// `kds_occluded1` of `count` rays into `occluded` (1 or 0 each), as `kds_intersect` batches them.
///
/// # Safety
/// `rays` must hold `count` rays and `occluded` room for `count` bytes, not overlapping.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_occluded(
    tree: *const KdsTree,
    rays: *const KdsRay,
    count: usize,
    occluded: *mut u8,
    flags: u32,
    threads: u32,
) -> KdsStatus {
    // SAFETY: the contracts are this function's.
    guard(|| unsafe { occluded_batch(tree, rays, std::ptr::null(), count, occluded, flags, threads) })
}

/// `kds_occluded1_from` of `count` rays, ray i started in `start_leaves[i]` (null: the root): shadow
/// rays of a batch of hits, each from its hit's leaf.
///
/// # Safety
/// As `kds_occluded`, and a non-null `start_leaves` must hold `count` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn kds_occluded_from(
    tree: *const KdsTree,
    rays: *const KdsRay,
    start_leaves: *const u32,
    count: usize,
    occluded: *mut u8,
    threads: u32,
) -> KdsStatus {
    // SAFETY: the contracts are this function's.
    guard(|| unsafe { occluded_batch(tree, rays, start_leaves, count, occluded, KDS_BATCH_ONE_BY_ONE, threads) })
}

/// # Safety
/// As `kds_occluded_from`.
unsafe fn occluded_batch(
    tree: *const KdsTree,
    rays: *const KdsRay,
    starts: *const u32,
    count: usize,
    occluded: *mut u8,
    flags: u32,
    threads: u32,
) -> ApiResult {
    let from = |tree: &KdsTree, r: &KdsRay, s: StartLeaf| u8::from(occluded_ray(tree, r, s));
    let packet = |tree: &KdsTree, r: &[KdsRay], out: &mut [u8]| {
        let bits = occluded8(tree, r);
        for (k, o) in out.iter_mut().enumerate() {
            *o = (bits >> k & 1) as u8;
        }
    };
    // SAFETY: the caller's contract.
    unsafe { batch(tree, rays, starts, count, (occluded, "occluded"), flags, threads, from, packet) }
}
