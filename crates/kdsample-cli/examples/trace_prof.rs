//! Profiling and A/B harness: builds once, then traces the standard view's primary or shadow rays with
//! each named variant in turn, five rounds (`ROUNDS`), and prints each variant's median (in rays per
//! CPU second of the tracing thread, so that other processes on a shared machine count less) and its ratio to the first.
//!
//! `cargo run --release --example trace_prof -- SCENE primary|shadow|bounce [VARIANT...]`, a variant being a
//! kernel (`sse4`, `avx2`, `avx512`), with `+wide` for the wide (three levels per step) traversal, `+par` / `+minN` / `+maxN` / `+halves` for all threads (rayon; rayon in runs of at least / at most N rays; one contiguous part per thread: wall time per thread), `embree-medium` / `embree-high` for Embree's single rays on the same rays (`--features embree`), `+packet` for packets of 8 rays from the root, and `+from` to start shadow and bounce rays in their primary hit's leaf, `+tree` / `+t64` / `+t128` / `+df` for the accelerator's nodes in the tree's order, cache-line treelets, two-line treelets or depth-first pairs, `+leafN` / `+isectX` for a tree built (in the same process) with that leaf size or intersection cost; `SHUFFLE=1` traces the rays in a random order; `PRESET=fast` starts from the fast preset instead of pbrt; `REPS` traces the rays that many times per timed pass; `ISECT` / `TRAV` / `LEAF` / `BAD` / `EB` (empty bonus) override its costs and leaf rules.
use kdsample::kdtree::layout::NodeOrder;
use kdsample::kdtree::query::Kernel;
use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, KdTree, StartLeaf, Traversal, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample_cli::bench::{ViewRays, median};
use kdsample_cli::experiment::trace::RayType;
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let scene = Scene::load(&args.next().expect("SCENE")).expect("scene loads");
    let which = args.next().unwrap_or_else(|| "shadow".into());
    let mut variants: Vec<String> = args.collect();
    if variants.is_empty() {
        variants.push(Kernel::best().name().into());
    }
    let rounds: usize = std::env::var("ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(5);
    // Passes per timed pass: longer passes where the clock is coarse.
    let reps: usize = std::env::var("REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let tris = scene.triangle_soup();
    // `ISECT` / `TRAV` override pbrt's costs, e.g. for trees with larger leaves.
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f32>().ok());
    let mut params = match std::env::var("PRESET").as_deref() {
        Ok("fast") => BuildParams::preset(kdsample::kdtree::Preset::Fast),
        _ => BuildParams::pbrt(),
    };
    params.isect_cost = env("ISECT").unwrap_or(params.isect_cost);
    params.trav_cost = env("TRAV").unwrap_or(params.trav_cost);
    params.leaf_size = env("LEAF").map_or(params.leaf_size, |l| l as u32);
    params.max_bad_refines = env("BAD").map_or(params.max_bad_refines, |b| b as u32);
    params.empty_bonus = env("EB").unwrap_or(params.empty_bonus);
    // One tree per distinct `+leafN` / `+isectX` the variants name (else the preset's), so that trees
    // of other parameters are timed in the same process, in turn, on the same rays.
    let mut tree_keys: Vec<String> = variants.iter().map(|v| tree_key(v)).collect();
    tree_keys.sort();
    tree_keys.dedup();
    let trees: Vec<KdTree> = tree_keys
        .iter()
        .map(|key| {
            let mut p = params;
            for f in key.split('+').filter(|f| !f.is_empty()) {
                if let Some(l) = f.strip_prefix("leaf") {
                    p.leaf_size = l.parse().expect("+leafN: a leaf size");
                } else if let Some(c) = f.strip_prefix("isect") {
                    p.isect_cost = c.parse().expect("+isectX: an intersection cost");
                }
            }
            let tree = KdTree::build(&Triangles(&tris), &p);
            let s = tree.stats(tris.len(), 0);
            println!(
                "tree{}: {} nodes, {} leaves, {:.2} refs per nonempty leaf",
                if key.is_empty() { String::new() } else { format!(" ({key})") },
                s.nodes,
                s.leaves,
                tree.prim_indices().len() as f64
                    / tree.nodes().iter().filter(|n| n.is_leaf() && n.prim_count() > 0).count() as f64
            );
            tree
        })
        .collect();
    // One accelerator per tree and node order the variants name (`+t64`, `+t128`, `+df`; else the default).
    let mut keys: Vec<(String, NodeOrder)> = variants.iter().map(|v| accel_key(v)).collect();
    keys.sort_by_key(|(t, o)| (t.clone(), o.name()));
    keys.dedup();
    let mut accels: Vec<TriangleAccel> = keys
        .iter()
        .map(|(key, o)| {
            let tree = &trees[tree_keys.iter().position(|k| k == key).expect("built above")];
            let t0 = Instant::now();
            let a = TriangleAccel::with_order(tree.clone(), &tris, *o);
            println!(
                "accelerator ({} nodes): {:.1} ms, {:.1} MB",
                o.name(),
                t0.elapsed().as_secs_f64() * 1e3,
                a.memory_bytes() as f64 * 1e-6
            );
            a
        })
        .collect();
    let t0 = Instant::now();
    let wide = accels[0].wide();
    println!(
        "wide nodes: {:.1} ms, {} nodes, {:.1} MB",
        t0.elapsed().as_secs_f64() * 1e3,
        wide.len(),
        wide.memory_bytes() as f64 * 1e-6
    );
    let rays = ViewRays::of_tree(&accels[0], &tris);
    let ty = match which.as_str() {
        "shadow" => RayType::Shadow,
        "bounce" => RayType::Bounce,
        _ => RayType::Primary,
    };
    let mut all_starts: Vec<Vec<StartLeaf>> = accels.iter().map(|a| rays.starts(a, ty)).collect();
    let mut rays = rays.of(ty).to_vec();
    if std::env::var("SHUFFLE").is_ok_and(|s| s == "1") {
        // Incoherent neighbours: a fixed permutation of the rays (and their starts).
        let mut order: Vec<usize> = (0..rays.len()).collect();
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for i in (1..order.len()).rev() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            order.swap(i, (x % (i as u64 + 1)) as usize);
        }
        rays = order.iter().map(|&i| rays[i]).collect();
        for starts in all_starts.iter_mut() {
            *starts = order.iter().map(|&i| starts[i]).collect();
        }
    }
    #[cfg(feature = "embree")]
    let mesh = kdsample_cli::peers::embree::Mesh::new(&scene.positions, &scene.triangles).expect("Embree mesh");
    #[cfg(feature = "embree")]
    let device = kdsample_cli::peers::embree::Device::new(&format!("threads={}", rayon::current_num_threads()))
        .expect("Embree device");
    #[cfg(feature = "embree")]
    let embree = |q| {
        let mut s = kdsample_cli::peers::embree::Scene::new(&device, &mesh, q).expect("Embree scene");
        s.commit().expect("Embree build");
        s
    };
    #[cfg(feature = "embree")]
    let (medium, high) = {
        use kdsample_cli::peers::embree::Quality;
        let wants = |q: &str| variants.iter().any(|v| v.starts_with(q));
        (wants("embree-medium").then(|| embree(Quality::Medium)), wants("embree-high").then(|| embree(Quality::High)))
    };
    let mut times = vec![Vec::new(); variants.len()];
    for round in 0..rounds {
        for k in 0..variants.len() {
            // Rotate the order each round so that no variant always runs first.
            let i = (k + round) % variants.len();
            let name = variants[i].as_str();
            let spread = spread_of(name);
            let (t0, c0) = (Instant::now(), cpu_seconds());
            let n: usize = (0..reps)
                .map(|_| {
                    if name.starts_with("embree") {
                        #[cfg(feature = "embree")]
                        {
                            let s = match name.split('+').next() {
                                Some("embree-medium") => medium.as_ref(),
                                Some("embree-high") => high.as_ref(),
                                _ => panic!("{name}: Embree variants are embree-medium or embree-high"),
                            };
                            let s = s.expect("built above for every Embree variant named");
                            pass(spread, rays.len(), |j| ty.query(s, &rays[j], &mut NoCounters))
                        }
                        #[cfg(not(feature = "embree"))]
                        panic!("{name}: build with --features embree")
                    } else {
                        let which_accel = keys.iter().position(|k| *k == accel_key(name)).expect("made above");
                        let (accel, starts) = (&mut accels[which_accel], &all_starts[which_accel]);
                        let (from, packet) = set_variant(accel, name);
                        let accel = &*accel;
                        let start = |j: usize| if from { starts[j] } else { StartLeaf::NONE };
                        match spread {
                            Spread::One if packet => {
                                rays.chunks(8).map(|c| packet_hits(accel, ty, c, &mut NoCounters)).sum()
                            }
                            _ => {
                                pass(spread, rays.len(), |j| ty.query_from(accel, &rays[j], start(j), &mut NoCounters))
                            }
                        }
                    }
                })
                .sum();
            let wall = (reps * rays.len()) as f64 / t0.elapsed().as_secs_f64() * 1e-6;
            // All-threads variants count wall time per thread (their threads' CPU time is not this thread's).
            let mrays = match spread {
                Spread::One => (reps * rays.len()) as f64 / (cpu_seconds() - c0) * 1e-6,
                _ => wall / rayon::current_num_threads() as f64,
            };
            println!("{which} {name}: {mrays:.3} Mrays/s per CPU second, {wall:.3} per wall second ({n} hits)");
            times[i].push(mrays);
        }
    }
    for name in variants.iter().filter(|v| !v.starts_with("embree")) {
        let mut c = RayCounters::default();
        let which_accel = keys.iter().position(|k| *k == accel_key(name)).expect("made above");
        let (accel, starts) = (&mut accels[which_accel], &all_starts[which_accel]);
        let (from, packet) = set_variant(accel, name);
        if packet {
            rays.chunks(8).for_each(|ch| _ = packet_hits(accel, ty, ch, &mut c));
        } else {
            for (j, r) in rays.iter().enumerate() {
                ty.query_from(accel, r, if from { starts[j] } else { StartLeaf::NONE }, &mut c);
            }
        }
        let n = rays.len() as f64;
        println!("{which} {name}: {:.2} nodes, {:.2} tests per ray", c.nodes as f64 / n, c.tests as f64 / n);
    }
    let base = median(&times[0]);
    let base_best = times[0].iter().cloned().fold(0.0, f64::max);
    for (name, t) in variants.iter().zip(&times) {
        let (m, best) = (median(t), t.iter().cloned().fold(0.0, f64::max));
        // The median of the round-by-round ratios: each round's pair ran back to back, so a machine
        // whose speed drifts between rounds moves both alike.
        let ratios: Vec<f64> = t.iter().zip(&times[0]).map(|(a, b)| a / b).collect();
        println!(
            "median {which} {name}: {m:.3} Mrays/s per CPU second, {:.3}x {} (best {best:.3}, {:.3}x; per round {:.3}x)",
            m / base,
            variants[0],
            best / base_best,
            median(&ratios)
        );
    }
}

