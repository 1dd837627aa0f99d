//! Fits the thesis's builder to its BMW: the thesis's method (refill mode) at its 11 percents for each
//! variant (kind, builder reading, shape costs, leaf size, depth), with trav and isect *both* fitted by
//! least squares over the percents (for a fixed tree the bottom-up SAH is `trav * visits + isect *
//! tests`, linear in them), set beside the thesis's BMW column (docs/THESIS.md).
//!
//! `cargo run --release --example thesis_fit -- [--kinds corners,points]
//!  [--builders sorted:longest:inside,sorted:all:inside,...] [--ratios 1] [--eb 0.5] [--leaf 32]
//!  [--depth 50] [--seeds 1] [--percents 100,50,...] [--detail] [--csv OUT.csv] SCENE.pbrt`
//!
//! `--ratios` are trav/isect for the tree's shape (the `cheaper` reading and the pbrt-style `exact`
//! builder stop by them; `inside` does not depend on them). Prints one summary row per variant: the
//! fitted costs and the mean |ln(ours / thesis)| over the percents of the SAH, the SAH's ratio to
//! 100%, nodes, floor(log2 nodes) + 1 against the thesis's levels, and the deepest leaf + 1 (0 = exact,
//! 0.1 = about 10% off), and whether the bars are met (SAH ratio within 15% at every percent,
//! nodes within 25% at 100, 50, 10 and 1%).

use kdsample::kdtree::{BuildParams, BuilderKind, MaxDepth};
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene};
use kdsample_cli::experiment::THESIS_PERCENTS;
use kdsample_cli::experiment::context::{scene_lines, thesis};

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',').map(|x| x.trim().parse().unwrap_or_else(|_| panic!("bad list element {x:?}"))).collect()
}

/// One tree's figures at one percent (means over the seeds).
#[derive(Clone, Copy, Default)]
struct Point {
    percent: f64,
    /// Expected inner nodes visited and primitives tested per ray through the root (the SAH's parts).
    visits: f64,
    tests: f64,
    nodes: f64,
    deepest: f64,
    seconds: f64,
}

/// The thesis's BMW figures at one percent.
#[derive(Clone, Copy)]
struct Target {
    sah: f64,
    nodes: f64,
    levels: f64,
}

/// Non-negative (trav, isect) minimising the squared relative error of `trav * visits + isect * tests`
/// against the thesis's SAH over the percents.
fn fit_costs(pts: &[(Point, Target)]) -> (f64, f64) {
    let (mut aa, mut ab, mut bb, mut a1, mut b1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, t) in pts {
        let (a, b) = (p.visits / t.sah, p.tests / t.sah);
        aa += a * a;
        ab += a * b;
        bb += b * b;
        a1 += a;
        b1 += b;
    }
    let det = aa * bb - ab * ab;
    if det.abs() > 1e-12 * aa * bb {
        let (x, y) = ((a1 * bb - b1 * ab) / det, (b1 * aa - a1 * ab) / det);
        if x >= 0.0 && y >= 0.0 {
            return (x, y);
        }
    }
    // One cost at zero: the better of the two one-parameter fits.
    let err =
        |x: f64, y: f64| pts.iter().map(|(p, t)| ((x * p.visits + y * p.tests) / t.sah - 1.0).powi(2)).sum::<f64>();
    let (only_trav, only_isect) = ((a1 / aa, 0.0), (0.0, b1 / bb));
    if err(only_trav.0, 0.0) < err(0.0, only_isect.1) { only_trav } else { only_isect }
}

struct Scores {
    trav: f64,
    isect: f64,
    sah: f64,
    ratio: f64,
    /// Largest |ours / thesis - 1| of the SAH's ratio to 100% over the percents.
    ratio_worst: f64,
    nodes: f64,
    /// Largest |ours / thesis - 1| of the nodes at 100, 50, 10 and 1%.
    nodes_worst: f64,
    levels_log2: f64,
    levels_deepest: f64,
    /// The least worst-case |ours / thesis - 1| of the SAH's ratio to 100% that any cost mix gives this
    /// tree shape (the ratio does not depend on the scale), and that mix's trav / (trav + isect).
    ratio_best_worst: f64,
    ratio_best_mix: f64,
}

