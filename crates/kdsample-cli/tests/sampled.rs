//! Sampled construction: p = 100 is the full build, the same seed gives the same tree, refilled trees
//! hold every primitive and trace exactly like brute force, and the CLI reports the pipeline's fields.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;

use std::process::Command;

use kdsample::kdtree::{BuildParams, KdTree, Points, Preset, TreeStats, TriangleAccel, Triangles};
use kdsample::sample::{DepthFrom, Mode, PrimSet, SampleSpec, sampled_points, sampled_triangles};
use kdsample::scene::{PrimKind, Scene};
use kdsample::verify::{make_rays, verify};

const SMALL: [&str; 2] = ["builtin:tetra:5", "builtin:mountain:6"];

/// The shared mesh used by these tests, or `None` (printing "skipped") when it is absent.
fn shared_mesh() -> Option<String> {
    common::shared_scene("cow.obj")
}

fn scenes() -> Vec<String> {
    let mut v: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    v.extend(shared_mesh());
    v
}

fn spec(percent: f64, seed: u64) -> SampleSpec {
    SampleSpec::new(percent, seed)
}

fn without_time(mut s: TreeStats) -> TreeStats {
    s.build_seconds = 0.0;
    s
}

#[test]
fn full_percent_equals_full_build_for_both_kinds_presets_and_modes() {
    for name in scenes() {
        let scene = Scene::load(&name).unwrap();
        for kind in [PrimKind::Triangles, PrimKind::Points] {
            let set = PrimSet::from_scene(&scene, kind);
            for params in [BuildParams::pbrt(), BuildParams::thesis()] {
                let full = set.build_full(&params);
                let full_stats = full.stats(set.len(), scene.degenerate_skipped);
                for spec in [spec(100.0, 5), spec(100.0, 5).refined()] {
                    let s = set.sampled(&params, &spec, scene.degenerate_skipped).unwrap();
                    assert_eq!(
                        without_time(s.stats),
                        without_time(full_stats.clone()),
                        "{name} {kind} {:?}",
                        spec.mode
                    );
                    assert_eq!(s.tree.nodes(), full.nodes(), "{name} {kind} {:?}", spec.mode);
                    assert_eq!(s.tree.prim_indices(), full.prim_indices(), "{name} {kind} {:?}", spec.mode);
                    assert_eq!(s.info.sample_size, set.len());
                    assert_eq!((s.info.refine, s.info.refined_leaves), (spec.mode == Mode::Refine, 0));
                }
            }
        }
    }
}

#[test]
fn same_seed_gives_same_tree_and_other_seeds_differ() {
    let scene = Scene::load("builtin:mountain:6").unwrap();
    let tris = scene.triangle_soup();
    let p = BuildParams::pbrt();
    let a = sampled_triangles(&tris, &p, &spec(10.0, 3)).unwrap();
    let b = sampled_triangles(&tris, &p, &spec(10.0, 3)).unwrap();
    let c = sampled_triangles(&tris, &p, &spec(10.0, 4)).unwrap();
    assert_eq!(without_time(a.stats.clone()), without_time(b.stats));
    assert_eq!(a.tree.nodes(), b.tree.nodes());
    assert_eq!(a.tree.prim_indices(), b.tree.prim_indices());
    assert_ne!(a.tree.nodes(), c.tree.nodes());
}

#[test]
fn sampled_trees_verify_with_zero_mismatches() {
    for name in scenes() {
        let scene = Scene::load(&name).unwrap();
        let tris = scene.triangle_soup();
        let rays = make_rays(&tris, &scene.bounds, 400, 11);
        for params in [BuildParams::pbrt(), BuildParams::thesis()] {
            for percent in [30.0, 1.0] {
                let b = sampled_triangles(&tris, &params, &spec(percent, 2)).unwrap();
                let accel = TriangleAccel::new(b.tree, &tris);
                let bad = verify(&accel, &tris, &rays);
                assert!(bad.is_empty(), "{name} at {percent}%: {} mismatches, first {:?}", bad.len(), bad.first());
            }
        }
    }
}

