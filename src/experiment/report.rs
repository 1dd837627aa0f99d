//! The experiment's outputs besides results.csv: summary over seeds, recommendations, results.json, and
//! report.md with the thesis's tables regenerated and set beside the thesis's own figures.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::{Plan, Row, write_atomic};
use crate::kdtree::BuildParams;
use crate::scene::PrimKind;

/// The thesis's figures (its Figures 2-8), kept in the project as data.
pub const THESIS_JSON: &str = include_str!("../../data/thesis.json");

/// Seconds per SAH unit when no triangle ray measurement of the scene exists (a nominal 1 ns).
pub const NOMINAL_SECONDS_PER_SAH: f64 = 1e-9;

/// The columns aggregated over seeds in summary.csv.
pub const METRICS: [&str; 15] = [
    "nodes",
    "inner_nodes",
    "leaves",
    "leaves_one_prim",
    "empty_leaves",
    "max_depth",
    "prim_refs",
    "sah_cost",
    "memory_bytes",
    "sample_seconds",
    "build_seconds",
    "refill_seconds",
    "cost_seconds",
    "total_seconds",
    "ray_seconds",
];

fn metric(r: &Row, name: &str) -> Option<f64> {
    Some(match name {
        "nodes" => r.nodes as f64,
        "inner_nodes" => r.inner_nodes as f64,
        "leaves" => r.leaves as f64,
        "leaves_one_prim" => r.leaves_one_prim as f64,
        "empty_leaves" => r.empty_leaves as f64,
        "max_depth" => r.max_depth as f64,
        "prim_refs" => r.prim_refs as f64,
        "sah_cost" => r.sah_cost,
        "memory_bytes" => r.memory_bytes as f64,
        "sample_seconds" => r.sample_seconds,
        "build_seconds" => r.build_seconds,
        "refill_seconds" => r.refill_seconds,
        "cost_seconds" => r.cost_seconds,
        "total_seconds" => r.total_seconds,
        "ray_seconds" => r.ray_seconds?,
        _ => return None,
    })
}

/// Median, min and max over the seeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agg {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

fn agg(v: &[f64]) -> Option<Agg> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let median = if n % 2 == 1 { s[n / 2] } else { 0.5 * (s[n / 2 - 1] + s[n / 2]) };
    Some(Agg { median, min: s[0], max: s[n - 1] })
}

/// One line of summary.csv: a scene x kind x percent over its seeds, with ratios to the 100% line.
#[derive(Clone, Debug, Serialize)]
pub struct SummaryRow {
    pub scene: String,
    pub kind: String,
    pub preset: String,
    pub percent: f64,
    pub seeds: usize,
    pub primitives: usize,
    pub sample_size: usize,
    pub max_depth_limit: u32,
    pub metrics: Vec<(String, Option<Agg>)>,
    /// Median SAH cost / median SAH cost at 100% (None without a 100% line).
    pub sah_ratio: Option<f64>,
    pub build_ratio: Option<f64>,
    pub total_ratio: Option<f64>,
}

impl SummaryRow {
    pub fn med(&self, name: &str) -> Option<f64> {
        self.metrics.iter().find(|(n, _)| n == name).and_then(|(_, a)| a.map(|a| a.median))
    }
}

/// Groups rows (in plan order) by scene x kind x percent.
pub fn summarize(rows: &[Row]) -> Vec<SummaryRow> {
    let mut out: Vec<SummaryRow> = Vec::new();
    let mut i = 0;
    while i < rows.len() {
        let r0 = &rows[i];
        let j = i + rows[i..]
            .iter()
            .take_while(|r| r.scene == r0.scene && r.kind == r0.kind && r.percent == r0.percent)
            .count();
        let g = &rows[i..j];
        let metrics = METRICS
            .iter()
            .map(|m| (m.to_string(), agg(&g.iter().filter_map(|r| metric(r, m)).collect::<Vec<_>>())))
            .collect();
        out.push(SummaryRow {
            scene: r0.scene.clone(),
            kind: r0.kind.clone(),
            preset: r0.preset.clone(),
            percent: r0.percent,
            seeds: g.len(),
            primitives: r0.primitives,
            sample_size: r0.sample_size,
            max_depth_limit: g.iter().map(|r| r.max_depth_limit).max().unwrap_or(0),
            metrics,
            sah_ratio: None,
            build_ratio: None,
            total_ratio: None,
        });
        i = j;
    }
    let base: Vec<Option<(f64, f64, f64)>> = out
        .iter()
        .map(|s| {
            let b = out.iter().find(|b| b.scene == s.scene && b.kind == s.kind && b.percent == 100.0)?;
            Some((b.med("sah_cost")?, b.med("build_seconds")?, b.med("total_seconds")?))
        })
        .collect();
    for (s, b) in out.iter_mut().zip(base) {
        if let Some((c, bt, tt)) = b {
            s.sah_ratio = s.med("sah_cost").map(|v| v / c);
            s.build_ratio = s.med("build_seconds").map(|v| v / bt);
            s.total_ratio = s.med("total_seconds").map(|v| v / tt);
        }
    }
    out
}