/// How a variant spreads its rays over threads (`+par`: rayon; `+minN` / `+maxN`: rayon in runs of at
/// least / at most N rays; `+halves`: one contiguous part per thread); all-threads variants report wall
/// time per thread.
#[derive(Clone, Copy)]
enum Spread {
    One,
    Rayon,
    Chunks(usize),
    AtMost(usize),
    Halves,
}

/// How many of the rays `0..n` `hit` answers true for, spread over threads as `spread` says.
fn pass(spread: Spread, n: usize, hit: impl Fn(usize) -> bool + Sync) -> usize {
    match spread {
        Spread::One => (0..n).filter(|&j| hit(j)).count(),
        Spread::Rayon => (0..n).into_par_iter().filter(|&j| hit(j)).count(),
        Spread::Chunks(k) => (0..n).into_par_iter().with_min_len(k).filter(|&j| hit(j)).count(),
        Spread::AtMost(k) => (0..n).into_par_iter().with_max_len(k).filter(|&j| hit(j)).count(),
        Spread::Halves => {
            let threads = rayon::current_num_threads();
            let (per, hit) = (n.div_ceil(threads), &hit);
            std::thread::scope(|s| {
                let parts: Vec<_> = (0..threads)
                    .map(|t| s.spawn(move || (t * per..((t + 1) * per).min(n)).filter(|&j| hit(j)).count()))
                    .collect();
                parts.into_iter().map(|p| p.join().expect("a tracing thread")).sum()
            })
        }
    }
}

