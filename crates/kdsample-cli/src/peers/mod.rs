//! Peers measured beside kdsample in `kdsample bench --peers LIST`: Embree 3's BVH (feature `embree`)
//! and pbrt-v3's k-d tree builder ([`pbrt3`]), on exactly the standard view's rays.
//!
//! Every row is traced by the same harness ([`trace`]) over the same ray arrays ([`ViewRays`] of the
//! kdsample tree), in one process, so the ratios between rows are fair.

#[cfg(feature = "embree")]
pub mod embree;
pub mod pbrt3;

use anyhow::{Context, Result, bail};
use glam::Vec3;
use rayon::prelude::*;

use crate::bench::{BenchReport, PeerRatios, PeerRow, ViewRays, median};
use crate::experiment::trace::{RayType, primary_leaves};
use kdsample::Accelerator;
use kdsample::geometry::Ray;
use kdsample::kdtree::traverse::NoCounters;
use kdsample::kdtree::{BuildParams, TriangleAccel, Triangles};
use kdsample::sample::SampleSpec;
use kdsample::scene::Scene;

/// A structure to compare with kdsample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Peer {
    /// Embree 3's BVH at build quality MEDIUM.
    EmbreeMedium,
    /// Embree 3's BVH at build quality HIGH.
    EmbreeHigh,
    /// pbrt-v3's k-d tree builder, traced by kdsample's traversal.
    Pbrt3Kd,
    /// kdsample's tree (the `kdsample` row's) traced in packets of 8 neighbouring rays from the root.
    KdPackets,
    /// Embree MEDIUM traced in packets of 8 (`rtcIntersect8` / `rtcOccluded8`, coherent context).
    EmbreeMedium8,
    /// Embree HIGH traced in packets of 8.
    EmbreeHigh8,
}

/// Every peer, in the order of `bench`'s table (kdsample's own row comes first): its name on the
/// command line and in the output, and whether it is Embree (feature `embree`). Adding a peer is one
/// row here, one [`Peer`] variant, and an [`Accelerator`] implementation.
pub const PEERS: [(&str, Peer); 6] = [
    ("embree-medium", Peer::EmbreeMedium),
    ("embree-high", Peer::EmbreeHigh),
    ("pbrt3-kd", Peer::Pbrt3Kd),
    ("kdsample-8", Peer::KdPackets),
    ("embree-medium-8", Peer::EmbreeMedium8),
    ("embree-high-8", Peer::EmbreeHigh8),
];

/// `--peers` names that stand for several peers.
const ALIASES: [(&str, &[Peer]); 2] = [
    ("embree", &[Peer::EmbreeMedium, Peer::EmbreeHigh]),
    ("packets", &[Peer::KdPackets, Peer::EmbreeMedium8, Peer::EmbreeHigh8]),
];

impl Peer {
    pub fn name(self) -> &'static str {
        PEERS.iter().find(|(_, p)| *p == self).map(|(n, _)| *n).expect("every peer is in PEERS")
    }

    fn is_embree(self) -> bool {
        matches!(self, Peer::EmbreeMedium | Peer::EmbreeHigh | Peer::EmbreeMedium8 | Peer::EmbreeHigh8)
    }

    /// Whether the peer traces packets of 8 rays (its rows are compared with each other).
    pub fn is_packet(self) -> bool {
        matches!(self, Peer::KdPackets | Peer::EmbreeMedium8 | Peer::EmbreeHigh8)
    }
}

/// Whether this build can run the Embree peers (cargo feature `embree`).
pub const EMBREE_AVAILABLE: bool = cfg!(feature = "embree");

/// Parses `--peers`: comma-separated names of [`PEERS`], `embree` (both qualities) or `packets`
/// (`kdsample-8` and both Embree qualities in packets of 8); repeats are dropped. Embree names are an
/// error in a build without the feature (`packets` then keeps `kdsample-8`).
pub fn parse_list(list: &str) -> Result<Vec<Peer>> {
    let mut out = Vec::new();
    for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let one = PEERS.iter().find(|(n, _)| *n == name).map(|(_, p)| std::slice::from_ref(p));
        let Some(peers) = one.or_else(|| ALIASES.iter().find(|(n, _)| *n == name).map(|(_, p)| *p)) else {
            let known: Vec<&str> = ALIASES.iter().map(|(n, _)| *n).chain(PEERS.iter().map(|(n, _)| *n)).collect();
            bail!("--peers: unknown peer {name:?} (known: {})", known.join(", "));
        };
        if peers.iter().all(|p| p.is_embree()) && !EMBREE_AVAILABLE {
            bail!(
                "--peers {name}: this kdsample was built without Embree; rebuild with `--features embree` \
                 (needs libembree-dev)"
            );
        }
        // A mixed alias (`packets`) keeps its own rows in a build without Embree.
        for p in peers.iter().filter(|p| EMBREE_AVAILABLE || !p.is_embree()) {
            if !out.contains(p) {
                out.push(*p);
            }
        }
    }
    if out.is_empty() {
        bail!("--peers: expected a comma-separated list, e.g. embree,pbrt3-kd");
    }
    Ok(out)
}