/// The recommended percent for a scene and kind by both criteria.
#[derive(Clone, Debug, Serialize)]
pub struct Recommendation {
    pub scene: String,
    pub kind: String,
    /// (a) The knee: the percent < 100 with the largest time saving per unit of SAH-cost increase.
    pub knee_percent: Option<f64>,
    /// (1 - T(p)/T(100)) / (C(p)/C(100) - 1) at the knee (infinite when the cost did not rise).
    pub knee_score: Option<f64>,
    /// (b) The percent minimising T(p) + R * t_ray(p).
    pub budget_percent: Option<f64>,
    /// T(p) + R * t_ray(p) at that percent, in seconds.
    pub budget_seconds: Option<f64>,
    pub ray_budget: f64,
    /// Where t_ray came from: "measured" (traced rays), "scaled" (SAH x the scene's measured seconds per SAH
    /// unit on triangles) or "nominal" (SAH x 1 ns).
    pub ray_cost_source: String,
}

/// Both recommendations for every scene x kind in the summary.
pub fn recommend(summary: &[SummaryRow], ray_budget: f64) -> Vec<Recommendation> {
    let mut out = Vec::new();
    let mut groups: Vec<(String, String)> = Vec::new();
    for s in summary {
        if !groups.iter().any(|(a, b)| *a == s.scene && *b == s.kind) {
            groups.push((s.scene.clone(), s.kind.clone()));
        }
    }
    for (scene, kind) in groups {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        // (a) knee
        let mut knee: Option<(f64, f64, f64)> = None; // (score, saving, percent)
        for s in g.iter().filter(|s| s.percent < 100.0) {
            let (Some(cr), Some(tr)) = (s.sah_ratio, s.total_ratio) else { continue };
            let saving = 1.0 - tr;
            let rise = cr - 1.0;
            let score = if rise > 1e-12 {
                saving / rise
            } else if saving > 0.0 {
                f64::INFINITY
            } else {
                continue;
            };
            let better = match knee {
                None => true,
                Some((bs, bsave, _)) => score > bs || (score == bs && saving > bsave),
            };
            if better {
                knee = Some((score, saving, s.percent));
            }
        }
        // (b) build time + R x cost per ray
        let tri_unit = summary
            .iter()
            .find(|s| s.scene == scene && s.kind == "triangles" && s.percent == 100.0)
            .and_then(|s| Some(s.med("ray_seconds")? / s.med("sah_cost")?));
        let source = if kind == "triangles" && g.iter().all(|s| s.med("ray_seconds").is_some()) {
            "measured"
        } else if tri_unit.is_some() {
            "scaled"
        } else {
            "nominal"
        };
        let mut best: Option<(f64, f64)> = None;
        for s in &g {
            let (Some(t), Some(c)) = (s.med("total_seconds"), s.med("sah_cost")) else { continue };
            let per_ray = match source {
                "measured" => s.med("ray_seconds").unwrap_or(f64::NAN),
                "scaled" => c * tri_unit.unwrap_or(NOMINAL_SECONDS_PER_SAH),
                _ => c * NOMINAL_SECONDS_PER_SAH,
            };
            let v = t + ray_budget * per_ray;
            if best.is_none_or(|(bv, _)| v < bv) {
                best = Some((v, s.percent));
            }
        }
        out.push(Recommendation {
            scene,
            kind,
            knee_percent: knee.map(|k| k.2),
            knee_score: knee.map(|k| k.0),
            budget_percent: best.map(|b| b.1),
            budget_seconds: best.map(|b| b.0),
            ray_budget,
            ray_cost_source: source.into(),
        });
    }
    out
}

