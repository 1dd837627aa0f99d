//! Measures how the top of a refined tree should be sized: for each rule and percent, the pipeline's
//! median wall time, its SAH cost and its measured primary + shadow time per ray on the standard view
//! (one thread), each divided by the full build's in the same run. E.g.
//! `cargo run --release --example refine_sweep -- ../shared/scenes/dragon_vrip.ply.gz 10,1 refill,refine,levels:12 5`
//! (`refill`: the thesis's method; `refine`: the default top rule; any other: a `--refine-top` rule).
use std::time::Instant;

use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use kdsample::sample::{Mode, SampleSpec, TopRule, sampled_triangles};
use kdsample::scene::Scene;
use kdsample_cli::bench::{ViewRays, median};

/// Nodes visited and triangles tested per ray over the primary and shadow rays (counted, so noise-free).
fn counted(accel: &TriangleAccel, rays: &ViewRays) -> (f64, f64) {
    let mut c = RayCounters::default();
    rays.primary.iter().for_each(|r| _ = accel.closest_hit(r, &mut c));
    rays.shadow.iter().for_each(|r| _ = accel.any_hit(r, &mut c));
    let n = (rays.primary.len() + rays.shadow.len()) as f64;
    (c.nodes as f64 / n, c.tests as f64 / n)
}

/// Median seconds per ray of the standard view's primary and shadow rays on one thread.
fn ray_seconds(accel: &TriangleAccel, rays: &ViewRays, runs: usize) -> f64 {
    let t: Vec<f64> = (0..runs)
        .map(|_| {
            let t0 = Instant::now();
            let a = rays.primary.iter().filter(|r| accel.closest_hit(r, &mut NoCounters).is_some()).count();
            let b = rays.shadow.iter().filter(|r| accel.any_hit(r, &mut NoCounters)).count();
            std::hint::black_box(a + b);
            t0.elapsed().as_secs_f64()
        })
        .collect();
    median(&t) / (rays.primary.len() + rays.shadow.len()) as f64
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = Scene::load(args.first().map_or("builtin:mountain", |s| s.as_str()))?;
    let percents: Vec<f64> =
        args.get(1).map_or("10,1", |s| s.as_str()).split(',').map(|p| p.parse()).collect::<Result<_, _>>()?;
    let rules: Vec<String> = args.get(2).map_or("refill,refine", |s| s.as_str()).split(',').map(String::from).collect();
    let repeat: usize = args.get(3).map_or(Ok(5), |s| s.parse())?;
    let tris = scene.triangle_soup();
    let params = BuildParams::pbrt();
    let full_times: Vec<f64> = (0..repeat).map(|_| KdTree::build(&Triangles(&tris), &params).build_seconds()).collect();
    let full = TriangleAccel::new(KdTree::build(&Triangles(&tris), &params), &tris);
    let full_sah = full.tree().stats(tris.len(), 0).sah_cost;
    let rays = ViewRays::of_tree(&full, &tris);
    let full_build = median(&full_times);
    println!("{}: {} triangles, {} threads, medians of {repeat}", scene.name, tris.len(), rayon::current_num_threads());
    let (fnodes, ftests) = counted(&full, &rays);
    println!(
        "full build {full_build:.3} s, SAH {full_sah:.1}, {} nodes; per ray {fnodes:.1} nodes, {ftests:.1} tests",
        full.tree().nodes().len()
    );
    println!(
        "{:<22} {:>5} {:>8} {:>6} {:>8} {:>8} {:>8} {:>9} {:>7} {:>8} {:>8} {:>7} {:>7}",
        "rule",
        "p",
        "total s",
        "x full",
        "refill s",
        "refine s",
        "SAH",
        "x SAH",
        "ns/ray",
        "x ray",
        "nodes",
        "tests",
        "x nodes"
    );
    for p in &percents {
        for rule in &rules {
            let spec = if rule == "refill" {
                SampleSpec::new(*p, 1)
            } else if rule == "refine" {
                SampleSpec::new(*p, 1).refined()
            } else {
                SampleSpec { mode: Mode::Refine, top: TopRule::parse(rule)?, ..SampleSpec::new(*p, 1) }
            };
            // Interleaved with full builds, so that each pair sees the same machine; the ratio is the
            // median of the pairs' ratios.
            let mut runs = Vec::new();
            let mut ratios = Vec::new();
            for _ in 0..repeat {
                let f = KdTree::build(&Triangles(&tris), &params).build_seconds();
                let b = sampled_triangles(&tris, &params, &spec)?;
                ratios.push(b.info.total_seconds / f);
                runs.push(b);
            }
            let totals: Vec<f64> = runs.iter().map(|b| b.info.total_seconds).collect();
            let refills: Vec<f64> = runs.iter().map(|b| b.info.refill_seconds).collect();
            let refines: Vec<f64> = runs.iter().map(|b| b.info.refine_seconds).collect();
            let b = runs.pop().expect("repeat >= 1");
            let sah = b.stats.sah_cost;
            let accel = TriangleAccel::new(b.tree, &tris);
            // The full tree's rays in the same breath, so that both see the same machine.
            let (ours, theirs) = (ray_seconds(&accel, &rays, 3), ray_seconds(&full, &rays, 3));
            let (nodes, tests) = counted(&accel, &rays);
            println!(
                "{:<22} {:>5} {:>8.3} {:>6.2} {:>8.3} {:>8.3} {:>8.1} {:>9.3} {:>7.1} {:>8.3} {:>8.1} {:>7.1} {:>7.3}",
                rule,
                p,
                median(&totals),
                median(&ratios),
                median(&refills),
                median(&refines),
                sah,
                sah / full_sah,
                ours * 1e9,
                ours / theirs,
                nodes,
                tests,
                nodes / fnodes
            );
        }
    }
    Ok(())
}