fn spread_of(name: &str) -> Spread {
    let flags: Vec<&str> = name.split('+').skip(1).collect();
    if flags.contains(&"par") {
        return Spread::Rayon;
    }
    if flags.contains(&"halves") {
        return Spread::Halves;
    }
    if let Some(k) = flags.iter().find_map(|f| f.strip_prefix("max")?.parse().ok()) {
        return Spread::AtMost(k);
    }
    flags.iter().find_map(|f| f.strip_prefix("min")?.parse().ok()).map_or(Spread::One, Spread::Chunks)
}

/// Hits among `rays` (at most 8) traced as packets from the root.
fn packet_hits<C: kdsample::kdtree::traverse::Counters>(
    accel: &TriangleAccel,
    ty: RayType,
    rays: &[kdsample::geometry::Ray],
    c: &mut C,
) -> usize {
    match ty {
        RayType::Shadow => accel.any_hits_packet(rays, c).count_ones() as usize,
        _ => accel.closest_hits_packet(rays, c).iter().take(rays.len()).filter(|h| h.0.is_some()).count(),
    }
}

/// Selects the variant `name` (`KERNEL[+wide][+from][+packet]`); returns whether its rays start in a
/// leaf and whether they are traced as packets of 8 (from the root).
fn set_variant(accel: &mut TriangleAccel, name: &str) -> (bool, bool) {
    let mut parts = name.split('+');
    let kname = parts.next().expect("a kernel");
    let kernel = *Kernel::ALL.iter().find(|k| k.name() == kname).expect("known kernel");
    accel.set_kernel(kernel);
    let flags: Vec<&str> = parts.collect();
    let known = |f: &&str| {
        ["wide", "from", "packet", "par", "halves", "tree", "t64", "t128", "df"].contains(f)
            || ["min", "max", "leaf", "isect"].iter().any(|p| f.starts_with(p))
    };
    assert!(flags.iter().all(known), "unknown variant flag in {name}");
    let t = Traversal::ALL.into_iter().find(|t| flags.contains(&t.name())).unwrap_or(Traversal::Binary);
    accel.set_traversal(t);
    (flags.contains(&"from"), flags.contains(&"packet"))
}