#[test]
fn refined_trees_verify_and_cost_about_the_full_build() {
    for name in scenes() {
        let scene = Scene::load(&name).unwrap();
        let tris = scene.triangle_soup();
        let rays = make_rays(&tris, &scene.bounds, 400, 12);
        for params in [BuildParams::pbrt(), BuildParams::preset(Preset::ThesisPbrt), BuildParams::thesis()] {
            let full = KdTree::build(&Triangles(&tris), &params).stats(tris.len(), 0).sah_cost;
            for percent in [30.0, 1.0] {
                let refill = sampled_triangles(&tris, &params, &spec(percent, 2)).unwrap();
                let b = sampled_triangles(&tris, &params, &spec(percent, 2).refined()).unwrap();
                assert!(b.info.refine && b.info.refined_leaves > 0, "{name} at {percent}%: nothing refined");
                // Refining brings the SAH back near the full build's (a seed-dependent top; generous bound).
                // Not for the thesis's sorted builder: its index splits do not minimise the SAH, so its
                // full build may cost more than a refilled sample's tree; it must only be exact.
                let (s, r) = (b.stats.sah_cost, refill.stats.sah_cost);
                let sah_builder = !params.builder.is_sorted();
                assert!(
                    !sah_builder || (s <= 1.5 * full && s <= r),
                    "{name} at {percent}%: SAH {s} vs full {full}, refill {r}"
                );
                let accel = TriangleAccel::new(b.tree, &tris);
                let bad = verify(&accel, &tris, &rays);
                assert!(
                    bad.is_empty(),
                    "{name} at {percent}% refined: {} mismatches, first {:?}",
                    bad.len(),
                    bad.first()
                );
            }
        }
    }
}

#[test]
fn refilled_tree_holds_every_primitive() {
    let scene = Scene::load("builtin:tetra:5").unwrap();
    let pts = scene.unique_points();
    let tris = scene.triangle_soup();
    for percent in [30.0, 2.0] {
        let b = sampled_points(&pts, &BuildParams::thesis(), &spec(percent, 1)).unwrap();
        assert_eq!(b.stats.prim_refs, pts.len(), "every point in exactly one leaf");
        let mut seen = b.tree.prim_indices().to_vec();
        seen.sort_unstable();
        assert_eq!(seen, (0..pts.len() as u32).collect::<Vec<_>>());
        let t = sampled_triangles(&tris, &BuildParams::pbrt(), &spec(percent, 1)).unwrap();
        let mut seen = t.tree.prim_indices().to_vec();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), tris.len(), "every triangle in some leaf");
        assert_eq!(t.stats.primitives, tris.len());
    }
    // Refilling with the build's own points reproduces the tree.
    let mut tree = KdTree::build(&Points(&pts), &BuildParams::thesis());
    let before = tree.stats(pts.len(), 0);
    tree.refill(&Points(&pts));
    assert_eq!(without_time(tree.stats(pts.len(), 0)), without_time(before));
}

#[test]
fn depth_rule_uses_sample_or_full_count() {
    let scene = Scene::load("builtin:mountain:6").unwrap();
    let tris = scene.triangle_soup();
    let p = BuildParams::pbrt();
    let s = sampled_triangles(&tris, &p, &spec(1.0, 1)).unwrap();
    let f = sampled_triangles(&tris, &p, &SampleSpec { depth_from: DepthFrom::Full, ..spec(1.0, 1) }).unwrap();
    assert_eq!(s.tree.max_depth_limit(), p.max_depth_for(s.info.sample_size));
    assert_eq!(f.tree.max_depth_limit(), p.max_depth_for(tris.len()));
    assert!(f.tree.max_depth_limit() > s.tree.max_depth_limit());
}

#[test]
fn percent_outside_range_is_rejected() {
    let tris = Scene::load("builtin:tetra:2").unwrap().triangle_soup();
    for p in [0.0, -3.0, 101.0, f64::NAN] {
        let e = sampled_triangles(&tris, &BuildParams::pbrt(), &spec(p, 1)).err().expect("error");
        assert!(e.to_string().contains("percent"), "{e}");
    }
}