/// Throughput of one query over a ray array, one thread and all threads, and how many rays it answered
/// `true` for.
#[derive(Clone, Copy, Debug)]
pub struct Trace {
    pub mrays_1t: f64,
    pub mrays: f64,
    pub count: usize,
    pub rays: usize,
}

impl Trace {
    /// Fraction of the rays answered `true`.
    pub fn fraction(&self) -> f64 {
        if self.rays == 0 { 0.0 } else { self.count as f64 / self.rays as f64 }
    }
}

/// Times `query` over `rays`: one untimed pass, then the medians of `repeat` passes on one thread and on
/// all threads (rayon), in turn ([`crate::bench::time_pairs`]); `init` makes each task's per-thread
/// state, e.g. an Embree context.
pub fn trace<S>(
    rays: &[Ray],
    repeat: usize,
    init: impl Fn() -> S + Sync,
    query: impl Fn(&mut S, usize, &Ray) -> bool + Sync,
) -> Trace {
    trace_by(rays, 1, repeat, init, |s, i, c| query(s, i, &c[0]) as usize)
}

/// [`trace`] with `query(state, first index, rays)` answering `size` rays at a time (the last group
/// may be shorter; `size` divides 256) and returning how many it answered `true` for.
pub fn trace_by<S>(
    rays: &[Ray],
    size: usize,
    repeat: usize,
    init: impl Fn() -> S + Sync,
    query: impl Fn(&mut S, usize, &[Ray]) -> usize + Sync,
) -> Trace {
    debug_assert!(256 % size == 0);
    let one = || {
        let mut s = init();
        rays.chunks(size).enumerate().map(|(i, c)| query(&mut s, size * i, c)).sum::<usize>()
    };
    let all = || {
        rays.par_chunks(256)
            .enumerate()
            .map(|(k, c)| {
                let mut s = init();
                c.chunks(size).enumerate().map(|(i, g)| query(&mut s, 256 * k + size * i, g)).sum::<usize>()
            })
            .sum::<usize>()
    };
    let count = one();
    let (t1, tn) =
        crate::bench::time_pairs(repeat, || _ = std::hint::black_box(one()), || _ = std::hint::black_box(all()));
    let mrays = |t: f64| if t > 0.0 { rays.len() as f64 / t * 1e-6 } else { 0.0 };
    Trace { mrays_1t: mrays(t1), mrays: mrays(tn), count, rays: rays.len() }
}

/// Median of `repeat` runs of `f`, which returns its own measured seconds.
fn median_of(repeat: usize, mut f: impl FnMut() -> Result<f64>) -> Result<f64> {
    let t = (0..repeat.max(1)).map(|_| f()).collect::<Result<Vec<f64>>>()?;
    Ok(median(&t))
}

/// The primary, shadow and bounce traces of any accelerator over the same rays.
fn traces<A: Accelerator>(accel: &A, rays: &ViewRays, repeat: usize) -> [Trace; 3] {
    let p = trace(&rays.primary, repeat, || (), |_, _, r| accel.closest_hit(r, &mut NoCounters).is_some());
    // Shadow and bounce rays start in the leaf of their primary hit (trees that take no hint ignore it).
    let leaves = primary_leaves(accel, &rays.primary);
    let (ss, bs) = (rays.starts_in(&leaves, RayType::Shadow), rays.starts_in(&leaves, RayType::Bounce));
    let s = trace(&rays.shadow, repeat, || (), |_, i, r| accel.any_hit_from(r, ss[i], &mut NoCounters));
    let b = trace(&rays.bounce, repeat, || (), |_, i, r| accel.closest_hit_from(r, bs[i], &mut NoCounters).is_some());
    [p, s, b]
}