/// The run's context for results.json and report.md.
pub fn context(plan: &Plan, wall_seconds: f64) -> serde_json::Value {
    json!({
        "version": env!("CARGO_PKG_VERSION"),
        "parameters": {
            "scenes": plan.scenes,
            "kinds": plan.kinds,
            "percents": plan.percents,
            "seeds": plan.seeds,
            "points_preset": plan.points_preset.name(),
            "triangles_preset": plan.triangles_preset.name(),
            "points_params": BuildParams::preset(plan.points_preset),
            "triangles_params": BuildParams::preset(plan.triangles_preset),
            "depth_from": plan.depth_from.name(),
            "ray_budget": plan.ray_budget,
            "ray_view_size": plan.ray_view,
            "quick": plan.quick,
            "resume": plan.resume,
        },
        "threads": rayon::current_num_threads(),
        "cpu_model": cpu_model(),
        "date": utc_now(),
        "wall_seconds": wall_seconds,
    })
}

/// The CPU's model name from /proc/cpuinfo ("unknown" elsewhere).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The current UTC time as ISO 8601, from the system clock (civil-from-days, no date crate).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

fn write_summary_csv(path: &Path, summary: &[SummaryRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> =
        ["scene", "kind", "preset", "percent", "seeds", "primitives", "sample_size", "max_depth_limit"]
            .map(String::from)
            .to_vec();
    for m in METRICS {
        for a in ["median", "min", "max"] {
            head.push(format!("{m}_{a}"));
        }
    }
    head.extend(["sah_ratio", "build_ratio", "total_ratio"].map(String::from));
    w.write_record(&head)?;
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for s in summary {
        let mut rec = vec![
            s.scene.clone(),
            s.kind.clone(),
            s.preset.clone(),
            s.percent.to_string(),
            s.seeds.to_string(),
            s.primitives.to_string(),
            s.sample_size.to_string(),
            s.max_depth_limit.to_string(),
        ];
        for (_, a) in &s.metrics {
            rec.push(opt(a.map(|a| a.median)));
            rec.push(opt(a.map(|a| a.min)));
            rec.push(opt(a.map(|a| a.max)));
        }
        rec.extend([opt(s.sah_ratio), opt(s.build_ratio), opt(s.total_ratio)]);
        w.write_record(&rec)?;
    }
    write_atomic(path, &w.into_inner().context("flushing CSV")?)
}

fn summary_json(s: &SummaryRow) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    m.insert("scene".into(), json!(s.scene));
    m.insert("kind".into(), json!(s.kind));
    m.insert("preset".into(), json!(s.preset));
    m.insert("percent".into(), json!(s.percent));
    m.insert("seeds".into(), json!(s.seeds));
    m.insert("primitives".into(), json!(s.primitives));
    m.insert("sample_size".into(), json!(s.sample_size));
    m.insert("max_depth_limit".into(), json!(s.max_depth_limit));
    for (name, a) in &s.metrics {
        m.insert(name.clone(), json!(a));
    }
    m.insert("sah_ratio".into(), json!(s.sah_ratio));
    m.insert("build_ratio".into(), json!(s.build_ratio));
    m.insert("total_ratio".into(), json!(s.total_ratio));
    serde_json::Value::Object(m)
}

/// A file-name-safe form of a scene spec.
pub fn slug(scene: &str) -> String {
    let base = if scene.starts_with("builtin:") {
        scene.to_string()
    } else {
        Path::new(scene).file_name().map_or(scene.to_string(), |n| n.to_string_lossy().into_owned())
    };
    base.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect()
}

