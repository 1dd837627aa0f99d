//! Fits the `thesis` preset's cost constants: the thesis's method (refill mode) on the BMW at its 11
//! percents for each kind and candidate constants, set beside the thesis's BMW column.
//!
//! `cargo run --release --example thesis_fit -- [--kinds corners,points] [--isect 1,80] [--eb 0.5,0]
//!  [--leaf 32] [--seeds 1] [--percents 100,50,...] SCENE.pbrt`
//!
//! Prints per setting a markdown table (ours beside the thesis's) and one summary row: the mean absolute
//! log ratio ours / thesis of SAH, nodes and levels over the percents (0 = exact; 0.1 = about 10% off),
//! and of the SAH's ratio to 100%.

use kdsample::kdtree::BuildParams;
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene};
use kdsample_cli::experiment::THESIS_PERCENTS;
use kdsample_cli::experiment::report::thesis;
use kdsample_cli::experiment::thesis_table::scene_lines;

fn list<T: std::str::FromStr>(s: &str) -> Vec<T> {
    s.split(',').map(|x| x.trim().parse().unwrap_or_else(|_| panic!("bad list element {x:?}"))).collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (mut kinds, mut isects, mut ebs, mut leaves) =
        ("corners,points".to_string(), vec![1.0f32, 80.0], vec![0.5f32, 0.0], vec![32u32]);
    let mut seeds = 1u64;
    let mut percents = THESIS_PERCENTS.to_vec();
    let mut scene = None;
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--kinds" => kinds = val(),
            "--isect" => isects = list(&val()),
            "--eb" => ebs = list(&val()),
            "--leaf" => leaves = list(&val()),
            "--seeds" => seeds = val().parse().expect("--seeds N"),
            "--percents" => percents = list(&val()),
            _ => scene = Some(a),
        }
    }
    let scene = Scene::load(&scene.expect("give the BMW's .pbrt")).unwrap_or_else(|e| panic!("{e}"));
    let lines = scene_lines(&thesis().expect("data/thesis.json"), "bmw");
    let thesis_bmw = |p: f64| lines.iter().find(|l| l.percent == p);
    let mut summary = Vec::new();
    for kind in kinds.split(',') {
        let kind = match kind {
            "corners" => PrimKind::Corners,
            "points" => PrimKind::Points,
            k => panic!("kind {k}: corners or points"),
        };
        let set = PrimSet::from_scene(&scene, kind);
        for &isect in &isects {
            for &eb in &ebs {
                for &leaf in &leaves {
                    let params = BuildParams {
                        isect_cost: isect,
                        trav_cost: 1.0,
                        empty_bonus: eb,
                        leaf_size: leaf,
                        ..BuildParams::thesis()
                    };
                    let label = format!("{kind} isect {isect} trav 1 eb {eb} leaf {leaf}");
                    println!("\n### {label} ({} primitives)\n", set.len());
                    println!(
                        "| percent | SAH | thesis | nodes | thesis | levels | thesis | SAH / 100% | thesis | build s |"
                    );
                    println!("|---|---|---|---|---|---|---|---|---|---|");
                    let mut lines = Vec::new();
                    for &p in &percents {
                        let mut v = Vec::new();
                        for seed in 1..=seeds {
                            let b = set.sampled(&params, &SampleSpec::new(p, seed), 0).expect("sampled build");
                            v.push((
                                b.stats.sah_cost,
                                b.stats.nodes as f64,
                                b.stats.max_depth as f64,
                                b.stats.build_seconds,
                            ));
                        }
                        let n = v.len() as f64;
                        let m = v.iter().fold((0.0, 0.0, 0.0, 0.0), |a, x| {
                            (a.0 + x.0 / n, a.1 + x.1 / n, a.2 + x.2 / n, a.3 + x.3 / n)
                        });
                        lines.push((p, m));
                    }
                    let ours100 = lines.iter().find(|l| l.0 == 100.0).map(|l| l.1.0);
                    let t100 = thesis_bmw(100.0).map(|t| t.sah_cost);
                    let (mut es, mut en, mut el, mut er, mut k) = (0.0, 0.0, 0.0, 0.0, 0.0);
                    for &(p, (sah, nodes, levels, secs)) in &lines {
                        let Some(t) = thesis_bmw(p) else { continue };
                        let r = ours100.map(|o| sah / o);
                        let tr = t100.map(|o| t.sah_cost / o);
                        println!(
                            "| {p} | {sah:.3} | {:.3} | {nodes:.0} | {} | {levels:.1} | {} | {} | {} | {secs:.2} |",
                            t.sah_cost,
                            t.nodes,
                            t.levels,
                            r.map_or("-".into(), |r| format!("{r:.3}")),
                            tr.map_or("-".into(), |r| format!("{r:.3}")),
                        );
                        es += (sah / t.sah_cost).ln().abs();
                        en += (nodes / t.nodes).ln().abs();
                        el += (levels / t.levels).ln().abs();
                        if let (Some(r), Some(tr)) = (r, tr) {
                            er += (r / tr).ln().abs();
                        }
                        k += 1.0;
                    }
                    summary.push(format!(
                        "| {label} | {:.3} | {:.3} | {:.3} | {:.3} |",
                        es / k,
                        en / k,
                        el / k,
                        er / k
                    ));
                }
            }
        }
    }
    println!("\n| setting | SAH | nodes | levels | SAH / 100% |");
    println!("|---|---|---|---|---|");
    for s in summary {
        println!("{s}");
    }
}