/// The primary, shadow and bounce traces in packets of 8 neighbours from the root: `closest` and
/// `any` answer a group and return how many of its rays hit.
fn packet_traces(
    rays: &ViewRays,
    repeat: usize,
    closest: impl Fn(&[Ray]) -> usize + Sync,
    any: impl Fn(&[Ray]) -> usize + Sync,
) -> [Trace; 3] {
    let p = trace_by(&rays.primary, 8, repeat, || (), |_, _, c| closest(c));
    let s = trace_by(&rays.shadow, 8, repeat, || (), |_, _, c| any(c));
    let b = trace_by(&rays.bounce, 8, repeat, || (), |_, _, c| closest(c));
    [p, s, b]
}

/// kdsample's packet traces (see [`packet_traces`]).
fn kd_packet_traces(accel: &TriangleAccel, rays: &ViewRays, repeat: usize) -> [Trace; 3] {
    let closest =
        |c: &[Ray]| accel.closest_hits_packet_untracked(c, &mut NoCounters).iter().filter(|h| h.is_some()).count();
    packet_traces(rays, repeat, closest, |c| accel.any_hits_packet(c, &mut NoCounters).count_ones() as usize)
}

/// A row from a k-d tree (kdsample's or pbrt3-kd's), traced by kdsample's traversal.
fn kd_row(name: &str, accel: &TriangleAccel, n: usize, rays: &ViewRays, repeat: usize, build: (f64, f64)) -> PeerRow {
    let sah = accel.tree().stats(n, 0).sah_cost;
    row(name, build, Accelerator::memory_bytes(accel), Some(sah), traces(accel, rays, repeat))
}

/// A row from its build times and its primary, shadow and bounce traces.
fn row(name: &str, build: (f64, f64), memory: Option<usize>, sah: Option<f64>, [p, s, b]: [Trace; 3]) -> PeerRow {
    PeerRow {
        name: name.to_string(),
        build_seconds: build.0,
        build_seconds_1t: Some(build.1),
        memory_bytes: memory,
        sah_cost: sah,
        primary_mrays_1t: p.mrays_1t,
        shadow_mrays_1t: s.mrays_1t,
        primary_mrays: p.mrays,
        shadow_mrays: s.mrays,
        hit_fraction: p.fraction(),
        occluded_fraction: s.fraction(),
        ratios: PeerRatios::default(),
        bounce_mrays_1t: b.mrays_1t,
        bounce_mrays: b.mrays,
        bounce_hit_fraction: b.fraction(),
        ratio_spread: None,
    }
}

/// Measures the `kdsample` row and each of `peers` on `scene` (whose triangle soup is `tris`), all on
/// the rays of the kdsample tree's standard view. `bench` supplies the kdsample row's all-thread build.
pub fn run(
    scene: &Scene,
    tris: &[[Vec3; 3]],
    params: &BuildParams,
    repeat: usize,
    bench: &BenchReport,
    peers: &[Peer],
    sample: Option<&SampleSpec>,
) -> Result<Vec<PeerRow>> {
    let mut rows = run_presets(scene, tris, &[(params, bench)], repeat, peers, sample)?;
    Ok(rows.swap_remove(0))
}