/// The tree a variant names: its `+leafN` and `+isectX` flags in order (empty: the preset's tree).
fn tree_key(name: &str) -> String {
    let flags: Vec<&str> =
        name.split('+').skip(1).filter(|f| f.starts_with("leaf") || f.starts_with("isect")).collect();
    flags.join("+")
}

/// The accelerator a variant runs on: its tree and its node order.
fn accel_key(name: &str) -> (String, NodeOrder) {
    (tree_key(name), order_of(name))
}

/// The node order a variant names: `+tree` (the tree's own), `+t64` (cache-line treelets), `+t128` (two-line treelets), `+df`
/// (depth-first pairs), else the default ([`NodeOrder::best`]).
fn order_of(name: &str) -> NodeOrder {
    let flags: Vec<&str> = name.split('+').skip(1).collect();
    if flags.contains(&"tree") {
        NodeOrder::Tree
    } else if flags.contains(&"t64") {
        NodeOrder::Treelets
    } else if flags.contains(&"t128") {
        NodeOrder::Treelets128
    } else if flags.contains(&"df") {
        NodeOrder::DepthFirst
    } else {
        NodeOrder::best()
    }
}

/// CPU time of this thread so far, from `/proc/thread-self/schedstat` (nanoseconds on the CPU), so
/// that time the noisy shared machine gives to other processes is not counted.
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").expect("schedstat");
    s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()).expect("schedstat run time") * 1e-9
}
