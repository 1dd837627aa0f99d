//! The peers of `kdsample bench --peers`: pbrt-v3's builder makes exact trees by pbrt's rules, the peer
//! table's ratios and agreement line, `--peers` parsing, and (with `--features embree`) the Embree FFI.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;

use glam::Vec3;
use kdsample::kdtree::{BuildParams, KdTree, TriangleAccel, Triangles};
use kdsample::scene::Scene;
use kdsample::verify::{make_rays, verify};
use kdsample_cli::bench::{PeerRatios, PeerRow, PeerTable};
use kdsample_cli::peers::{self, Peer, pbrt3};

/// A shared scene's path, or `None` (reported as skipped) when `../shared/scenes` lacks it.
fn shared(name: &str) -> Option<String> {
    common::shared_scene(name)
}

fn assert_exact(spec: &str, rays: usize) {
    let scene = Scene::load(spec).unwrap_or_else(|e| panic!("{e}"));
    let tris = scene.triangle_soup();
    let accel = TriangleAccel::new(pbrt3::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
    let rs = make_rays(&tris, &scene.bounds, rays, 11);
    let bad = verify(&accel, &tris, &rs);
    assert!(bad.is_empty(), "{spec}: {} mismatches, first {:?}", bad.len(), bad.first());
}

#[test]
fn pbrt3_trees_hit_what_brute_force_hits() {
    for spec in ["builtin:mountain:5", "builtin:city:1", "builtin:tetra:4", "builtin:gears:1"] {
        assert_exact(spec, 1500);
    }
    for name in ["dragon_vrip_res4.ply.gz", "teapot.obj"] {
        if let Some(p) = shared(name) {
            assert_exact(&p, 1500);
        }
    }
}

#[test]
fn pbrt3_splits_two_separate_triangles_at_the_first_cheapest_edge() {
    // Edges along x: 0 start, 1 end, 2 start, 3 end. Splits at 1 and 2 cost the same (81 < 160 for a
    // leaf); pbrt keeps the first (strict `cost < bestCost`), then makes one-primitive leaves.
    let tris = [
        [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
        [Vec3::new(2.0, 0.0, 0.0), Vec3::new(3.0, 0.0, 0.0), Vec3::new(3.0, 1.0, 0.0)],
    ];
    let t = pbrt3::build(&Triangles(&tris), &BuildParams::pbrt());
    assert_eq!(t.nodes().len(), 3);
    let root = t.nodes()[0];
    assert!(!root.is_leaf());
    assert_eq!((root.axis(), root.split(), root.above_child()), (0, 1.0, 2));
    assert_eq!(t.leaf_prims(&t.nodes()[1]), &[0]);
    assert_eq!(t.leaf_prims(&t.nodes()[2]), &[1]);
    assert_eq!(t.stats(2, 0).sah_cost, 1.0 + 80.0 / 3.0 + 160.0 / 3.0);
}

#[test]
fn pbrt3_applies_pbrts_depth_rule_and_leaf_size() {
    let scene = Scene::load("builtin:mountain:4").unwrap();
    let tris = scene.triangle_soup();
    let p = BuildParams::pbrt();
    let t = pbrt3::build(&Triangles(&tris), &p);
    let s = t.stats(tris.len(), 0);
    // 512 triangles: round(8 + 1.3 * 9) = 20.
    assert_eq!(t.max_depth_limit(), 20);
    assert!(s.max_depth <= 20);
    assert_eq!(s.nodes, s.inner_nodes + s.leaves);
    assert_eq!(s.leaves, s.inner_nodes + 1);
    // Unclipped bounds: every primitive is referenced at least once.
    let mut seen = vec![false; tris.len()];
    t.prim_indices().iter().for_each(|&i| seen[i as usize] = true);
    assert!(seen.iter().all(|&x| x));
}

/// pbrt-v3's builder (unclipped boxes, one axis) against the event builder (clipped boxes, all axes).
fn sah_ratio(spec: &str) -> f64 {
    let scene = Scene::load(spec).unwrap_or_else(|e| panic!("{e}"));
    let tris = scene.triangle_soup();
    let p = BuildParams::pbrt();
    let ours = KdTree::build(&Triangles(&tris), &p).stats(tris.len(), 0).sah_cost;
    let theirs = pbrt3::build(&Triangles(&tris), &p).stats(tris.len(), 0).sah_cost;
    theirs / ours
}

#[test]
fn pbrt3_sah_cost_is_higher_than_kdsamples_on_modelled_meshes() {
    // Measured: 5.3x (mountain:6), 2.9x (city:8), 3.1x (teapot), 1.26x (cow). On dense scans the pbrt
    // tree is *lower* (bunny 0.78x, dragon 0.77x): there kdsample's leaves pile up at pbrt's depth limit.
    for spec in ["builtin:mountain:6", "builtin:city:8"] {
        let r = sah_ratio(spec);
        assert!(r >= 1.0, "{spec}: pbrt3 SAH / kdsample SAH = {r}");
    }
    for name in ["teapot.obj", "cow.obj"] {
        if let Some(p) = shared(name) {
            let r = sah_ratio(&p);
            assert!(r >= 1.0, "{name}: pbrt3 SAH / kdsample SAH = {r}");
        }
    }
}

#[test]
fn peers_list_parses_names_and_rejects_unknown_ones() {
    assert_eq!(peers::parse_list("pbrt3-kd").unwrap(), vec![Peer::Pbrt3Kd]);
    assert_eq!(peers::parse_list("pbrt3-kd, pbrt3-kd,").unwrap(), vec![Peer::Pbrt3Kd]);
    let e = peers::parse_list("bvh").unwrap_err().to_string();
    assert!(e.contains("unknown peer") && e.contains("bvh"), "{e}");
    assert!(peers::parse_list(",").is_err());
    let embree = peers::parse_list("embree,pbrt3-kd");
    let packets = peers::parse_list("packets").unwrap();
    if peers::EMBREE_AVAILABLE {
        assert_eq!(embree.unwrap(), vec![Peer::EmbreeMedium, Peer::EmbreeHigh, Peer::Pbrt3Kd]);
        assert_eq!(packets, vec![Peer::KdPackets, Peer::EmbreeMedium8, Peer::EmbreeHigh8]);
    } else {
        assert!(embree.unwrap_err().to_string().contains("--features embree"));
        assert_eq!(packets, vec![Peer::KdPackets]);
    }
}

#[test]
fn packet_rows_are_compared_with_embrees_packet_rows_only() {
    let rows = vec![
        row("kdsample", 1.0, 4.0, 0.3),
        row("embree-medium", 0.5, 8.0, 0.3),
        row("kdsample-8", 1.0, 10.0, 0.3),
        row("embree-medium-8", 0.5, 5.0, 0.3),
        row("embree-high-8", 1.5, 12.5, 0.3),
    ];
    let t = PeerTable::new(bench_report(), rows);
    let vs = t.vs_embree.as_ref().unwrap();
    assert!((vs.primary_1t - 0.5).abs() < 1e-12, "single rows against Embree's single row: {}", vs.primary_1t);
    let vp = t.vs_embree_packets.as_ref().unwrap();
    assert!((vp.primary_1t - 0.8).abs() < 1e-12, "packets against the better packet row: {}", vp.primary_1t);
    let t = PeerTable::from_rounds(vec![t.clone(), t]);
    assert!(t.render().contains("kdsample packets of 8 / better Embree rtcIntersect8"), "{}", t.render());
}

fn row(name: &str, build: f64, primary: f64, hit: f64) -> PeerRow {
    PeerRow {
        name: name.into(),
        build_seconds: build,
        build_seconds_1t: Some(2.0 * build),
        memory_bytes: None,
        sah_cost: Some(100.0),
        primary_mrays_1t: primary,
        shadow_mrays_1t: 1.0,
        primary_mrays: 2.0 * primary,
        shadow_mrays: 2.0,
        hit_fraction: hit,
        occluded_fraction: 0.1,
        ratios: PeerRatios::default(),
        bounce_mrays_1t: 0.5 * primary,
        bounce_mrays: primary,
        bounce_hit_fraction: 0.5,
        ratio_spread: None,
    }
}

fn bench_report() -> kdsample_cli::bench::BenchReport {
    let tris = Scene::load("builtin:mountain:2").unwrap().triangle_soup();
    kdsample_cli::bench::run("builtin:mountain:2", &tris, &BuildParams::pbrt(), 1, None).unwrap()
}

#[test]
fn peer_table_divides_by_the_kdsample_row_and_checks_hit_fractions() {
    let bench = bench_report();
    let t = PeerTable::new(bench.clone(), vec![row("kdsample", 1.0, 4.0, 0.35), row("embree-high", 0.5, 8.0, 0.35)]);
    assert!(t.hit_fractions_agree);
    let q = &t.rows[1].ratios;
    assert_eq!((q.build_seconds, q.build_seconds_1t, q.primary_mrays_1t, q.memory_bytes), (0.5, Some(0.5), 2.0, None));
    assert_eq!(t.rows[0].ratios.sah_cost, Some(1.0));
    assert!(t.render().contains("hit fractions agree"));
    let off = PeerTable::new(bench, vec![row("kdsample", 1.0, 4.0, 0.35), row("pbrt3-kd", 2.0, 3.0, 0.36)]);
    assert!(!off.hit_fractions_agree);
    assert!(off.render().contains("DISAGREE"));
}

#[test]
fn interleaved_rounds_report_medians_and_the_spread_of_per_round_ratios() {
    let bench = bench_report();
    // Three rounds: kdsample builds in 1, 2, 1 s, Embree in 0.5, 0.5, 0.6 s: per-round ratios 0.5, 0.25,
    // 0.6; Embree's primary rays at 8, 4, 8 against kdsample's 4.
    let round = |kd: f64, e: f64, ep: f64| {
        PeerTable::new(bench.clone(), vec![row("kdsample", kd, 4.0, 0.35), row("embree-medium", e, ep, 0.35)])
    };
    let t = PeerTable::from_rounds(vec![round(1.0, 0.5, 8.0), round(2.0, 0.5, 4.0), round(1.0, 0.6, 8.0)]);
    assert_eq!(t.rows[0].build_seconds, 1.0, "median of the rounds");
    assert_eq!(t.rows[1].ratios.build_seconds, 0.5, "ratio of the medians");
    let sp = t.rows[1].ratio_spread.expect("a spread per row");
    assert_eq!(sp.rounds, 3);
    assert_eq!((sp.build_seconds.median, sp.build_seconds.min, sp.build_seconds.max), (0.5, 0.25, 0.6));
    let v = t.vs_embree_spread.expect("vs Embree per round");
    assert_eq!((v.primary_1t.median, v.primary_1t.min, v.primary_1t.max), (0.5, 0.5, 1.0));
    let text = t.render();
    assert!(text.contains("per-round ratios, min-max over 3 rounds") && text.contains("build 0.25-0.60"), "{text}");
    assert!(text.contains("primary 0.50 (0.50-1.00)"), "{text}");
    let json = serde_json::to_value(&t).unwrap();
    assert_eq!(json["rows"][1]["ratio_spread"]["build_seconds"]["min"], 0.25);
    assert_eq!(json["vs_embree_spread"]["primary_1t"]["max"], 1.0);
}

#[test]
fn peer_table_json_has_the_issues_field_names() {
    let t = PeerTable::new(bench_report(), vec![row("kdsample", 1.0, 4.0, 0.35)]);
    let v: serde_json::Value = serde_json::to_value(&t).unwrap();
    let r = &v["rows"][0];
    for k in [
        "name",
        "build_seconds",
        "memory_bytes",
        "sah_cost",
        "primary_mrays_1t",
        "shadow_mrays_1t",
        "primary_mrays",
        "shadow_mrays",
        "hit_fraction",
        "ratios",
    ] {
        assert!(r.get(k).is_some(), "row lacks {k}");
    }
    assert!(v["bench"]["primary_mrays_1t"].is_number());
}

#[test]
fn trace_counts_what_the_query_answers() {
    let rays: Vec<_> =
        (0..1000).map(|i| kdsample::geometry::Ray::new(Vec3::ZERO, Vec3::new(i as f32, 1.0, 0.0))).collect();
    let t = peers::trace(&rays, 1, || 0u32, |_, _, r| r.dir.x < 250.0);
    assert_eq!((t.count, t.rays), (250, 1000));
    // The query gets each ray's own index, on one thread and on all.
    let t = peers::trace(&rays, 1, || 0u32, |_, i, r| i == r.dir.x as usize && i % 4 == 0);
    assert_eq!(t.count, 250);
    assert!(t.mrays_1t > 0.0 && t.mrays > 0.0 && (t.fraction() - 0.25).abs() < 1e-12);
}

#[cfg(feature = "embree")]
mod embree {
    use super::*;
    use kdsample::geometry::triangle_normal;
    use kdsample::kdtree::traverse::NoCounters;
    use kdsample_cli::bench::ViewRays;
    use kdsample_cli::peers::embree::{Context, Device, Mesh, Quality, Scene as EScene};

    #[test]
    fn embree_hits_what_kdsample_hits_on_the_standard_view() {
        let scene = Scene::load("builtin:mountain:6").unwrap();
        let tris = scene.triangle_soup();
        let accel = TriangleAccel::new(KdTree::build(&Triangles(&tris), &BuildParams::pbrt()), &tris);
        let rays = ViewRays::of_tree(&accel, &tris);
        let mesh = Mesh::new(&scene.positions, &scene.triangles).unwrap();
        for config in ["threads=1", ""] {
            let dev = Device::new(config).unwrap();
            for q in [Quality::Medium, Quality::High] {
                let before = dev.bytes();
                let mut s = EScene::new(&dev, &mesh, q).unwrap();
                s.commit().unwrap();
                assert!(dev.bytes() > before, "the memory monitor saw the BVH");
                let mut ctx = Context::new();
                let (mut differ, mut hits) = (0, 0);
                for r in rays.primary.iter().step_by(7) {
                    let ours = accel.closest_hit(r, &mut NoCounters);
                    match (ours, s.intersect(&mut ctx, r)) {
                        (Some(h), Some((t, prim, n))) => {
                            hits += 1;
                            assert!((t - h.t).abs() <= 1e-4 * h.t, "t {t} vs {}", h.t);
                            if prim != h.prim {
                                differ += 1; // a shared edge or vertex: either triangle is right
                            } else {
                                let [a, b, c] = tris[prim as usize];
                                assert!(n.normalize().cross(triangle_normal(a, b, c)).length() < 1e-3);
                            }
                        }
                        (None, None) => {}
                        _ => differ += 1,
                    }
                }
                assert!(hits > 1000 && differ * 1000 <= hits, "{differ} of {hits} hits differ");
                // Embree's packet calls answer as its single-ray calls on the same groups of 8 (but for
                // rays through a shared edge, which either kernel may give to either triangle).
                let (mut n8, mut differ8) = (0, 0);
                for c in rays.primary.chunks(8).step_by(11) {
                    let e8 = s.intersect8(c);
                    for (i, r) in c.iter().enumerate() {
                        n8 += 1;
                        differ8 += (e8[i].map(|h| h.1) != s.intersect(&mut ctx, r).map(|h| h.1)) as usize;
                    }
                }
                for c in rays.shadow.chunks(8).step_by(3) {
                    let o8 = s.occluded8(c);
                    for (i, r) in c.iter().enumerate() {
                        n8 += 1;
                        differ8 += ((o8 >> i & 1 != 0) != s.occluded(&mut ctx, r)) as usize;
                    }
                }
                assert!(n8 > 1000 && differ8 * 1000 <= n8, "{differ8} of {n8} packet answers differ");
                let blocked = rays.shadow.iter().filter(|r| accel.any_hit(r, &mut NoCounters)).count();
                let e_blocked = rays.shadow.iter().filter(|r| s.occluded(&mut ctx, r)).count();
                assert!(blocked.abs_diff(e_blocked) * 1000 <= rays.shadow.len(), "{blocked} vs {e_blocked}");
            }
        }
    }

    /// `experiment` built with Embree weighs Embree MEDIUM and HIGH as full builds: their rows trace the
    /// k-d trees' very rays, count no nodes, and a verdict that picks Embree carries kdsample's own choice.
    #[test]
    fn experiment_weighs_embree_builds_traced_on_the_same_rays() {
        let out = std::env::temp_dir().join(format!("kdsample-embree-experiment-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let args = ["experiment", "builtin:tetra:5", "--kind", "triangles", "--percents", "100,20", "--seeds", "1"];
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_kdsample"))
            .args(args)
            .args(["--min-trace-seconds", "0", "--ray-view", "64", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = kdsample_cli::experiment::read_rows(&out.join("results.csv")).unwrap();
        let kd = rows.iter().find(|r| r.mode == "refill" && r.percent == 100.0).expect("the full k-d row");
        for b in ["embree-medium", "embree-high"] {
            let e = rows.iter().find(|r| r.builder == b).unwrap_or_else(|| panic!("no {b} row in {rows:?}"));
            assert_eq!((e.mode.as_str(), e.percent, e.primitives), ("full", 100.0, kd.primitives));
            assert_eq!(
                (e.primary_rays, e.shadow_rays, e.bounce_rays),
                (kd.primary_rays, kd.shadow_rays, kd.bounce_rays)
            );
            let (he, hk) = (e.primary_hit_fraction.unwrap(), kd.primary_hit_fraction.unwrap());
            assert!((he - hk).abs() < 0.01, "{b} hits {he} of the primary rays, the k-d tree {hk}");
            assert!(e.build_seconds > 0.0 && e.seconds_per_ray.unwrap() > 0.0, "{e:?}");
            assert_eq!((e.primary_nodes_per_ray, e.measured_cost, e.nodes), (None, None, 0), "Embree counts nothing");
        }
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
        let rec = &json["recommendations"][0];
        let embree_wins = rec["budget_builder"].as_str().unwrap().starts_with("embree-");
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        if embree_wins {
            assert!(rec["command"].is_null() && rec["without_embree"]["command"].is_string(), "{rec}");
            assert!(md.contains("use Embree") && md.contains("with kdsample alone"), "{md}");
        } else {
            assert!(rec["command"].is_string(), "{rec}");
        }
        assert!(md.contains("| embree-medium |") && md.contains("| embree-high |"), "{md}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn embree_mesh_rejects_out_of_range_indices() {
        assert!(Mesh::new(&[Vec3::ZERO; 2], &[[0, 1, 2]]).is_err());
    }
}