/// [`run`] for several presets on one set of rays (the first preset's tree places them; every exact
/// tree places the same): per preset its `kdsample` row and non-Embree peers, each followed by the
/// Embree rows, which are built and traced once and shared.
pub fn run_presets(
    scene: &Scene,
    tris: &[[Vec3; 3]],
    presets: &[(&BuildParams, &BenchReport)],
    repeat: usize,
    peers: &[Peer],
    sample: Option<&SampleSpec>,
) -> Result<Vec<Vec<PeerRow>>> {
    let repeat = repeat.max(1);
    // kdsample on one thread: the same deterministic tree as the all-thread builds (the sampled pipeline's
    // with `sample`), built in a pool of one.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().context("one-thread pool")?;
    let mut rays: Option<ViewRays> = None;
    let n = tris.len();
    let mut tables = Vec::new();
    for &(params, bench) in presets {
        let (times, tree, _) = pool.install(|| crate::bench::build_repeated(tris, params, repeat, sample))?;
        let kd_1t = median(&times);
        let accel = TriangleAccel::new(tree, tris);
        let rays = rays.get_or_insert_with(|| ViewRays::of_tree(&accel, tris));
        let mut rows = vec![kd_row("kdsample", &accel, n, rays, repeat, (bench.build_seconds, kd_1t))];
        if peers.contains(&Peer::KdPackets) {
            let (build, sah) = ((bench.build_seconds, kd_1t), rows[0].sah_cost);
            let traces = kd_packet_traces(&accel, rays, repeat);
            rows.push(row(Peer::KdPackets.name(), build, Accelerator::memory_bytes(&accel), sah, traces));
        }
        drop(accel);
        for &peer in peers.iter().filter(|p| !p.is_embree() && **p != Peer::KdPackets) {
            // pbrt-v3's builder is single-threaded: its one-thread time is its all-thread time.
            debug_assert_eq!(peer, Peer::Pbrt3Kd);
            let mut tree = None;
            let b = median_of(repeat, || {
                let t = pbrt3::build(&Triangles(tris), params);
                let s = t.build_seconds();
                tree = Some(t);
                Ok(s)
            })?;
            let accel = TriangleAccel::new(tree.expect("repeat >= 1"), tris);
            rows.push(kd_row(peer.name(), &accel, n, rays, repeat, (b, b)));
        }
        tables.push(rows);
    }
    let embree: Vec<Peer> = peers.iter().copied().filter(|p| p.is_embree()).collect();
    if !embree.is_empty() {
        let rays = rays.as_ref().context("no preset to measure")?;
        #[cfg(feature = "embree")]
        {
            let e = embree_rows(scene, rays, repeat, &embree)?;
            for rows in &mut tables {
                rows.extend(e.iter().cloned());
            }
        }
        #[cfg(not(feature = "embree"))]
        {
            let _ = (scene, rays);
            bail!("this kdsample was built without Embree; rebuild with `--features embree`");
        }
    }
    // kdsample first, then the peers in the table's order.
    let rank = |name: &str| std::iter::once("kdsample").chain(PEERS.iter().map(|(n, _)| *n)).position(|n| n == name);
    for rows in &mut tables {
        rows.sort_by_key(|r| rank(&r.name));
    }
    Ok(tables)
}

/// Embree's rows: BVH builds (rtcCommitScene) on a one-thread device and a device with kdsample's
/// thread count, then rtcIntersect1 (primary, bounce) / rtcOccluded1 (shadow) over `rays` on the latter's scene
/// (rtcIntersect8 / rtcOccluded8 over groups of 8 neighbouring rays for the `-8` peers).
#[cfg(feature = "embree")]
fn embree_rows(scene: &Scene, rays: &ViewRays, repeat: usize, peers: &[Peer]) -> Result<Vec<PeerRow>> {
    use embree::{Device, Mesh, Quality, Scene as EScene};
    let quality =
        |p: Peer| if matches!(p, Peer::EmbreeHigh | Peer::EmbreeHigh8) { Quality::High } else { Quality::Medium };
    let mesh = Mesh::new(&scene.positions, &scene.triangles)?;
    // Median of `repeat` commits after one warm-up, as ../shared/peers/embree_peer.c times them.
    let builds = |dev: &Device, q: Quality| -> Result<f64> {
        EScene::new(dev, &mesh, q)?.commit()?;
        median_of(repeat, || {
            let mut s = EScene::new(dev, &mesh, q)?;
            let t0 = std::time::Instant::now();
            s.commit()?;
            Ok(t0.elapsed().as_secs_f64())
        })
    };
    let one: Vec<f64> = {
        let dev = Device::new("threads=1")?;
        peers.iter().map(|&p| builds(&dev, quality(p))).collect::<Result<_>>()?
    };
    // "All threads" means kdsample's: the rayon pool's size (`--threads`), all cores by default.
    let dev = Device::new(&format!("threads={}", rayon::current_num_threads()))?;
    let mut rows = Vec::new();
    for (&p, &b1) in peers.iter().zip(&one) {
        let q = quality(p);
        let b = builds(&dev, q)?;
        let before = dev.bytes();
        let mut s = EScene::new(&dev, &mesh, q)?;
        s.commit()?;
        // What Embree allocated for this scene (BVH and its leaf triangles); the shared vertex and
        // index buffers are ours and not counted.
        let memory = usize::try_from(dev.bytes() - before).ok();
        let traced = if p.is_packet() {
            let closest = |c: &[Ray]| s.intersect8(c).iter().filter(|h| h.is_some()).count();
            packet_traces(rays, repeat, closest, |c| s.occluded8(c).count_ones() as usize)
        } else {
            traces(&s, rays, repeat)
        };
        rows.push(row(p.name(), (b, b1), memory, None, traced));
    }
    Ok(rows)
}
