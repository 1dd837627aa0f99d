//! Chooses the binned builder's bins and threshold: for each builder (`exact` or `binned:BINS:THRESHOLD`)
//! the median wall and CPU seconds of `repeat` builds run in interleaved rounds (every builder once per
//! round, in turn, so that a noisy machine slows all alike), the median per-round ratio to the first
//! builder, the SAH cost and counted nodes and tests per primary + shadow ray of the standard view, and
//! the measured one-thread time per ray, each divided by the first builder's. E.g.
//! `cargo run --release --example builder_sweep -- ../shared/scenes/dragon_vrip.ply.gz fast exact,binned:32:8192 5`
use std::time::Instant;

use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, BuilderKind, KdTree, Preset, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample_cli::bench::{ViewRays, median};
use kdsample_cli::memory::process_cpu_seconds;

/// Nodes visited and triangles tested per ray over the primary and shadow rays (counted, so noise-free).
fn counted(accel: &TriangleAccel, rays: &ViewRays) -> (f64, f64) {
    let mut c = RayCounters::default();
    rays.primary.iter().for_each(|r| _ = accel.closest_hit(r, &mut c));
    rays.shadow.iter().for_each(|r| _ = accel.any_hit(r, &mut c));
    let n = (rays.primary.len() + rays.shadow.len()) as f64;
    (c.nodes as f64 / n, c.tests as f64 / n)
}

/// Seconds per ray of the standard view's primary and shadow rays on one thread, one run.
fn ray_seconds(accel: &TriangleAccel, rays: &ViewRays) -> f64 {
    let t0 = Instant::now();
    let a = rays.primary.iter().filter(|r| accel.closest_hit(r, &mut NoCounters).is_some()).count();
    let b = rays.shadow.iter().filter(|r| accel.any_hit(r, &mut NoCounters)).count();
    std::hint::black_box(a + b);
    t0.elapsed().as_secs_f64() / (rays.primary.len() + rays.shadow.len()) as f64
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = Scene::load(args.first().map_or("builtin:mountain", |s| s.as_str()))?;
    let preset = Preset::from_name(args.get(1).map_or("fast", |s| s.as_str())).unwrap_or(Preset::Fast);
    let builders: Vec<BuilderKind> = args
        .get(2)
        .map_or("exact,binned", |s| s.as_str())
        .split(',')
        .map(|b| BuilderKind::parse(b).map_err(anyhow::Error::msg))
        .collect::<anyhow::Result<_>>()?;
    let repeat: usize = args.get(3).map_or(Ok(5), |s| s.parse())?;
    let tris = scene.triangle_soup();
    let params: Vec<BuildParams> =
        builders.iter().map(|&b| BuildParams { builder: b, ..BuildParams::preset(preset) }).collect();
    // Interleaved rounds: wall and CPU seconds per builder per round.
    let mut wall = vec![Vec::new(); params.len()];
    let mut cpu = vec![Vec::new(); params.len()];
    let mut trees: Vec<Option<KdTree>> = vec![None; params.len()];
    for _ in 0..repeat {
        for (i, p) in params.iter().enumerate() {
            let c0 = process_cpu_seconds().unwrap_or(0.0);
            let t = KdTree::build(&Triangles(&tris), p);
            cpu[i].push(process_cpu_seconds().unwrap_or(0.0) - c0);
            wall[i].push(t.build_seconds());
            trees[i] = Some(t);
        }
    }
    let accels: Vec<TriangleAccel> = trees.into_iter().map(|t| TriangleAccel::new(t.expect("built"), &tris)).collect();
    let rays = ViewRays::of_tree(&accels[0], &tris);
    // Ray time, interleaved the same way.
    let mut per_ray = vec![Vec::new(); accels.len()];
    for _ in 0..repeat {
        for (i, a) in accels.iter().enumerate() {
            per_ray[i].push(ray_seconds(a, &rays));
        }
    }
    let ratio = |v: &[Vec<f64>], i: usize| median(&v[i].iter().zip(&v[0]).map(|(a, b)| a / b).collect::<Vec<_>>());
    println!(
        "{}: {} triangles, preset {}, {} threads, {repeat} interleaved rounds (medians)",
        scene.name,
        tris.len(),
        preset.name(),
        rayon::current_num_threads()
    );
    println!(
        "| builder | build s | x first | CPU s | busy | top s | bottom s | nodes | SAH | x first | nodes/ray | tests/ray | ns/ray 1t | x first |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let sah0 = accels[0].tree().stats(tris.len(), 0).sah_cost;
    for (i, a) in accels.iter().enumerate() {
        let st = a.tree().build_stages();
        let sah = a.tree().stats(tris.len(), 0).sah_cost;
        let (nodes, tests) = counted(a, &rays);
        println!(
            "| {} | {:.3} | {:.2} | {:.3} | {:.2} | {:.3} | {:.3} | {} | {:.2} | {:.3} | {:.1} | {:.1} | {:.1} | {:.3} |",
            builders[i].name(),
            median(&wall[i]),
            ratio(&wall, i),
            median(&cpu[i]),
            median(&cpu[i]) / median(&wall[i]),
            st.top_seconds,
            st.bottom_seconds,
            a.tree().nodes().len(),
            sah,
            sah / sah0,
            nodes,
            tests,
            median(&per_ray[i]) * 1e9,
            ratio(&per_ray, i),
        );
    }
    Ok(())
}