/// Writes summary.csv, results.json, plots/ and report.md; returns the paths written.
pub fn write_outputs(plan: &Plan, rows: &[Row], wall_seconds: f64) -> Result<Vec<String>> {
    let out = &plan.out;
    let summary = summarize(rows);
    let recs = recommend(&summary, plan.ray_budget);
    let ctx = context(plan, wall_seconds);
    let mut written = vec![out.join("results.csv").display().to_string()];
    let p = out.join("summary.csv");
    write_summary_csv(&p, &summary)?;
    written.push(p.display().to_string());
    let doc = json!({
        "context": ctx,
        "rows": rows,
        "summary": summary.iter().map(summary_json).collect::<Vec<_>>(),
        "recommendations": recs,
    });
    let p = out.join("results.json");
    write_atomic(&p, serde_json::to_string_pretty(&doc)?.as_bytes())?;
    written.push(p.display().to_string());
    let plots = super::plot::write_plots(&out.join("plots"), &summary);
    let (plot_files, plot_error) = match plots {
        Ok(files) => (files, None),
        Err(e) => (Vec::new(), Some(format!("{e:#}"))),
    };
    if let Some(e) = &plot_error
        && !plan.quiet
    {
        eprintln!("kdsample: warning: plots not written: {e}");
    }
    written.extend(plot_files.iter().map(|f| out.join(f).display().to_string()));
    let md = markdown(plan, &ctx, &summary, &recs, &plot_files, plot_error.as_deref())?;
    let p = out.join("report.md");
    write_atomic(&p, md.as_bytes())?;
    written.push(p.display().to_string());
    Ok(written)
}

/// The thesis's data file, parsed.
#[derive(Deserialize)]
pub struct Thesis {
    pub source: String,
    pub note: String,
    pub scenes: Vec<ThesisScene>,
    pub percents: Vec<f64>,
    pub sah_cost: std::collections::BTreeMap<String, Vec<f64>>,
    pub build_seconds: std::collections::BTreeMap<String, Vec<f64>>,
}

#[derive(Deserialize)]
pub struct ThesisScene {
    pub name: String,
    pub primitives: u64,
    pub max_levels_allowed: u32,
}

