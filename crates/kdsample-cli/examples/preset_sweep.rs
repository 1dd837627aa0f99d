//! The sweep that chose the `fast` preset: trace time per ray (standard view, primary + shadow rays, one
//! thread, CPU time of the thread) and build work (CPU seconds of all threads) over a grid of builder settings on several scenes, each as a
//! ratio to the `pbrt` preset's tree measured right beside it (A/B, so that a shared machine's drifting
//! load cancels).
//!
//! `cargo run --release --example preset_sweep -- [--isect 1,2,4] [--leaf 1,4,8] [--eb 0.5] [--bad 1,3]
//!  [--depth pbrt,40] [--view 1024] [--runs 3] [--csv out.csv] SCENE...`
//!
//! Prints one markdown row per setting: ns per ray per scene, the geometric mean of time / pbrt's time
//! over the scenes, and the largest build time / pbrt's build time (the `fast` rule: at most 1.2).

use std::io::Write;

use kdsample::kdtree::{BuildParams, BuilderKind, KdTree, MaxDepth, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample_cli::calibrate::{process_seconds, time_rays, view_rays};
use kdsample_cli::experiment::trace::RayType;

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',').map(|x| x.trim().parse().unwrap_or_else(|_| panic!("bad list element {x:?}"))).collect()
}

fn label(p: &BuildParams) -> String {
    let d = match p.max_depth {
        MaxDepth::Pbrt => "pbrt".to_string(),
        MaxDepth::Fixed(d) => d.to_string(),
    };
    format!("isect {} leaf {} eb {} bad {} depth {d}", p.isect_cost, p.leaf_size, p.empty_bonus, p.max_bad_refines)
}

