//! `kdsample experiment` end to end on small scenes: every output parses, one row per scene x kind x
//! mode x percent x seed in a fixed order, 100% rows equal `kdsample build`, resume adds no duplicates,
//! bad scenes fail before any work; measured ray counts equal a plain counted traversal; heatmaps exist;
//! refill and refine agree at 100%, `--modes refill` is the thesis's method alone, and a results.csv
//! from before the mode column resumes as refill.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;
use common::check_success;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use kdsample::kdtree::traverse::{NoCounters, RayCounters};
use kdsample::kdtree::{BuildParams, Preset, TriangleAccel};
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene};
use kdsample_cli::experiment::markdown::APPENDIX_HEADING;
use kdsample_cli::experiment::markdown::table::{CAPTION_START, MAX_BODY_COLUMNS};
use kdsample_cli::experiment::trace::{TraceRays, scene_view};
use kdsample_cli::experiment::{Row, mode_named, read_rows, write_rows};

fn kdsample(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
}

fn out_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("experiment-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The shared mesh (if present under $KDSAMPLE_SCENES, default ../shared/scenes) plus a small built-in.
fn scenes() -> Vec<String> {
    let mut v = vec!["builtin:tetra:4".to_string()];
    v.extend(common::shared_scene("suzanne.obj"));
    v
}

const PERCENTS: [f64; 3] = [100.0, 20.0, 2.0];
const SEEDS: u64 = 2;
/// The default `--modes`, in order.
const MODES: [&str; 2] = ["refill", "refine"];

/// `extra` plus `--full-builders none` unless it names full builders: the tests of the sampled rows
/// count those alone.
fn with_extra<'a>(mut args: Vec<&'a str>, extra: &[&'a str]) -> Vec<&'a str> {
    if !extra.contains(&"--full-builders") {
        args.extend(["--full-builders", "none"]);
    }
    args.extend(extra);
    args
}

/// The experiment on `scenes` (a built-in and, when present, a mesh file), both kinds unless `extra`
/// names `--kind` (a file alone would default to triangles).
fn run(out: &Path, scenes: &[String], extra: &[&str]) -> Output {
    let mut args = vec!["experiment", "--percents", "100,20,2", "--seeds", "2", "--ray-view", "24", "--quiet", "--out"];
    let o = out.to_str().unwrap();
    args.push(o);
    if !extra.contains(&"--kind") {
        args.extend(["--kind", "both"]);
    }
    args.extend(scenes.iter().map(|s| s.as_str()));
    kdsample(&with_extra(args, extra))
}

#[test]
fn experiment_writes_every_output_with_one_row_per_combination() {
    let out = out_dir("full");
    let scenes = scenes();
    // `--full-builders pruned` is the default, named here because `run` turns it off otherwise.
    check_success(&run(&out, &scenes, &["--full-builders", "pruned"]));
    let rows = read_rows(&out.join("results.csv")).unwrap();
    let per_kind = MODES.len() * PERCENTS.len() * SEEDS as usize + SEEDS as usize;
    assert_eq!(rows.len(), scenes.len() * 2 * per_kind);
    // Deterministic order: scene, kind (points, triangles), mode (refill, refine), percent as given, seed;
    // then each kind's full builds by the pruned builder, one per seed.
    let mut expect = Vec::new();
    for s in &scenes {
        for k in ["points", "triangles"] {
            for m in MODES {
                for p in PERCENTS {
                    for seed in 1..=SEEDS {
                        // Points take the thesis's own (sorted) builder, triangles pbrt's exact sweep.
                        let own = if k == "points" { BuildParams::thesis() } else { BuildParams::pbrt() };
                        expect.push((s.clone(), k.to_string(), m.to_string(), own.builder.name(), p, seed));
                    }
                }
            }
            for seed in 1..=SEEDS {
                expect.push((s.clone(), k.to_string(), "full".into(), "pruned:64".into(), 100.0, seed));
            }
        }
    }
    let got: Vec<_> = rows
        .iter()
        .map(|r| (r.scene.clone(), r.kind.clone(), r.mode.clone(), r.builder.clone(), r.percent, r.seed))
        .collect();
    assert_eq!(got, expect);
    // The pruned builder builds the exact builder's tree: the full builds agree on everything but time
    // (triangles: their preset, pbrt, uses the exact builder).
    for full in rows.iter().filter(|r| r.mode == "full" && r.kind == "triangles") {
        let exact = rows
            .iter()
            .find(|r| {
                r.mode == "refill"
                    && r.percent == 100.0
                    && (&r.scene, &r.kind, r.seed) == (&full.scene, &full.kind, full.seed)
            })
            .unwrap();
        assert_eq!(
            (full.nodes, full.leaves, full.prim_refs, full.sah_cost),
            (exact.nodes, exact.leaves, exact.prim_refs, exact.sah_cost)
        );
    }
    for r in &rows {
        assert_eq!(r.preset, if r.kind == "points" { "thesis" } else { "pbrt" });
        assert_eq!(r.ray_seconds.is_some(), r.kind == "triangles");
        assert!(r.sah_cost > 0.0 && r.total_seconds >= r.build_seconds);
        check_ray_columns(r);
    }
    let mut summary_csv = csv::Reader::from_path(out.join("summary.csv")).unwrap();
    let head: Vec<String> = summary_csv.headers().unwrap().iter().map(String::from).collect();
    for col in [
        "sah_cost_median",
        "ray_seconds_median",
        "total_ratio",
        "primary_measured_cost_median",
        "shadow_mrays_1t_median",
        "bounce_nodes_per_ray_max",
        "seconds_per_ray_median",
        "measured_ratio",
        "break_even",
        "break_even_rays",
        "mode",
        "refine_seconds_median",
        "refined_leaves_median",
    ] {
        assert!(head.iter().any(|h| h == col), "summary.csv lacks {col}: {head:?}");
    }
    let be = head.iter().position(|h| h == "break_even").unwrap();
    let summary: Vec<csv::StringRecord> = summary_csv.records().map(|r| r.unwrap()).collect();
    for rec in &summary {
        let (kind, percent) = (&rec[1], rec[3].parse::<f64>().unwrap());
        let want_break_even = kind == "triangles" && percent < 100.0;
        assert_eq!(!rec[be].is_empty(), want_break_even, "{rec:?}");
        if want_break_even {
            assert!(["below", "above", "always", "never"].contains(&&rec[be]), "{rec:?}");
        }
    }
    let summary = summary.len();
    assert_eq!(summary, scenes.len() * 2 * (MODES.len() * PERCENTS.len() + 1));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for f in ["version", "parameters", "threads", "cpu_model", "date"] {
        assert!(json["context"].get(f).is_some(), "context.{f}");
    }
    assert_eq!(json["rows"].as_array().unwrap().len(), rows.len());
    assert_eq!(json["recommendations"].as_array().unwrap().len(), scenes.len() * 2);
    for rec in json["recommendations"].as_array().unwrap() {
        if rec["kind"] == "triangles" {
            assert_eq!(rec["ray_cost_source"], "measured", "{rec}");
        }
    }
    assert_eq!(json["correlations"].as_array().unwrap().len(), scenes.len() * MODES.len());
    let tri_row = json["rows"].as_array().unwrap().iter().find(|r| r["kind"] == "triangles").unwrap();
    for f in ["primary_rays", "shadow_hit_fraction", "bounce_mrays", "primary_measured_cost", "seconds_per_ray"] {
        assert!(tri_row[f].is_number(), "results.json rows lack {f}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "Figure 2",
        "Figure 3",
        "Figure 4",
        "Figures 5-8",
        "Ratios to 100%",
        "thesis bmw",
        "knee",
        "plots/",
        "Real rays",
        "measured cost/ray",
        "Break-even ray count",
        "Pearson",
        "heatmap",
        "Full builds by builder",
        "| pruned:64 |",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    // The verdict comes first: before the method and every table, with the thesis's choice beside ours.
    let verdict = md.find("## Verdict").expect("report.md has a verdict");
    assert!(verdict < md.find("Method:").unwrap() && md[verdict..].contains("The thesis chose 50%"));
    assert!(md[verdict..].contains("(triangles): for "), "a verdict line per scene and kind");
    // Then the thesis comparison: our 1% figures beside the thesis's, each reason named.
    let cmp = md.find("## Thesis comparison").expect("report.md compares with the thesis");
    assert!(verdict < cmp && cmp < md.find("## points").unwrap());
    for reason in [
        "**Primitives.**",
        "**Cost constants.**",
        "**Depth.**",
        "**Sample size at 1%.**",
        "| builtin:tetra:4 | triangles | pbrt | 2% |",
    ] {
        assert!(md[cmp..].contains(reason), "the thesis comparison lacks {reason}");
    }
    // Two heatmaps per scene (100% and the smallest percent), on one scale, embedded in the report.
    let heat = json["heatmaps"].as_array().unwrap();
    assert_eq!(heat.len(), scenes.len());
    for h in heat {
        let images = h["images"].as_array().unwrap();
        let percents: Vec<f64> = images.iter().map(|i| i["percent"].as_f64().unwrap()).collect();
        assert_eq!(percents, [100.0, 2.0]);
        let scale = h["scale"].as_u64().unwrap();
        assert_eq!(scale, images.iter().map(|i| i["heat_max"].as_u64().unwrap()).max().unwrap().max(1));
        for i in images {
            let file = i["file"].as_str().unwrap();
            let bytes = std::fs::read(out.join(file)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{file}");
            assert!(md.contains(&format!("]({file})")), "report.md does not embed {file}");
        }
    }
    if md.contains("Plots could not be drawn") {
        eprintln!("skipped: plot checks (no TrueType font on this machine)");
        return hundred_percent_rows_equal_build(&rows);
    }
    let plots: Vec<_> = std::fs::read_dir(out.join("plots")).unwrap().map(|e| e.unwrap().file_name()).collect();
    // Per scene: 4 charts for points, 6 for triangles (SVG + PNG each), 2 heatmaps and their JSON.
    assert_eq!(plots.len(), scenes.len() * ((4 + 6) * 2 + 2 + 1), "{plots:?}");
    for p in &plots {
        let p = out.join("plots").join(p);
        if p.extension().unwrap() == "json" {
            continue;
        }
        assert!(std::fs::metadata(&p).unwrap().len() > 0, "{}", p.display());
        if p.extension().unwrap() == "svg" {
            assert!(std::fs::read_to_string(&p).unwrap().contains("<svg"));
        } else {
            assert_eq!(&std::fs::read(&p).unwrap()[1..4], b"PNG");
        }
    }
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .chain(std::fs::read_dir(out.join("plots")).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    hundred_percent_rows_equal_build(&rows);
}

/// Ray columns: all present and consistent for triangles, all empty for points (no surface, SAH only).
fn check_ray_columns(r: &Row) {
    let types = [
        (r.primary_rays, r.primary_hit_fraction, r.primary_mrays_1t, r.primary_mrays),
        (r.shadow_rays, r.shadow_hit_fraction, r.shadow_mrays_1t, r.shadow_mrays),
        (r.bounce_rays, r.bounce_hit_fraction, r.bounce_mrays_1t, r.bounce_mrays),
    ];
    let costs = [
        (r.primary_nodes_per_ray, r.primary_tests_per_ray, r.primary_measured_cost),
        (r.shadow_nodes_per_ray, r.shadow_tests_per_ray, r.shadow_measured_cost),
        (r.bounce_nodes_per_ray, r.bounce_tests_per_ray, r.bounce_measured_cost),
    ];
    let all = [r.measured_cost, r.trace_seconds_1t, r.trace_seconds, r.seconds_per_ray];
    if r.kind == "points" {
        assert!(types.iter().all(|t| *t == (None, None, None, None)), "{r:?}");
        assert!(costs.iter().all(|c| *c == (None, None, None)) && all.iter().all(Option::is_none), "{r:?}");
        return;
    }
    let params = BuildParams::preset(Preset::Pbrt);
    let (trav, isect) = (params.trav_cost as f64, params.isect_cost as f64);
    for ((n, hit, m1, m), (nodes, tests, cost)) in types.into_iter().zip(costs) {
        let (n, hit, m1, m) = (n.unwrap(), hit.unwrap(), m1.unwrap(), m.unwrap());
        assert!((0.0..=1.0).contains(&hit), "{r:?}");
        assert!(n == 0 || (m1 > 0.0 && m > 0.0), "{r:?}");
        let (nodes, tests, cost) = (nodes.unwrap(), tests.unwrap(), cost.unwrap());
        assert!((cost - (trav * nodes + isect * tests)).abs() <= 1e-9 * cost.max(1.0), "{r:?}");
    }
    assert_eq!(r.primary_rays, Some(24 * 24));
    // One shadow and one bounce ray per primary hit.
    let hits = (r.primary_hit_fraction.unwrap() * 576.0).round() as usize;
    assert_eq!(r.shadow_rays, Some(hits));
    assert_eq!(r.bounce_rays, Some(hits));
    assert!(all.iter().all(Option::is_some) && r.seconds_per_ray.unwrap() > 0.0, "{r:?}");
}

/// Every 100% row has the statistics `kdsample build --json` prints for the same scene and kind.
fn hundred_percent_rows_equal_build(rows: &[Row]) {
    for r in rows.iter().filter(|r| r.percent == 100.0 && r.seed == 1) {
        let o =
            kdsample(&["build", &r.scene, "--kind", &r.kind, "--preset", &r.preset, "--builder", &r.builder, "--json"]);
        check_success(&o);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["primitives"], r.primitives);
        assert_eq!(v["nodes"], r.nodes, "{} {}", r.scene, r.kind);
        assert_eq!(v["inner_nodes"], r.inner_nodes);
        assert_eq!(v["leaves"], r.leaves);
        assert_eq!(v["leaves_one_prim"], r.leaves_one_prim);
        assert_eq!(v["empty_leaves"], r.empty_leaves);
        assert_eq!(v["max_depth"], r.max_depth);
        assert_eq!(v["prim_refs"], r.prim_refs);
        assert_eq!(v["sah_cost"], r.sah_cost);
        for (model, ours) in [
            ("pbrt_v3", r.sah_pbrt_v3),
            ("pbrt_v4", r.sah_pbrt_v4),
            ("mitsuba", r.sah_mitsuba),
            ("calibrated", r.sah_calibrated),
        ] {
            // serde_json's float parsing may miss by an ulp.
            let (theirs, ours) = (v["sah_costs"][model].as_f64().unwrap(), ours.unwrap());
            assert!((theirs - ours).abs() <= 1e-12 * ours.abs(), "{} {} {model}: {theirs} {ours}", r.scene, r.kind);
        }
    }
}

/// A markdown table of report.md: its first line's number, its column count and the caption line above it.
struct MdTable {
    line: usize,
    columns: usize,
    caption: String,
}

/// Every table of `md` (a run of lines starting with `|`), with the nearest non-empty line above it.
fn md_tables(md: &str) -> Vec<MdTable> {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if !l.starts_with('|') || (i > 0 && lines[i - 1].starts_with('|')) {
            continue;
        }
        let columns = l.trim().trim_matches('|').split('|').count();
        let caption = lines[..i].iter().rev().find(|l| !l.trim().is_empty()).unwrap_or(&"").to_string();
        out.push(MdTable { line: i + 1, columns, caption });
    }
    out
}

#[test]
fn report_tables_are_narrow_in_the_body_captioned_and_show_the_best_predicting_sah() {
    let out = out_dir("tables");
    let scenes = scenes();
    check_success(&run(&out, &scenes, &[]));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let rows = read_rows(&out.join("results.csv")).unwrap();
    let appendix = md.find(APPENDIX_HEADING).expect("report.md has an appendix of full-width tables");
    let body_lines = md[..appendix].lines().count();
    let tables = md_tables(&md);
    assert!(tables.len() > 20, "{} tables", tables.len());
    for t in &tables {
        if t.line <= body_lines {
            assert!(t.columns <= MAX_BODY_COLUMNS, "report.md line {}: {} columns in the body", t.line, t.columns);
        }
        // The caption names the rays and the stages the table's times include.
        let c = &t.caption;
        assert!(c.starts_with(CAPTION_START) && c.contains(". Times: "), "line {}: no caption, above: {c}", t.line);
        let (rays, times) = c.split_once(". Times: ").unwrap();
        assert!(["primary", "none"].iter().any(|w| rays.contains(w)), "line {}: rays unnamed: {c}", t.line);
        let stages = ["build", "refill", "refine", "trace", "none"];
        assert!(stages.iter().any(|w| times.contains(w)), "line {}: stages unnamed: {c}", t.line);
    }
    // The split tables are whole in the appendix, wider than the body allows.
    assert!(tables.iter().any(|t| t.line > body_lines && t.columns > MAX_BODY_COLUMNS), "nothing wide in the appendix");
    // Captions come from the data: the shadow ray count of each traced scene, and the primary + shadow
    // column says that it leaves the bounce rays out.
    for scene in &scenes {
        let tri: Vec<&Row> = rows.iter().filter(|r| r.scene == *scene && r.kind == "triangles").collect();
        let shadow = tri[0].shadow_rays.unwrap();
        assert!(tri.iter().all(|r| r.shadow_rays == Some(shadow)), "one set of rays per scene");
        // Headings name a file by its name (`suzanne.obj`), a built-in by its spec.
        let title = if scene.starts_with("builtin:") {
            scene.clone()
        } else {
            Path::new(scene).file_name().unwrap().to_string_lossy().into_owned()
        };
        let section = md.split(&format!("### {title}\n")).nth(1).unwrap().split("\n### ").next().unwrap();
        let want = format!("{CAPTION_START}576 primary (24x24 view) + {shadow} shadow + {shadow} bounce per tree");
        assert!(section.contains(&want), "{scene}: captions lack {want}");
    }
    let per_ray = md.split("### Measured time per ray, ns").nth(1).unwrap();
    let cap = per_ray.lines().find(|l| l.starts_with(CAPTION_START)).unwrap();
    assert!(cap.contains("primary") && cap.contains("bounce rays are not in this column"), "{cap}");
    assert!(cap.contains("trace only") && !cap.contains("refill"), "{cap}");
    // The SAH under the cost model that best predicts measured time, per scene: the largest r of
    // results.json's cost_models, named in the report beside its SAH at every percent.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let fits = json["cost_models"].as_array().unwrap();
    assert_eq!(fits.len(), scenes.len(), "one fit per traced scene: {fits:?}");
    let summary = json["summary"].as_array().unwrap();
    for fit in fits {
        let scene = fit["scene"].as_str().unwrap();
        assert_eq!(fit["kind"], "triangles");
        assert_eq!(fit["trees"], MODES.len() * PERCENTS.len() * SEEDS as usize);
        let rs: Vec<(String, f64)> = fit["correlations"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|c| Some((c["model"].as_str()?.to_string(), c["r"].as_f64()?)))
            .collect();
        assert_eq!(rs.len(), 4, "{fit}");
        assert!(rs.iter().all(|(_, r)| (-1.0..=1.0).contains(r)), "{fit}");
        let best = rs.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
        assert_eq!(fit["best_model"], best.0.as_str(), "{fit}");
        let head = format!("SAH (best-predicting model: {}, r = {:.3})", best.0, best.1);
        // Headings name a file by its name (`suzanne.obj`), a built-in by its spec.
        let title = if scene.starts_with("builtin:") {
            scene.to_string()
        } else {
            Path::new(scene).file_name().unwrap().to_string_lossy().into_owned()
        };
        let section = md.split(&format!("### {title}\n")).nth(1).unwrap().split("\n### ").next().unwrap();
        assert!(section.contains(&format!("| {head} |")), "{scene}: no column {head}");
        // Its cells are the summary's medians of that model's SAH.
        let col = format!("sah_{}", best.0);
        for s in summary.iter().filter(|s| s["scene"] == scene && s["kind"] == "triangles") {
            let v = s[&col]["median"].as_f64().unwrap();
            let line = format!("| {} | {} | {v:.1} |", s["mode"].as_str().unwrap(), s["percent"].as_f64().unwrap());
            assert!(section.contains(&line), "{scene}: no line {line}");
        }
        // And the side-by-side section names it too.
        let side = md.split(&format!("### {title} (triangles)\n")).nth(1).unwrap();
        assert!(side.contains(&format!("SAH (best-predicting model: {}, r = {:.3};", best.0, best.1)), "{scene}");
    }
    let mut summary_csv = csv::Reader::from_path(out.join("summary.csv")).unwrap();
    let head: Vec<String> = summary_csv.headers().unwrap().iter().map(String::from).collect();
    for col in ["sah_pbrt_v3_median", "sah_pbrt_v4_min", "sah_mitsuba_max", "sah_calibrated_median"] {
        assert!(head.iter().any(|h| h == col), "summary.csv lacks {col}");
    }
}

#[test]
fn resume_does_not_duplicate_rows_and_fills_missing_ones() {
    let out = out_dir("resume");
    let scenes = vec!["builtin:mountain:4".to_string()];
    check_success(&run(&out, &scenes, &["--kind", "triangles"]));
    let csv = out.join("results.csv");
    let first = read_rows(&csv).unwrap();
    assert_eq!(first.len(), MODES.len() * PERCENTS.len() * SEEDS as usize);
    // Resuming a complete run changes nothing.
    check_success(&run(&out, &scenes, &["--kind", "triangles", "--resume"]));
    assert_eq!(read_rows(&csv).unwrap(), first);
    // As if interrupted: drop the last two rows, resume, and get them back once each.
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&csv, lines[..lines.len() - 2].join("\n") + "\n").unwrap();
    check_success(&run(&out, &scenes, &["--kind", "triangles", "--resume"]));
    let again = read_rows(&csv).unwrap();
    assert_eq!(again.len(), first.len());
    assert_eq!(again[..first.len() - 2], first[..first.len() - 2]);
    let keys: Vec<_> = again.iter().map(|r| (r.mode.clone(), r.percent, r.seed)).collect();
    let firsts: Vec<_> = first.iter().map(|r| (r.mode.clone(), r.percent, r.seed)).collect();
    assert_eq!(keys, firsts);
    // Same seed, same tree.
    for (a, b) in again.iter().zip(&first) {
        assert_eq!((a.nodes, a.prim_refs, a.sah_cost), (b.nodes, b.prim_refs, b.sah_cost));
    }
}

/// Without Embree compiled in, asking for its builds is a clear error before any work.
#[cfg(not(feature = "embree"))]
#[test]
fn embree_full_builds_without_embree_say_how_to_get_them() {
    let out = out_dir("no-embree");
    let o = kdsample(&[
        "experiment",
        "builtin:tetra:3",
        "--full-builders",
        "pruned,embree-high",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("embree-high") && err.contains("--features embree"), "{err}");
    assert!(!out.join("results.csv").exists());
}

#[test]
fn bad_scene_fails_before_any_work() {
    let out = out_dir("bad");
    let scenes = vec!["builtin:tetra:3".to_string(), "no/such/scene.obj".to_string()];
    let o = run(&out, &scenes, &[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no/such/scene.obj"), "{err}");
    assert!(!out.join("results.csv").exists(), "work was done before the bad scene was found");
    for bad in ["builtin:nosuch", "builtin:tetra:99", "builtin:tetra:x", "scene.xyz"] {
        let o = run(&out, &[bad.to_string()], &[]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
    let o = kdsample(&["experiment", "--percents", "0,50", "--out", out.to_str().unwrap(), "builtin:tetra:3"]);
    assert_eq!(o.status.code(), Some(2));
    let o = kdsample(&["experiment", "--ray-view", "5000", "--out", out.to_str().unwrap(), "builtin:tetra:3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--ray-view"));
}

#[test]
fn measured_counts_equal_a_plain_counted_traversal() {
    let out = out_dir("counts");
    let spec = "builtin:tetra:3";
    check_success(&kdsample(&[
        "experiment",
        spec,
        "--kind",
        "triangles",
        "--percents",
        "100,5",
        "--seeds",
        "1",
        "--ray-view",
        "24",
        "--quiet",
        "--full-builders",
        "none",
        "--out",
        out.to_str().unwrap(),
    ]));
    let rows = read_rows(&out.join("results.csv")).unwrap();
    assert_eq!(rows.len(), 2 * MODES.len());
    let scene = Scene::load(spec).unwrap();
    let set = PrimSet::from_scene(&scene, PrimKind::Triangles);
    let PrimSet::Triangles(tris) = &set else { unreachable!() };
    let params = BuildParams::preset(Preset::Pbrt);
    let (view, _) = scene_view(scene.camera.as_ref(), &scene.bounds, &Default::default(), 24).unwrap();
    let mut first_rays: Option<TraceRays> = None;
    for r in &rows {
        let spec = SampleSpec { mode: mode_named(&r.mode).unwrap(), ..SampleSpec::new(r.percent, r.seed) };
        let b = set.sampled(&params, &spec, scene.degenerate_skipped).unwrap();
        assert_eq!(b.stats.nodes, r.nodes);
        let accel = TriangleAccel::new(b.tree, tris);
        let rays = TraceRays::new(&accel, tris, &view);
        // Every tree of the scene places the same secondary rays (sampling never changes hits).
        if let Some(f) = &first_rays {
            assert_eq!((&f.primary, &f.shadow, &f.bounce), (&rays.primary, &rays.shadow, &rays.bounce));
        }
        // A plain, single-threaded counted traversal of the same rays, secondary rays started in the
        // leaf of the primary hit they leave (and giving the answers of a walk from the root).
        let (mut pc, mut sc, mut bc) = (RayCounters::default(), RayCounters::default(), RayCounters::default());
        let mut hits = [0usize; 3];
        let mut leaves = Vec::new();
        for ray in &rays.primary {
            let (hit, leaf) = accel.closest_hit_leaf(ray, &mut pc);
            hits[0] += hit.is_some() as usize;
            leaves.push(leaf);
        }
        for (ray, &i) in rays.shadow.iter().zip(&rays.shadow_from) {
            let blocked = accel.any_hit_from(ray, leaves[i as usize], &mut sc);
            assert_eq!(blocked, accel.any_hit(ray, &mut NoCounters));
            hits[1] += blocked as usize;
        }
        for (ray, &i) in rays.bounce.iter().zip(&rays.bounce_from) {
            let hit = accel.closest_hit_from(ray, leaves[i as usize], &mut bc);
            assert_eq!(hit, accel.closest_hit(ray, &mut NoCounters));
            hits[2] += hit.is_some() as usize;
        }
        let per = |x: u64, n: usize| x as f64 / n as f64;
        let (np, ns, nb) = (rays.primary.len(), rays.shadow.len(), rays.bounce.len());
        assert_eq!((r.primary_rays, r.shadow_rays, r.bounce_rays), (Some(np), Some(ns), Some(nb)));
        assert_eq!(r.primary_nodes_per_ray, Some(per(pc.nodes, np)), "{}%", r.percent);
        assert_eq!(r.primary_tests_per_ray, Some(per(pc.tests, np)));
        assert_eq!(r.shadow_nodes_per_ray, Some(per(sc.nodes, ns)));
        assert_eq!(r.shadow_tests_per_ray, Some(per(sc.tests, ns)));
        assert_eq!(r.bounce_nodes_per_ray, Some(per(bc.nodes, nb)));
        assert_eq!(r.bounce_tests_per_ray, Some(per(bc.tests, nb)));
        assert_eq!(r.primary_hit_fraction, Some(per(hits[0] as u64, np)));
        assert_eq!(r.shadow_hit_fraction, Some(per(hits[1] as u64, ns)));
        assert_eq!(r.bounce_hit_fraction, Some(per(hits[2] as u64, nb)));
        let all_nodes = pc.nodes + sc.nodes + bc.nodes;
        let all_tests = pc.tests + sc.tests + bc.tests;
        let n = np + ns + nb;
        let cost = params.trav_cost as f64 * per(all_nodes, n) + params.isect_cost as f64 * per(all_tests, n);
        assert!((r.measured_cost.unwrap() - cost).abs() <= 1e-9 * cost, "{} vs {cost}", r.measured_cost.unwrap());
        first_rays.get_or_insert(rays);
    }
    assert!(out.join("plots/builtin_tetra_3_triangles_heatmap_p100.png").is_file());
    assert!(out.join("plots/builtin_tetra_3_triangles_heatmap_p5.png").is_file());
}

#[test]
fn no_trace_and_ray_view_zero_make_a_build_only_sweep() {
    for flag in [&["--no-trace"][..], &["--ray-view", "0"][..]] {
        let out = out_dir(&format!("notrace{}", flag.len()));
        let mut args = vec!["experiment", "builtin:tetra:3", "--kind", "triangles", "--percents", "100,10"];
        args.extend(["--seeds", "1", "--quiet", "--out", out.to_str().unwrap()]);
        args.extend(flag);
        check_success(&kdsample(&args));
        let rows = read_rows(&out.join("results.csv")).unwrap();
        // Two percents per mode and the pruned builder's full build (the default `--full-builders`).
        assert_eq!(rows.len(), 2 * MODES.len() + 1);
        assert_eq!(rows.last().map(|r| (r.mode.as_str(), r.builder.as_str())), Some(("full", "pruned:64")));
        for r in &rows {
            assert!(r.ray_seconds.is_none() && r.primary_rays.is_none() && r.seconds_per_ray.is_none(), "{r:?}");
        }
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("No rays were traced"), "{flag:?}");
        let heat = std::fs::read_dir(out.join("plots"))
            .map_or(0, |d| d.filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains("heatmap")).count());
        assert_eq!(heat, 0, "{flag:?}");
    }
}

/// `Row` with every timing column (wall times and speeds, which differ run to run, and the peak memory) and the mode's own
/// columns cleared, so two builds of the same tree compare equal.
fn without_timing(r: &Row) -> Row {
    Row {
        mode: String::new(),
        top_rule: String::new(),
        sample_seconds: 0.0,
        build_seconds: 0.0,
        refill_seconds: 0.0,
        refine_seconds: 0.0,
        cost_seconds: 0.0,
        total_seconds: 0.0,
        ray_seconds: None,
        primary_mrays_1t: None,
        primary_mrays: None,
        shadow_mrays_1t: None,
        shadow_mrays: None,
        bounce_mrays_1t: None,
        bounce_mrays: None,
        trace_seconds_1t: None,
        trace_seconds: None,
        seconds_per_ray: None,
        peak_rss_bytes: None,
        trace_samples: None,
        trace_spread: None,
        trace_reference_ratio: None,
        ..r.clone()
    }
}

/// A small traced run of both kinds: `builtin:tetra:4`, 100% and 10%, one seed, a 16-pixel view.
fn small_run(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["experiment", "builtin:tetra:4", "--percents", "100,10", "--seeds", "1", "--ray-view", "16"];
    args.extend(["--quiet", "--out", out.to_str().unwrap()]);
    kdsample(&with_extra(args, extra))
}

#[test]
fn both_modes_make_rows_that_agree_at_100_percent_and_the_report_compares_them() {
    let out = out_dir("modes");
    check_success(&small_run(&out, &[]));
    let rows = read_rows(&out.join("results.csv")).unwrap();
    assert_eq!(rows.len(), 2 * MODES.len() * 2);
    for kind in ["points", "triangles"] {
        let of = |mode: &str, p: f64| rows.iter().find(|r| r.kind == kind && r.mode == mode && r.percent == p).unwrap();
        // At 100% both modes are the full build: the same tree, the same rays, only the clock differs.
        let (fill, fine) = (of("refill", 100.0), of("refine", 100.0));
        assert_eq!(without_timing(fill), without_timing(fine), "{kind}");
        assert_eq!((fine.refined_leaves, fine.refine_seconds), (0, 0.0));
        // Below 100% refine adds its own stage, and refill has none.
        let (fill, fine) = (of("refill", 10.0), of("refine", 10.0));
        assert_eq!((fill.refined_leaves, fill.refine_seconds, fill.top_rule.as_str()), (0, 0.0, ""));
        assert!(!fine.top_rule.is_empty() && fine.total_seconds >= fine.refine_seconds, "{fine:?}");
    }
    // The scene's first traced tree is the reference; every later tree is timed in turn with it.
    let tri: Vec<&Row> = rows.iter().filter(|r| r.kind == "triangles").collect();
    assert_eq!(tri[0].trace_reference_ratio, None, "{:?}", tri[0]);
    assert!(tri[1..].iter().all(|r| r.trace_reference_ratio.is_some_and(|x| x > 0.0)), "{tri:?}");
    assert!(rows.iter().filter(|r| r.kind == "points").all(|r| r.trace_reference_ratio.is_none()));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let modes: Vec<&str> = json["summary"].as_array().unwrap().iter().map(|s| s["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["refill", "refill", "refine", "refine", "refill", "refill", "refine", "refine"]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Refill and refine side by side"), "report.md lacks the side-by-side section");
    assert!(md.contains("### builtin:tetra:4 (triangles)\n"), "no side-by-side table for the triangles");
    assert!(md.contains("| percent | total s | time x | SAH x |"), "side-by-side table header");
    // Every side-by-side cell of the 10% lines (points, triangles) holds one value per mode.
    let section = md.split("## Refill and refine side by side").nth(1).unwrap().split("## Recommendations").next();
    let lines: Vec<&str> = section.unwrap().lines().filter(|l| l.starts_with("| 10 | ")).collect();
    assert_eq!(lines.len(), 2, "{lines:?}");
    for l in lines {
        let cells: Vec<&str> = l.trim_matches('|').split(" | ").skip(1).collect();
        assert!(cells.iter().all(|c| c.split(" / ").count() == MODES.len()), "cells without both modes: {l}");
    }
    for rec in json["recommendations"].as_array().unwrap() {
        let mode = rec["budget_mode"].as_str().unwrap();
        assert!(MODES.contains(&mode), "{rec}");
        let percent = rec["budget_percent"].as_f64().unwrap();
        let sentence = rec["sentence"].as_str().unwrap();
        let named = if percent == 100.0 { "the full build".to_string() } else { format!("{mode} at {percent}%") };
        assert!(sentence.contains(&named) && sentence.contains("best for"), "{sentence}");
        assert!(md.contains(&format!("- {sentence}")), "report.md lacks the recommendation {sentence}");
    }
}

#[test]
fn modes_refill_alone_is_the_thesis_method_with_no_refine_rows() {
    let out = out_dir("refill-only");
    check_success(&small_run(&out, &["--modes", "refill"]));
    let rows = read_rows(&out.join("results.csv")).unwrap();
    assert_eq!(rows.len(), 2 * 2);
    let scene = Scene::load("builtin:tetra:4").unwrap();
    for r in &rows {
        assert_eq!((r.mode.as_str(), r.refined_leaves, r.refine_seconds, r.top_rule.as_str()), ("refill", 0, 0.0, ""));
        // The very tree the thesis's pipeline builds (SampleSpec::new: refill, depth rule from the sample).
        let kind = if r.kind == "points" { PrimKind::Points } else { PrimKind::Triangles };
        let preset = if kind == PrimKind::Points { Preset::Thesis } else { Preset::Pbrt };
        let set = PrimSet::from_scene(&scene, kind);
        let b = set.sampled(&BuildParams::preset(preset), &SampleSpec::new(r.percent, r.seed), 0).unwrap();
        let s = &b.stats;
        assert_eq!((r.nodes, r.leaves, r.prim_refs, r.max_depth), (s.nodes, s.leaves, s.prim_refs, s.max_depth));
        assert_eq!((r.sample_size, r.sah_cost), (b.info.sample_size, s.sah_cost), "{r:?}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!md.contains("side by side") && !md.contains("| refine |"), "a refill-only report shows refine");
    for t in md_tables(&md) {
        assert!(
            !t.caption.contains("+ refine"),
            "line {}: a refill-only run's times include no refine: {}",
            t.line,
            t.caption
        );
    }
    for needle in ["Figure 3", "Ratios to 100%", "Break-even ray count", "knee", "Recommendations"] {
        assert!(md.contains(needle), "report.md lacks {needle}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for rec in json["recommendations"].as_array().unwrap() {
        assert_eq!(rec["budget_mode"], "refill", "{rec}");
    }
    let o = kdsample(&["experiment", "builtin:tetra:3", "--modes", "refill,refill", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "a mode given twice is an error");
}

#[test]
fn mode_column_round_trips_through_csv() {
    let dir = out_dir("roundtrip");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("results.csv");
    let row = |mode: &str, refined_leaves: usize| Row {
        scene: "builtin:tetra:4".into(),
        kind: "triangles".into(),
        preset: "pbrt".into(),
        builder: "exact".into(),
        percent: 10.0,
        seed: 1,
        mode: mode.into(),
        refine_seconds: 0.25 * refined_leaves as f64,
        refined_leaves,
        top_rule: if mode == "refine" { "expected:4096:64".into() } else { String::new() },
        ..Row::default()
    };
    let rows = vec![row("refill", 0), row("refine", 7)];
    write_rows(&path, &rows).unwrap();
    let head = std::fs::read_to_string(&path).unwrap().lines().next().unwrap().to_string();
    for col in ["mode", "refine_seconds", "refined_leaves", "top_rule"] {
        assert!(head.split(',').any(|c| c == col), "results.csv header lacks {col}: {head}");
    }
    assert_eq!(read_rows(&path).unwrap(), rows);
}

#[test]
fn results_without_a_mode_column_resume_as_refill_and_only_refine_rows_run() {
    let out = out_dir("oldcsv");
    let triangles = ["--kind", "triangles"];
    check_success(&small_run(&out, &[&triangles[..], &["--modes", "refill"]].concat()));
    let csv_path = out.join("results.csv");
    let refill = read_rows(&csv_path).unwrap();
    assert_eq!(refill.len(), 2);
    // Rewrite results.csv as a version before modes wrote it: without the mode's columns.
    let new_cols = ["mode", "refine_seconds", "refined_leaves", "top_rule", "builder"];
    let mut rd = csv::Reader::from_path(&csv_path).unwrap();
    let head = rd.headers().unwrap().clone();
    let keep: Vec<usize> = (0..head.len()).filter(|&i| !new_cols.contains(&&head[i])).collect();
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(keep.iter().map(|&i| &head[i])).unwrap();
    for rec in rd.records() {
        let rec = rec.unwrap();
        w.write_record(keep.iter().map(|&i| &rec[i])).unwrap();
    }
    std::fs::write(&csv_path, w.into_inner().unwrap()).unwrap();
    assert!(!std::fs::read_to_string(&csv_path).unwrap().contains("mode"));
    // The old rows read as refill.
    assert_eq!(read_rows(&csv_path).unwrap(), refill);
    check_success(&small_run(&out, &[&triangles[..], &["--resume"]].concat()));
    let rows = read_rows(&csv_path).unwrap();
    assert_eq!(rows.len(), 4);
    // The refill rows are kept as they were (their wall times too: they did not run again) ...
    assert_eq!(rows[..2], refill[..]);
    // ... and only the refine rows ran.
    assert!(rows[2..].iter().all(|r| r.mode == "refine" && !r.top_rule.is_empty()), "{:?}", &rows[2..]);
    assert_eq!(rows[2..].iter().map(|r| r.percent).collect::<Vec<_>>(), [100.0, 10.0]);
}

#[test]
fn verdict_says_whether_the_sah_at_50_percent_agrees_with_the_thesis() {
    let out = out_dir("agree");
    let mut args = vec!["experiment", "builtin:tetra:4", "--percents", "100,50", "--seeds", "1", "--no-trace"];
    args.extend(["--modes", "refill", "--quiet", "--out", out.to_str().unwrap()]);
    check_success(&kdsample(&args));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let ratios: Vec<f64> = json["summary"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["percent"] == 50.0)
        .map(|s| s["sah_ratio"].as_f64().unwrap())
        .collect();
    assert_eq!(ratios.len(), 2);
    // The thesis's SAH at 50% was x1.035-x1.214 of its full build's (data/thesis.json, Figure 3).
    let within = ratios.iter().filter(|&&x| x <= 1.2145).count();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let verdict = &md[md.find("## Verdict").unwrap()..md.find("Method:").unwrap()];
    assert!(verdict.contains("x1.035-x1.214"), "{verdict}");
    let want = match within {
        0 => "None of the 2 stays at or below the thesis's x1.214: at 50% we do not reproduce its figure".to_string(),
        2 => "All 2 rose no more than the thesis's x1.214: at 50% sampling costs no more here than there".to_string(),
        k => format!("{k} of 2 stay at or below the thesis's x1.214"),
    };
    assert!(verdict.contains(&want), "{ratios:?}: {verdict}");
}

/// A mesh file runs triangles alone by default, its report names the file (not the path it was given
/// by), and each verdict line ends with the command that applies it, which runs.
#[test]
fn a_mesh_file_runs_triangles_and_its_verdict_names_the_file_and_the_command_that_applies_it() {
    let out = out_dir("apply");
    std::fs::create_dir_all(&out).unwrap();
    // A 12 x 12 grid of quads, as an OBJ file in a folder of its own.
    let mut obj = String::new();
    for j in 0..13 {
        for i in 0..13 {
            obj += &format!("v {} {} {}\n", i, j, ((i * 7 + j * 3) % 5) as f32 * 0.3);
        }
    }
    for j in 0..12 {
        for i in 0..12 {
            let v = |di: usize, dj: usize| (j + dj) * 13 + i + di + 1;
            obj += &format!("f {} {} {} {}\n", v(0, 0), v(1, 0), v(1, 1), v(0, 1));
        }
    }
    let mesh = out.join("deep/folder/grid.obj");
    std::fs::create_dir_all(mesh.parent().unwrap()).unwrap();
    std::fs::write(&mesh, obj).unwrap();
    let res = out.join("results");
    let args = ["experiment", mesh.to_str().unwrap(), "--percents", "100,50", "--seeds", "1", "--ray-view", "16"];
    let o = kdsample(&with_extra([&args[..], &["--quiet", "--out", res.to_str().unwrap()]].concat(), &[]));
    check_success(&o);
    let rows = read_rows(&res.join("results.csv")).unwrap();
    assert!(!rows.is_empty() && rows.iter().all(|r| r.kind == "triangles"), "a mesh file runs triangles alone");
    let md = std::fs::read_to_string(res.join("report.md")).unwrap();
    let folder = mesh.parent().unwrap().to_str().unwrap();
    for l in md.lines().filter(|l| l.starts_with('#')) {
        assert!(!l.contains(folder), "a title names the file, not its path: {l}");
    }
    assert!(md.contains("### grid.obj"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("results.json")).unwrap()).unwrap();
    let rec = &json["recommendations"][0];
    let command = rec["command"].as_str().expect("a command");
    let python = rec["python"].as_str().expect("a Python call");
    assert!(command.starts_with(&format!("kdsample build {}", mesh.display())), "{command}");
    assert!(python.contains("kdsample.load(") && python.contains("KdTree(v, f, preset="), "{python}");
    let verdict = md.lines().find(|l| l.starts_with("- grid.obj (triangles): for ")).expect("the verdict line");
    assert!(verdict.contains(&format!("`{command}`")) && verdict.contains(&format!("`{python}`")), "{verdict}");
    // The command runs as printed (its words, no shell needed: the path has no spaces).
    let words: Vec<&str> = command.split(' ').skip(1).collect();
    let built = kdsample(&[&words[..], &["--quiet"]].concat());
    check_success(&built);
}

/// The verdict is stable: three runs of one small experiment name the same choice, or choices whose
/// uncertainty ranges overlap; and the two modes' 100% rows (the same tree) report the same ray time
/// within their stated noise. A timing test, so not in the default run: beside the suite's other tests
/// the machine's load swings (CI saw one tree's two measurements 2x apart); run it alone on a quiet
/// machine.
#[test]
#[ignore = "timing: run alone, `cargo test --release -p kdsample-cli --test experiment -- --ignored three_runs`"]
fn three_runs_give_the_same_verdict_or_overlapping_ones() {
    let mut recs = Vec::new();
    for i in 0..3 {
        let out = out_dir(&format!("stable{i}"));
        let args = ["experiment", "builtin:tetra:5", "--kind", "triangles", "--percents", "100,20,5", "--seeds", "1"];
        let o = kdsample(&with_extra(
            [&args[..], &["--ray-view", "48", "--quiet", "--out", out.to_str().unwrap()]].concat(),
            &[],
        ));
        check_success(&o);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
        let r = json["recommendations"][0].clone();
        assert!(r["budget_uncertainty"].as_f64().unwrap() > 0.0, "{r}");
        // 100% refill and refine: one tree, one ray time within the timing noise (and 5% more for the
        // machine between the two measurements).
        let rows = read_rows(&out.join("results.csv")).unwrap();
        let full: Vec<&Row> = rows.iter().filter(|r| r.percent == 100.0 && r.mode != "full").collect();
        assert_eq!(full.len(), 2);
        let (a, b) = (full[0].seconds_per_ray.unwrap(), full[1].seconds_per_ray.unwrap());
        let noise = full[0].trace_spread.unwrap() + full[1].trace_spread.unwrap() + 0.05;
        assert!((a / b - 1.0).abs() <= 3.0 * noise, "100% rows: {a} vs {b}, spreads {noise}");
        assert!(full.iter().all(|r| r.trace_samples.unwrap() >= 3), "at least 3 timing samples");
        recs.push(r);
    }
    let choice = |r: &serde_json::Value| {
        if r["beyond_noise"] == false {
            "full".to_string()
        } else {
            format!("{} {}", r["budget_mode"], r["budget_percent"])
        }
    };
    let range = |r: &serde_json::Value| {
        let (v, u) = (r["budget_seconds"].as_f64().unwrap(), r["budget_uncertainty"].as_f64().unwrap());
        (v - u, v + u)
    };
    for r in &recs[1..] {
        if choice(r) != choice(&recs[0]) {
            let ((a0, a1), (b0, b1)) = (range(r), range(&recs[0]));
            assert!(a0 <= b1 && b0 <= a1, "different verdicts whose ranges do not overlap: {r} / {}", recs[0]);
        }
    }
}