fn kdsample(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

#[test]
fn build_sample_json_has_pipeline_fields_and_describes_refilled_tree() {
    // No --preset: the default for triangles, `fast`.
    let out = kdsample(&["build", "builtin:tetra:5", "--sample", "10", "--seed", "4", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for f in [
        "sample_percent",
        "sample_size",
        "seed",
        "depth_from",
        "sample_seconds",
        "refill_seconds",
        "cost_seconds",
        "total_seconds",
        "build_seconds",
        "sah_cost",
        "nodes",
    ] {
        assert!(v.get(f).is_some(), "missing {f}");
    }
    assert_eq!(v["sample_percent"], 10.0);
    assert_eq!(v["seed"], 4);
    assert_eq!(v["depth_from"], "sample");
    assert_eq!(v["primitives"], 4096);
    assert_eq!(v["sample_size"], 410);
    let tris = Scene::load("builtin:tetra:5").unwrap().triangle_soup();
    let lib = sampled_triangles(&tris, &BuildParams::fast(), &spec(10.0, 4)).unwrap();
    assert_eq!(v["nodes"], lib.stats.nodes);
    assert_eq!(v["sah_cost"], lib.stats.sah_cost);
}

#[test]
fn verify_sample_reports_zero_mismatches() {
    let out = kdsample(&["verify", "builtin:mountain:5", "--sample", "5", "--rays", "2000"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("verified 2000 rays, 0 mismatches"), "{stdout}");
}

#[test]
fn bad_sample_flag_is_an_error_not_a_panic() {
    let out = kdsample(&["build", "builtin:tetra:3", "--sample", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sample percent"));
}

#[test]
fn partitioned_refill_equals_refill_by_descent_exactly() {
    use kdsample::geometry::Aabb;
    use kdsample::kdtree::Primitives;
    use kdsample::sample::sample_indices;
    fn check<P: Primitives>(name: &str, full: &P, sub: &P, params: &BuildParams) {
        let mut a = KdTree::build(sub, params);
        a.set_bounds((0..full.len() as u32).fold(Aabb::EMPTY, |b, i| b.union(full.bounds(i))));
        let mut b = a.clone();
        a.refill_by_descent(full);
        b.refill(full);
        assert_eq!(a.nodes(), b.nodes(), "{name}");
        assert_eq!(a.prim_indices(), b.prim_indices(), "{name}");
    }
    for name in scenes() {
        let scene = Scene::load(&name).unwrap();
        let tris = scene.triangle_soup();
        let pts = scene.unique_points();
        for percent in [100.0, 20.0, 1.0] {
            let ti: Vec<[glam::Vec3; 3]> =
                sample_indices(tris.len(), percent, 9).iter().map(|&i| tris[i as usize]).collect();
            let pi: Vec<glam::Vec3> = sample_indices(pts.len(), percent, 9).iter().map(|&i| pts[i as usize]).collect();
            for params in [BuildParams::pbrt(), BuildParams::thesis()] {
                check(&name, &Triangles(&tris), &Triangles(&ti), &params);
                check(&name, &Points(&pts), &Points(&pi), &params);
            }
        }
    }
}

#[test]
fn cutting_a_full_build_refilling_and_refining_reproduces_it() {
    for name in scenes() {
        let tris = Scene::load(&name).unwrap().triangle_soup();
        // The SAH sweep's builders only: the thesis's sorted builder shapes a node from its own box
        // centres, and a refilled leaf holds the straddlers its index partition never saw there.
        for params in [BuildParams::pbrt(), BuildParams::preset(Preset::ThesisPbrt)] {
            let full = KdTree::build(&Triangles(&tris), &params);
            let mut differ = Vec::new();
            for levels in [0, 1, 3, 6, 10, 14, 20] {
                let mut t = KdTree::build_with_max_depth(&Triangles(&tris), &params, levels);
                let filled = t.refill_tightening(&Triangles(&tris));
                t.refine(&Triangles(&tris), &params, full.max_depth_limit(), &filled);
                if (&t.nodes(), &t.prim_indices()) != (&full.nodes(), &full.prim_indices()) {
                    differ.push((levels, t.nodes().len(), full.nodes().len()));
                }
            }
            assert!(
                differ.is_empty(),
                "{name}: cut at (levels, nodes, full nodes) {differ:?} differs from the full build"
            );
        }
    }
}

#[test]
fn build_refine_json_reports_refine_stage_and_matches_the_library() {
    let out = kdsample(&["build", "builtin:mountain:6", "--sample", "5", "--refine", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["refine"], true);
    assert!(v["refined_leaves"].as_u64().unwrap() > 0);
    let stages = ["sample_seconds", "sample_build_seconds", "refill_seconds", "refine_seconds", "cost_seconds"];
    let sum: f64 = stages.iter().map(|f| v[f].as_f64().unwrap_or_else(|| panic!("missing {f}"))).sum();
    assert!(v["total_seconds"].as_f64().unwrap() >= sum * 0.999, "total covers every stage");
    assert_eq!(v["build_seconds"], v["total_seconds"], "a sampled build's time is the whole construction's");
    assert_eq!(v["stage_seconds"]["sample"], v["sample_seconds"]);
    let tris = Scene::load("builtin:mountain:6").unwrap().triangle_soup();
    let lib = sampled_triangles(&tris, &BuildParams::fast(), &spec(5.0, 1).refined()).unwrap();
    assert_eq!((v["nodes"].as_u64(), v["sah_cost"].as_f64()), (Some(lib.stats.nodes as u64), Some(lib.stats.sah_cost)));
    let plain = kdsample(&["build", "builtin:mountain:6", "--sample", "5", "--json"]);
    let p: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    assert_eq!((p["refine"].as_bool(), p["refine_seconds"].as_f64()), (Some(false), Some(0.0)));
}

#[test]
fn build_main_line_reports_the_whole_sampled_construction() {
    for mode in [&["--sample", "10"][..], &["--sample", "10", "--refine"][..]] {
        let out = kdsample(&[&["build", "builtin:mountain:6", "--preset", "fast"][..], mode].concat());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
        let secs = |prefix: &str, after: &str| -> f64 {
            let line = text.lines().find(|l| l.trim_start().starts_with(prefix)).unwrap_or_else(|| panic!("{text}"));
            let rest = line.split(after).nth(1).unwrap_or_else(|| panic!("{line}"));
            rest.split_whitespace().next().unwrap().trim_end_matches(',').parse().unwrap()
        };
        let (build, total) = (secs("build ", "build"), secs("stages ", "total"));
        assert!(text.contains("whole construction, stages below"), "{text}");
        assert!((build - total).abs() <= 0.0011, "main line {build} s, stages total {total} s:\n{text}");
        assert!(text.contains("sample's tree"), "{text}");
    }
}

#[test]
fn refine_without_sample_and_bad_top_rule_are_clear_errors() {
    let out = kdsample(&["build", "builtin:tetra:3", "--refine"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--refine refines a sampled build"));
    let out = kdsample(&["verify", "builtin:tetra:3", "--sample", "10", "--refine", "--refine-top", "levels:x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("refine top rule"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bench_with_sample_and_refine_traces_the_refined_tree() {
    let out = kdsample(&["bench", "builtin:mountain:5", "--sample", "10", "--refine", "--repeat", "1", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["refine"].as_bool(), v["sample_percent"].as_f64()), (Some(true), Some(10.0)));
    assert_eq!(v["build_seconds"], v["total_seconds"], "one build: its pipeline's wall time");
    let full = kdsample(&["bench", "builtin:mountain:5", "--repeat", "1", "--json"]);
    let f: serde_json::Value = serde_json::from_slice(&full.stdout).unwrap();
    assert_eq!(v["hit_fraction"], f["hit_fraction"], "the refined tree finds the same hits");
}

#[test]
fn verify_refine_reports_zero_mismatches_for_both_kinds() {
    for kind in ["triangles", "points"] {
        let out =
            kdsample(&["verify", "builtin:tetra:4", "--kind", kind, "--sample", "3", "--refine", "--rays", "2000"]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains(" 0 mismatches"), "{stdout}");
    }
}
