//! `kdsample calibrate`, the `fast` preset, SAH under named cost models, and `bench`'s ray types and
//! preset lists, end to end on tiny built-ins.

use std::process::{Command, Output};

use kdsample::kdtree::stats::{COST_MODELS, MITSUBA, PBRT_V3, PBRT_V4};
use kdsample::kdtree::{BuildParams, KdTree, Preset, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample_cli::bench::{self, ViewRays};
use kdsample_cli::calibrate::{self, Options};
use kdsample_cli::experiment::trace::{TraceRays, scene_view};

fn kdsample(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

fn soup(spec: &str) -> Vec<[glam::Vec3; 3]> {
    Scene::load(spec).unwrap().triangle_soup()
}

#[test]
fn calibration_of_a_tiny_builtin_fits_every_shape_and_ray_type() {
    let c = calibrate::run(&["builtin:mountain:5".into()], &Options { view: 48, runs: 1, quiet: true }).unwrap();
    let shapes = calibrate::shapes(2048).len();
    assert_eq!(c.samples.len(), 2 * shapes, "one primary and one shadow sample per tree");
    assert!(c.r_squared.is_finite() && c.r_squared <= 1.0 && c.with_intercept.r_squared.is_finite());
    assert!(c.seconds_per_node.is_finite() && c.seconds_per_test.is_finite());
    assert!(c.samples.iter().all(|s| s.seconds_per_ray > 0.0 && s.nodes_per_ray > 0.0 && s.rays > 0));
    let text = c.render();
    assert!(text.contains("trav:isect ratio") && text.contains("R^2"), "{text}");
}

#[test]
fn calibrate_json_has_the_stable_field_names() {
    let v = json(&kdsample(&["calibrate", "builtin:mountain:4", "--view", "24", "--runs", "1", "--json", "--quiet"]));
    for k in [
        "seconds_per_node",
        "seconds_per_test",
        "seconds_per_ray_fixed",
        "r_squared",
        "trav_isect_ratio",
        "with_intercept",
        "samples",
        "view",
        "clock",
    ] {
        assert!(v.get(k).is_some(), "calibrate --json lacks {k}");
    }
    let s = &v["samples"][0];
    for k in ["scene", "tree", "ray_type", "nodes_per_ray", "tests_per_ray", "seconds_per_ray", "params"] {
        assert!(s.get(k).is_some(), "sample lacks {k}");
    }
}

#[test]
fn calibrate_rejects_bad_views_and_missing_scenes_without_panicking() {
    for (args, want) in [
        (vec!["calibrate", "builtin:mountain:3", "--view", "0"], "--view 0"),
        (vec!["calibrate", "builtin:mountain:3", "--runs", "0"], "--runs"),
        (vec!["calibrate", "no/such/file.ply"], "no/such/file.ply"),
        (vec!["calibrate", "builtin:mountain:3", "--threads", "0"], "--threads"),
    ] {
        let o = kdsample(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want) && !err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn sah_under_a_model_is_linear_in_its_costs_and_matches_the_trees_own() {
    let tris = soup("builtin:mountain:5");
    for params in [BuildParams::pbrt(), BuildParams::thesis(), BuildParams::preset(Preset::Fast)] {
        let tree = KdTree::build(&Triangles(&tris), &params);
        let s = tree.stats(tris.len(), 0);
        let own = tree.sah_cost_under(params.trav_cost as f64, params.isect_cost as f64);
        assert!((own - s.sah_cost).abs() <= 1e-9 * s.sah_cost, "{own} vs {}", s.sah_cost);
        let (a, b) = (tree.sah_cost_under(1.0, 0.0), tree.sah_cost_under(0.0, 1.0));
        for m in COST_MODELS {
            let named = s.sah_costs.get(m.name).unwrap();
            assert!((named - (m.trav * a + m.isect * b)).abs() <= 1e-9 * named, "{}", m.name);
        }
        assert!(s.sah_costs.pbrt_v3 > s.sah_costs.pbrt_v4, "isect 80 costs more than isect 5");
    }
}

#[test]
fn named_cost_models_are_the_renderers_defaults() {
    assert_eq!((PBRT_V3.trav, PBRT_V3.isect), (1.0, 80.0));
    assert_eq!((PBRT_V4.trav, PBRT_V4.isect), (1.0, 5.0));
    assert_eq!((MITSUBA.trav, MITSUBA.isect), (15.0, 20.0));
}

#[test]
fn build_json_gives_sah_under_every_named_model_and_keeps_sah_cost() {
    let v = json(&kdsample(&["build", "builtin:mountain:4", "--preset", "pbrt", "--json"]));
    assert!(v["sah_cost"].is_number());
    for k in ["pbrt_v3", "pbrt_v4", "mitsuba", "calibrated"] {
        assert!(v["sah_costs"][k].as_f64().is_some_and(|x| x > 0.0), "sah_costs lacks {k}");
    }
    // The pbrt preset's own SAH is pbrt-v3's model.
    let (own, v3) = (v["sah_cost"].as_f64().unwrap(), v["sah_costs"]["pbrt_v3"].as_f64().unwrap());
    assert!((own - v3).abs() <= 1e-9 * own, "{own} vs {v3}");
}

#[test]
fn fast_preset_builds_exact_trees_with_fatter_leaves_than_pbrt() {
    let fast = BuildParams::preset(Preset::Fast);
    assert!(fast.validate().is_ok());
    assert_eq!(Preset::Fast.name(), "fast");
    let tris = soup("builtin:mountain:6");
    let f = KdTree::build(&Triangles(&tris), &fast).stats(tris.len(), 0);
    let p = KdTree::build(&Triangles(&tris), &BuildParams::pbrt()).stats(tris.len(), 0);
    assert!(f.leaves < p.leaves, "fast {} leaves vs pbrt {}", f.leaves, p.leaves);
    let o = kdsample(&["verify", "builtin:mountain:5", "--preset", "fast", "--rays", "3000"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("0 mismatches"), "{out}");
}

#[test]
fn bench_rays_are_the_experiments_rays() {
    let tris = soup("builtin:mountain:5");
    let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
    let ours = ViewRays::of_tree(&accel, &tris);
    // The experiment's default view (auto) of a scene without a camera whose box is not flat.
    let bounds = kdsample::geometry::Aabb::from_points(tris.iter().flatten());
    let (view, name) = scene_view(None, &bounds, &Default::default(), 1024).unwrap();
    assert_eq!(name, "standard view");
    let theirs = TraceRays::new(&accel, &tris, &view);
    assert!(!ours.bounce.is_empty() && ours.bounce.len() <= ours.shadow.len());
    assert_eq!(ours.primary, theirs.primary);
    assert_eq!(ours.shadow, theirs.shadow);
    assert_eq!(ours.bounce, theirs.bounce);
}

#[test]
fn bench_reports_bounce_rays_and_keeps_its_fields() {
    let tris = soup("builtin:mountain:4");
    let r = bench::run("builtin:mountain:4", &tris, &BuildParams::pbrt(), 1, None).unwrap();
    assert!(r.bounce_rays > 0 && r.bounce_mrays_1t > 0.0 && r.bounce_nodes_per_ray > 0.0);
    assert!((0.0..=1.0).contains(&r.bounce_hit_fraction));
    let v = serde_json::to_value(&r).unwrap();
    for k in [
        "primary_mrays_1t",
        "shadow_mrays_1t",
        "primary_mrays",
        "shadow_mrays",
        "hit_fraction",
        "nodes_per_ray",
        "tests_per_ray",
        "threads",
        "bounce_mrays_1t",
        "bounce_mrays",
        "bounce_rays",
        "bounce_nodes_per_ray",
        "bounce_tests_per_ray",
    ] {
        assert!(v.get(k).is_some(), "bench --json lacks {k}");
    }
    assert!(v.get("preset").is_none(), "a single-preset report is as before");
}

#[test]
fn bench_with_a_preset_list_prints_one_report_per_preset() {
    let v = json(&kdsample(&["bench", "builtin:mountain:3", "--preset", "fast,pbrt", "--repeat", "1", "--json"]));
    let p = v["presets"].as_array().expect("presets array");
    assert_eq!(p.len(), 2);
    assert_eq!((p[0]["preset"].as_str(), p[1]["preset"].as_str()), (Some("fast"), Some("pbrt")));
    assert_eq!(p[0]["hit_fraction"], p[1]["hit_fraction"], "exact trees hit the same rays");
    assert_eq!(p[0]["bounce_rays"], p[1]["bounce_rays"], "and place the same bounce rays");
}

#[test]
fn bench_peers_with_a_preset_list_gives_a_table_per_preset_in_120_columns() {
    let args = ["bench", "builtin:mountain:3", "--preset", "fast,pbrt", "--peers", "pbrt3-kd", "--repeat", "1"];
    let v = json(&kdsample(&[&args[..], &["--json"]].concat()));
    let p = v["presets"].as_array().expect("presets array");
    assert_eq!(p.len(), 2);
    for t in p {
        assert_eq!(t["rows"][0]["name"], "kdsample");
        assert!(t["rows"][0]["bounce_mrays_1t"].is_number() && t["rows"][1]["ratios"]["bounce_mrays_1t"].is_number());
        assert!(t.get("vs_embree").is_none(), "no Embree row, no ratio to it");
    }
    let o = kdsample(&args);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("ratio to kd fast") && text.contains("ratio to kd pbrt"), "{text}");
    assert!(text.contains("preset fast") && text.contains("bounce rays"), "{text}");
    assert!(text.lines().all(|l| l.len() <= 120), "{text}");
}

#[test]
fn only_bench_takes_a_preset_list() {
    let o = kdsample(&["build", "builtin:mountain:3", "--preset", "fast,pbrt"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("takes one preset") && !err.contains("panicked"), "{err}");
    let o = kdsample(&["bench", "builtin:mountain:3", "--preset", "fast,nope"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("nope"));
}