fn score(pts: &[(Point, Target)]) -> Scores {
    let (trav, isect) = fit_costs(pts);
    let sah = |p: &Point| trav * p.visits + isect * p.tests;
    let lnabs = |a: f64, b: f64| (a / b).ln().abs();
    let k = pts.len() as f64;
    let base = pts.iter().find(|(p, _)| p.percent == 100.0);
    let (mut r, mut rw) = (0.0, 0.0f64);
    if let Some((p100, t100)) = base {
        for (p, t) in pts {
            let (ours, theirs) = (sah(p) / sah(p100), t.sah / t100.sah);
            r += lnabs(ours, theirs) / k;
            rw = rw.max((ours / theirs - 1.0).abs());
        }
    }
    let log2_levels = |n: f64| n.log2().floor() + 1.0;
    let nodes_worst = pts
        .iter()
        .filter(|(p, _)| [100.0, 50.0, 10.0, 1.0].contains(&p.percent))
        .map(|(p, t)| (p.nodes / t.nodes - 1.0).abs())
        .fold(0.0, f64::max);
    // Every mix of the two parts, trav share 0..1 in 1/1000 steps.
    let (mut ratio_best_worst, mut ratio_best_mix) = (f64::NAN, f64::NAN);
    if let Some((p100, t100)) = base {
        for i in 0..=1000 {
            let w = i as f64 / 1000.0;
            let mix = |p: &Point| w * p.visits + (1.0 - w) * p.tests;
            let worst =
                pts.iter().map(|(p, t)| (mix(p) / mix(p100) / (t.sah / t100.sah) - 1.0).abs()).fold(0.0, f64::max);
            if ratio_best_worst.is_nan() || worst < ratio_best_worst {
                (ratio_best_worst, ratio_best_mix) = (worst, w);
            }
        }
    }
    Scores {
        ratio_best_worst,
        ratio_best_mix,
        trav,
        isect,
        sah: pts.iter().map(|(p, t)| lnabs(sah(p), t.sah)).sum::<f64>() / k,
        ratio: if base.is_some() { r } else { f64::NAN },
        ratio_worst: if base.is_some() { rw } else { f64::NAN },
        nodes: pts.iter().map(|(p, t)| lnabs(p.nodes, t.nodes)).sum::<f64>() / k,
        nodes_worst,
        levels_log2: pts.iter().map(|(p, t)| lnabs(log2_levels(p.nodes), t.levels)).sum::<f64>() / k,
        levels_deepest: pts.iter().map(|(p, t)| lnabs(p.deepest + 1.0, t.levels)).sum::<f64>() / k,
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut kinds = "corners,points".to_string();
    let mut builders = "sorted:longest:inside,sorted:all:inside".to_string();
    let (mut ratios, mut ebs, mut leaves, mut depths) = (vec![1.0f32], vec![0.5f32], vec![32u32], vec![50u32]);
    let (mut seeds, mut detail, mut csv) = (1u64, false, None);
    let mut percents = THESIS_PERCENTS.to_vec();
    let mut scene = None;
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--kinds" => kinds = val(),
            "--builders" => builders = val(),
            "--ratios" => ratios = list(&val()),
            "--eb" => ebs = list(&val()),
            "--leaf" => leaves = list(&val()),
            "--depth" => depths = list(&val()),
            "--seeds" => seeds = val().parse().expect("--seeds N"),
            "--percents" => percents = list(&val()),
            "--detail" => detail = true,
            "--csv" => csv = Some(val()),
            _ => scene = Some(a),
        }
    }
    let scene = Scene::load(&scene.expect("give the BMW's .pbrt")).unwrap_or_else(|e| panic!("{e}"));
    let lines = scene_lines(&thesis().expect("data/thesis.json"), "bmw");
    let target = |p: f64| {
        lines.iter().find(|l| l.percent == p).map(|l| Target { sah: l.sah_cost, nodes: l.nodes, levels: l.levels })
    };
    let builders: Vec<BuilderKind> =
        builders.split(',').map(|b| BuilderKind::parse(b).unwrap_or_else(|e| panic!("{e}"))).collect();
    let mut rows = Vec::new();
    for kind in kinds.split(',') {
        let kind_v = match kind {
            "corners" => PrimKind::Corners,
            "points" => PrimKind::Points,
            k => panic!("kind {k}: corners or points"),
        };
        let set = PrimSet::from_scene(&scene, kind_v);
        for &builder in &builders {
            // The `inside` reading's shape does not depend on the costs: one ratio and eb are enough.
            let shape_free = matches!(builder, BuilderKind::Sorted { stop: kdsample::kdtree::SortedStop::Inside, .. });
            let (rs, es) = if shape_free { (&ratios[..1], &ebs[..1]) } else { (&ratios[..], &ebs[..]) };
            for &ratio in rs {
                for &eb in es {
                    for &leaf in &leaves {
                        for &depth in &depths {
                            let params = BuildParams {
                                trav_cost: ratio,
                                isect_cost: 1.0,
                                empty_bonus: eb,
                                leaf_size: leaf,
                                max_depth: MaxDepth::Fixed(depth),
                                max_bad_refines: 1,
                                builder,
                            };
                            let shape = if shape_free { String::new() } else { format!(" trav/isect {ratio} eb {eb}") };
                            let label = format!("{kind} {}{shape} leaf {leaf} depth {depth}", builder.name());
                            let mut pts = Vec::new();
                            for &p in &percents {
                                let mut acc = Point { percent: p, ..Point::default() };
                                for seed in 1..=seeds {
                                    let b = set.sampled(&params, &SampleSpec::new(p, seed), 0).expect("sampled build");
                                    let n = seeds as f64;
                                    acc.visits += b.tree.sah_cost_under(1.0, 0.0) / n;
                                    acc.tests += b.tree.sah_cost_under(0.0, 1.0) / n;
                                    acc.nodes += b.stats.nodes as f64 / n;
                                    acc.deepest += b.stats.max_depth as f64 / n;
                                    acc.seconds += b.stats.build_seconds / n;
                                }
                                if let Some(t) = target(p) {
                                    pts.push((acc, t));
                                }
                            }
                            let s = score(&pts);
                            if detail {
                                print_detail(&label, &pts, &s);
                            }
                            eprintln!(
                                "{label}: trav {:.3} isect {:.3}, SAH {:.3}, ratio {:.3} (worst {:.0}%), nodes {:.3} \
                                 (worst {:.0}%)",
                                s.trav,
                                s.isect,
                                s.sah,
                                s.ratio,
                                100.0 * s.ratio_worst,
                                s.nodes,
                                100.0 * s.nodes_worst
                            );
                            rows.push((label, s));
                        }
                    }
                }
            }
        }
    }
    rows.sort_by(|a, b| (a.1.ratio + a.1.nodes).total_cmp(&(b.1.ratio + b.1.nodes)));
    println!(
        "\n| variant | trav | isect | SAH | SAH / 100% | worst | best mix worst | at trav share | nodes | worst \
         (100/50/10/1) | levels log2 | levels deepest |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (label, s) in &rows {
        println!(
            "| {label} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0}% | {:.0}% | {:.3} | {:.3} | {:.0}% | {:.3} | {:.3} |",
            s.trav,
            s.isect,
            s.sah,
            s.ratio,
            100.0 * s.ratio_worst,
            100.0 * s.ratio_best_worst,
            s.ratio_best_mix,
            s.nodes,
            100.0 * s.nodes_worst,
            s.levels_log2,
            s.levels_deepest
        );
    }
    if let Some(path) = csv {
        let mut w = csv::Writer::from_path(&path).expect("--csv file");
        w.write_record([
            "variant",
            "trav",
            "isect",
            "sah_residual",
            "ratio_residual",
            "ratio_worst",
            "ratio_best_mix_worst",
            "ratio_best_mix_trav_share",
            "nodes_residual",
            "nodes_worst",
            "levels_log2_residual",
            "levels_deepest_residual",
        ])
        .expect("csv");
        for (label, s) in &rows {
            let f = |x: f64| format!("{x:.4}");
            w.write_record([
                label.clone(),
                f(s.trav),
                f(s.isect),
                f(s.sah),
                f(s.ratio),
                f(s.ratio_worst),
                f(s.ratio_best_worst),
                f(s.ratio_best_mix),
                f(s.nodes),
                f(s.nodes_worst),
                f(s.levels_log2),
                f(s.levels_deepest),
            ])
            .expect("csv");
        }
        w.flush().expect("csv");
    }
}

/// A variant's figures per percent beside the thesis's, with the fitted costs.
fn print_detail(label: &str, pts: &[(Point, Target)], s: &Scores) {
    println!("\n### {label}: trav {:.3}, isect {:.3}\n", s.trav, s.isect);
    println!(
        "| percent | SAH | thesis | SAH / 100% | thesis | nodes | thesis | log2 levels | deepest + 1 | thesis | build s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let sah = |p: &Point| s.trav * p.visits + s.isect * p.tests;
    let base = pts.iter().find(|(p, _)| p.percent == 100.0);
    for (p, t) in pts {
        let (r, tr) = base.map_or((f64::NAN, f64::NAN), |(b, tb)| (sah(p) / sah(b), t.sah / tb.sah));
        println!(
            "| {} | {:.2} | {:.2} | {r:.3} | {tr:.3} | {:.0} | {:.0} | {} | {:.0} | {} | {:.2} |",
            p.percent,
            sah(p),
            t.sah,
            p.nodes,
            t.nodes,
            p.nodes.log2().floor() + 1.0,
            p.deepest + 1.0,
            t.levels,
            p.seconds
        );
    }
}