pub fn thesis() -> Result<Thesis> {
    serde_json::from_str(THESIS_JSON).context("parsing data/thesis.json")
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// report.md: context, the thesis's Figures 2-8 regenerated, ratios beside the thesis's, recommendations, plots.
fn markdown(
    plan: &Plan,
    ctx: &serde_json::Value,
    summary: &[SummaryRow],
    recs: &[Recommendation],
    plots: &[String],
    plot_error: Option<&str>,
) -> Result<String> {
    let th = thesis()?;
    let mut md = String::new();
    let w = &mut md;
    writeln!(w, "# Sampled construction of SAH k-d trees: the thesis's experiment\n")?;
    writeln!(
        w,
        "kdsample {} on {} ({} threads), {}; wall time {:.1} s for this invocation.\n",
        ctx["version"].as_str().unwrap_or(""),
        ctx["cpu_model"].as_str().unwrap_or(""),
        ctx["threads"],
        ctx["date"].as_str().unwrap_or(""),
        ctx["wall_seconds"].as_f64().unwrap_or(0.0)
    )?;
    writeln!(
        w,
        "Method: for each scene, kind, percent p and seed: shuffle the primitives with a seeded PCG generator \
         (points: the unique vertices), take the first ceil(p% x N), build the SAH tree on them, empty its leaves, \
         refill them with all N primitives and compute the SAH cost bottom-up (leaf `isect x n`, inner \
         `trav + SA_L/SA x C(L) + SA_R/SA x C(R)`). Presets: points `{}`, triangles `{}`; depth rule from the {} \
         count; {} seeds (1..={}); tables show medians over the seeds. Times are wall seconds with all threads: \
         *build* is the builder's own time, *total* adds sampling, refilling and costing.\n",
        plan.points_preset.name(),
        plan.triangles_preset.name(),
        plan.depth_from.name(),
        plan.seeds,
        plan.seeds
    )?;
    if plan.scenes.iter().all(|s| super::DEFAULT_SCENES.contains(&s.as_str()))
        || plan.scenes.iter().all(|s| super::QUICK_SCENES.contains(&s.as_str()))
    {
        writeln!(
            w,
            "Scenes: the {} built-in set, four procedural scenes of different character, at sizes chosen so that \
             the whole run takes a few minutes on a 2-core machine (the thesis's scenes had 0.43M to 5.5M points; \
             larger sizes are available, see `kdsample scenes`).\n",
            if plan.quick { "`--quick`" } else { "default" }
        )?;
    }
    let groups = groups(summary);
    for kind in [PrimKind::Points, PrimKind::Triangles] {
        let kname = kind.to_string();
        let scenes: Vec<&str> = groups.iter().filter(|(_, k)| *k == kname).map(|(s, _)| s.as_str()).collect();
        if scenes.is_empty() {
            continue;
        }
        let get = |scene: &str, p: f64| summary.iter().find(|s| s.scene == scene && s.kind == kname && s.percent == p);
        let percents: Vec<f64> = {
            let mut v: Vec<f64> = Vec::new();
            for s in summary.iter().filter(|s| s.kind == kname) {
                if !v.contains(&s.percent) {
                    v.push(s.percent);
                }
            }
            v
        };
        writeln!(w, "## {kname}\n")?;
        // Figure 2
        writeln!(w, "### Tree levels and primitive numbers (thesis Figure 2)\n")?;
        writeln!(w, "| | {} |", scenes.join(" | "))?;
        writeln!(w, "|---|{}", "---|".repeat(scenes.len()))?;
        let row = |name: &str, val: &dyn Fn(&SummaryRow) -> String| -> String {
            let cells: Vec<String> =
                scenes.iter().map(|s| get(s, 100.0).or_else(|| get(s, percents[0])).map_or("-".into(), val)).collect();
            format!("| {name} | {} |", cells.join(" | "))
        };
        writeln!(w, "{}", row("max tree levels allowed", &|s| s.max_depth_limit.to_string()))?;
        writeln!(w, "{}", row("levels reached (full build)", &|s| f(s.med("max_depth"), 0)))?;
        writeln!(w, "{}", row("primitives", &|s| s.primitives.to_string()))?;
        writeln!(w)?;
        // Figures 3 and 4
        let mut tables = vec![
            ("SAH cost per percent (thesis Figure 3)".to_string(), "sah_cost", 3, 1.0),
            ("Build time per percent, builder only, seconds (thesis Figure 4)".to_string(), "build_seconds", 3, 1.0),
            ("Refill time per percent, seconds".to_string(), "refill_seconds", 3, 1.0),
            ("Total time per percent: sample + build + refill + cost, seconds".to_string(), "total_seconds", 3, 1.0),
        ];
        if kind == PrimKind::Triangles {
            tables.push((
                format!(
                    "Measured time per ray, ns (standard view at {0}x{0}, primary + one shadow ray per hit, all \
                     threads, faster of two runs)",
                    plan.ray_view
                ),
                "ray_seconds",
                0,
                1e9,
            ));
        }
        for (title, m, digits, scale) in tables {
            writeln!(w, "### {title}\n")?;
            writeln!(w, "| percent | {} |", scenes.join(" | "))?;
            writeln!(w, "|---|{}", "---|".repeat(scenes.len()))?;
            for &p in &percents {
                let cells: Vec<String> =
                    scenes.iter().map(|s| f(get(s, p).and_then(|r| r.med(m)).map(|v| v * scale), digits)).collect();
                writeln!(w, "| {p} | {} |", cells.join(" | "))?;
            }
            writeln!(w)?;
        }
        // Figures 5-8
        for s in &scenes {
            writeln!(w, "### Nodes and levels per percent: {s} (thesis Figures 5-8)\n")?;
            writeln!(
                w,
                "| percent | sample | nodes | inner nodes | leaves | leaves with 1 primitive | empty leaves | levels | \
                 primitive refs |"
            )?;
            writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
            for &p in &percents {
                let Some(r) = get(s, p) else { continue };
                writeln!(
                    w,
                    "| {p} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    r.sample_size,
                    f(r.med("nodes"), 0),
                    f(r.med("inner_nodes"), 0),
                    f(r.med("leaves"), 0),
                    f(r.med("leaves_one_prim"), 0),
                    f(r.med("empty_leaves"), 0),
                    f(r.med("max_depth"), 0),
                    f(r.med("prim_refs"), 0)
                )?;
            }
            writeln!(w)?;
        }
        // Ratios beside the thesis's
        writeln!(w, "### Ratios to 100%: SAH cost x, build time x (ours: total time), beside the thesis's\n")?;
        writeln!(
            w,
            "Ours are {kname}; the thesis's columns are **the thesis's own figures** (points, its machine; from \
             `data/thesis.json`).\n"
        )?;
        let mut head: Vec<String> = scenes.iter().map(|s| format!("{s} SAH x | {s} time x")).collect();
        head.extend(th.scenes.iter().map(|t| format!("thesis {0} SAH x | thesis {0} time x", t.name)));
        writeln!(w, "| percent | {} |", head.join(" | "))?;
        writeln!(w, "|---|{}", "---|---|".repeat(scenes.len() + th.scenes.len()))?;
        for &p in &percents {
            let mut cells: Vec<String> = scenes
                .iter()
                .map(|s| {
                    let r = get(s, p);
                    format!("{} | {}", f(r.and_then(|r| r.sah_ratio), 3), f(r.and_then(|r| r.total_ratio), 3))
                })
                .collect();
            let ti = th.percents.iter().position(|&q| q == p);
            for t in &th.scenes {
                let ratio = |m: &std::collections::BTreeMap<String, Vec<f64>>| {
                    let v = m.get(&t.name)?;
                    Some(v[ti?] / v[th.percents.iter().position(|&q| q == 100.0)?])
                };
                cells.push(format!("{} | {}", f(ratio(&th.sah_cost), 3), f(ratio(&th.build_seconds), 3)));
            }
            writeln!(w, "| {p} | {} |", cells.join(" | "))?;
        }
        writeln!(w)?;
    }
    // Recommendations
    writeln!(w, "## Recommendations\n")?;
    writeln!(
        w,
        "With T(p) the median total time (sample + build + refill + cost) and C(p) the median SAH cost at p%:\n\n\
         - **(a) knee** (the thesis's criterion made explicit): among p < 100, the p maximising \
         `(1 - T(p)/T(100)) / (C(p)/C(100) - 1)`, the build-time saving per unit of relative SAH-cost increase; \
         a p whose cost did not rise at all while time fell scores infinity (ties: larger saving).\n\
         - **(b) ray budget**: the p minimising `T(p) + R x t_ray(p)` for R = {} rays. For triangles t_ray is \
         measured: the mean seconds per ray (all threads) of the standard view at {}x{} pixels with one shadow ray \
         per hit, traced through that very tree. For points (no rays) t_ray = C(p) x the scene's measured seconds \
         per SAH unit on its 100% triangle tree (\"scaled\"), or C(p) x 1 ns without one (\"nominal\").\n",
        plan.ray_budget, plan.ray_view, plan.ray_view
    )?;
    writeln!(
        w,
        "| scene | kind | (a) knee percent | knee score | (b) budget percent | T + R x t_ray (s) | t_ray from |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|")?;
    for r in recs {
        writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} |",
            r.scene,
            r.kind,
            r.knee_percent.map_or("-".into(), |p| p.to_string()),
            f(r.knee_score, 2),
            r.budget_percent.map_or("-".into(), |p| p.to_string()),
            f(r.budget_seconds, 3),
            r.ray_cost_source
        )?;
    }
    writeln!(w, "\nThe thesis concluded that 50% is the best trade-off for its scenes.\n")?;
    // Plots
    writeln!(w, "## Plots (thesis Figures 9-12 and more)\n")?;
    if let Some(e) = plot_error {
        writeln!(w, "Plots could not be drawn: {e}\n")?;
    }
    for p in plots.iter().filter(|p| p.ends_with(".svg")) {
        writeln!(w, "![{p}]({p})\n")?;
    }
    writeln!(w, "PNG versions of every plot are beside the SVGs in `plots/`.\n")?;
    writeln!(w, "---\nThesis data: {}. {}", th.source, th.note)?;
    Ok(md)
}

/// (scene, kind) pairs in summary order.
pub fn groups(summary: &[SummaryRow]) -> Vec<(String, String)> {
    let mut g: Vec<(String, String)> = Vec::new();
    for s in summary {
        if !g.iter().any(|(a, b)| *a == s.scene && *b == s.kind) {
            g.push((s.scene.clone(), s.kind.clone()));
        }
    }
    g
}