#[derive(Clone, Copy)]
struct Measure {
    /// Fastest primary + shadow pass, per ray.
    ns_per_ray: f64,
    /// Fastest pass / the scene's fastest pbrt-preset pass (interleaved with this setting's).
    ratio: f64,
    /// This setting's build CPU seconds (fastest of two) / the pbrt preset's (fastest of three).
    build: f64,
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut isect, mut leaf, mut eb, mut bad) =
        (vec![1.0f32, 2.0, 4.0], vec![1u32, 4, 8], vec![0.5f32], vec![1u32, 3]);
    let mut depth = vec![MaxDepth::Pbrt];
    let (mut view, mut runs, mut csv) = (1024u32, 3usize, None::<String>);
    let mut scenes = Vec::new();
    while let Some(a) = args.next() {
        let mut v = || args.next().expect("flag value");
        match a.as_str() {
            "--isect" => isect = list(&v()),
            "--leaf" => leaf = list(&v()),
            "--eb" => eb = list(&v()),
            "--bad" => bad = list(&v()),
            "--depth" => {
                depth = v()
                    .split(',')
                    .map(|d| if d == "pbrt" { MaxDepth::Pbrt } else { MaxDepth::Fixed(d.parse().expect("depth")) })
                    .collect()
            }
            "--view" => view = v().parse().expect("view"),
            "--runs" => runs = v().parse().expect("runs"),
            "--csv" => csv = Some(v()),
            _ => scenes.push(a),
        }
    }
    let mut grid = vec![BuildParams::pbrt()];
    for &i in &isect {
        for &l in &leaf {
            for &e in &eb {
                for &b in &bad {
                    for &d in &depth {
                        grid.push(BuildParams {
                            trav_cost: 1.0,
                            isect_cost: i,
                            empty_bonus: e,
                            leaf_size: l,
                            max_bad_refines: b,
                            max_depth: d,
                            builder: BuilderKind::Exact,
                        });
                    }
                }
            }
        }
    }
    let mut csv = csv.map(|p| std::fs::File::create(p).expect("csv file"));
    if let Some(f) = &mut csv {
        writeln!(f, "scene,setting,ns_per_ray,time_over_pbrt,build_over_pbrt").unwrap();
    }
    // results[scene][setting]
    let mut results: Vec<Vec<Measure>> = Vec::new();
    for spec in &scenes {
        let scene = Scene::load(spec).expect("scene loads");
        let tris = scene.triangle_soup();
        let base = TriangleAccel::new(KdTree::build(&Triangles(&tris), &grid[0]), &tris);
        let rays = view_rays(&base, &tris, view);
        let n = (rays.primary.len() + rays.shadow.len()) as f64;
        // One primary + shadow pass through `accel`, one thread.
        let pass = |accel: &TriangleAccel| -> f64 {
            [RayType::Primary, RayType::Shadow].iter().map(|&t| time_rays(accel, t, rays.of(t), 1).min()).sum()
        };
        let mut row = Vec::new();
        let mut base_fastest = f64::INFINITY;
        // Build cost as CPU seconds of all threads: the work, which a busy machine disturbs far less than
        // the wall time. The pbrt preset's: the fastest of three.
        let cpu_build = |p: &BuildParams| {
            let t0 = process_seconds();
            let t = KdTree::build(&Triangles(&tris), p);
            (process_seconds() - t0, t)
        };
        let pbrt_build = (0..3).map(|_| cpu_build(&grid[0]).0).fold(f64::INFINITY, f64::min);
        // Settings that build the same tree (same nodes and SAH) are measured once.
        let mut seen: Vec<((usize, u64), usize)> = Vec::new();
        for p in &grid {
            let (first, tree) = cpu_build(p);
            let key = (tree.nodes().len(), tree.stats(tris.len(), 0).sah_costs.pbrt_v3.to_bits());
            if let Some(&(_, j)) = seen.iter().find(|(k, _)| *k == key) {
                let m: Measure = row[j];
                eprintln!("{} | {} | same tree as {}", scene.name, label(p), label(&grid[j]));
                row.push(m);
                continue;
            }
            seen.push((key, row.len()));
            drop(tree);
            // The second build of a new setting; the smaller counts.
            let (again, tree) = cpu_build(p);
            let build = first.min(again) / pbrt_build;
            let accel = TriangleAccel::new(tree, &tris);
            // Trace time: the fastest of `runs` passes (thread CPU time), each right after a pass through the
            // pbrt preset's tree, against the fastest pbrt pass of the scene so far: on a busy machine the
            // fastest pass is the least disturbed, and interleaving keeps both under the same conditions.
            let mut fastest = f64::INFINITY;
            for _ in 0..runs {
                base_fastest = base_fastest.min(pass(&base));
                fastest = fastest.min(pass(&accel));
            }
            let m = Measure { ns_per_ray: fastest / n * 1e9, ratio: fastest / base_fastest, build };
            eprintln!(
                "{} | {} | {:.1} ns/ray | time/pbrt {:.3} | build/pbrt {:.2} | {} nodes",
                scene.name,
                label(p),
                m.ns_per_ray,
                m.ratio,
                build,
                accel.tree().nodes().len()
            );
            if let Some(f) = &mut csv {
                writeln!(f, "{},{},{:.2},{:.4},{:.3}", scene.name, label(p), m.ns_per_ray, m.ratio, build).unwrap();
            }
            row.push(m);
        }
        results.push(row);
    }
    let names: Vec<String> =
        scenes.iter().map(|s| s.rsplit('/').next().unwrap_or(s).split('.').next().unwrap_or(s).to_string()).collect();
    println!(
        "| setting | {} | time / pbrt (geomean) | build / pbrt (max) |",
        names.iter().map(|n| format!("{n} ns/ray")).collect::<Vec<_>>().join(" | ")
    );
    println!("|---|{}---|---|", "---|".repeat(names.len()));
    let mut order: Vec<usize> = (0..grid.len()).collect();
    let geo = |i: usize| (results.iter().map(|r| r[i].ratio.ln()).sum::<f64>() / results.len() as f64).exp();
    let build = |i: usize| results.iter().map(|r| r[i].build).fold(0.0, f64::max);
    order.sort_by(|&a, &b| geo(a).total_cmp(&geo(b)));
    for i in order {
        println!(
            "| {} | {} | {:.3} | {:.2}{} |",
            if i == 0 { "**pbrt preset**".to_string() } else { label(&grid[i]) },
            results.iter().map(|r| format!("{:.1}", r[i].ns_per_ray)).collect::<Vec<_>>().join(" | "),
            geo(i),
            build(i),
            if build(i) > 1.2 { " (too slow)" } else { "" }
        );
    }
}
