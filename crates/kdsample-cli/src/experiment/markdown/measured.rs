//! "Real rays through every triangle tree": per traced scene, the SAH beside the measured cost, the
//! cost model that best predicts time, speed, build time and break-even rays, per ray type, heatmaps
//! and the two ray plots.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::format::{f, model_label, preset_isect, ray_count, scene_title};
use super::super::report_data::ReportData;
use super::super::summary::{BreakEven, SummaryRow, full_line, groups, model_metric};
use super::super::trace::{RAY_TYPES, TIMING_RUNS};
use super::table::{MAX_BODY_COLUMNS, Table, caption, rays_text, total_stages, untraced_rays};
use kdsample::kdtree::BuildParams;

/// One traced scene's lines (every mode and percent) and what its tables share.
struct Traced<'a> {
    scene: &'a str,
    g: Vec<&'a SummaryRow>,
    /// Several modes: tables get a first column naming each line's mode.
    multi: bool,
    /// The caption's rays: what every tree of the scene traced.
    all_rays: String,
    params: BuildParams,
    /// The best-predicting cost model's name and r, where there is one.
    best: Option<(String, f64)>,
}

impl Traced<'_> {
    /// A row's leading cells: its mode (with several modes) and its percent.
    fn lead(&self, s: &SummaryRow) -> Vec<String> {
        let mut cells: Vec<String> = if self.multi { vec![s.mode.clone()] } else { Vec::new() };
        cells.push(s.percent.to_string());
        cells
    }

    /// A header with the leading columns.
    fn head(&self, rest: &[&str]) -> Vec<String> {
        let mut head: Vec<String> = if self.multi { vec!["mode".into()] } else { Vec::new() };
        head.push("percent".into());
        head.extend(rest.iter().map(|s| s.to_string()));
        head
    }
}

/// The section; without traced scenes, a sentence saying so.
pub(super) fn section(w: &mut String, appendix: &mut String, d: &ReportData) -> Result<()> {
    let summary = &d.lines;
    let scenes: Vec<String> = groups(summary)
        .into_iter()
        .filter(|(_, k)| k == "triangles")
        .filter(|(s, k)| summary.iter().any(|r| r.scene == *s && r.kind == *k && r.med("measured_cost").is_some()))
        .map(|(s, _)| s)
        .collect();
    writeln!(w, "## Real rays through every triangle tree: measured cost beside the SAH estimate\n")?;
    if scenes.is_empty() {
        writeln!(
            w,
            "No rays were traced in this run (`--no-trace` or `--ray-view 0`): the tables above give SAH costs \
             only. Points have no surface, so points trees are never traced.\n"
        )?;
        return Ok(());
    }
    let params = BuildParams::preset(d.plan.triangles_preset);
    intro(w, d, &params)?;
    for scene in &scenes {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == *scene && s.kind == "triangles").collect();
        let fit = d.fits.iter().find(|m| m.scene == *scene && m.kind == "triangles");
        let t = Traced {
            scene,
            all_rays: rays_text(&g, &["primary", "shadow", "bounce"], d.plan.ray_view)
                .unwrap_or_else(|| untraced_rays("triangles")),
            g,
            multi: d.modes.len() > 1,
            params,
            best: fit.and_then(|m| Some((m.best_model.clone()?, m.best_r?))),
        };
        scene_section(w, appendix, d, &t)?;
    }
    Ok(())
}

/// What is traced, how it is timed and counted, and what a break-even count means.
fn intro(w: &mut String, d: &ReportData, params: &BuildParams) -> Result<()> {
    writeln!(
        w,
        "For every triangles tree (every scene x percent x seed) the standard view's primary rays at {v}x{v} \
         pixels are traced, then one shadow ray per primary hit toward the point light and one cosine-weighted \
         diffuse bounce ray per primary hit (directions from a fixed seed, so every tree of a scene traces the very \
         same rays; sampling changes speed, never hits). Shadow and bounce rays start in the leaf of their primary \
         ray's hit in the tree being traced (found by one untimed primary pass), as a renderer's would, instead of \
         descending from the root; the answers are the same. Each ray type is traced three times: once with counters \
         (nodes visited, triangles tested, hits), then uncounted on 1 thread and on all threads, the faster of {runs} \
         runs each, so counting does not distort the timing. The **measured cost** per ray is \
         `trav x nodes + isect x tests` with the preset's own costs (trav {trav}, isect {isect}), the quantity the \
         SAH cost estimates; the SAH assumes a ray that crosses the whole tree, real rays stop at their first hit. \
         Tables show medians over the seeds; *x* columns are ratios to 100%; *T(p)* is the total build time (sample \
         + build + refill + cost), *trace s* the all-threads time for all the tree's rays, *ns/ray* their mean. \
         Points have no surface: points trees keep the SAH cost only.\n",
        v = d.plan.ray_view,
        runs = TIMING_RUNS,
        trav = params.trav_cost,
        isect = params.isect_cost,
    )?;
    writeln!(
        w,
        "**Break-even ray count**: below it, sampling at p beats the full build, i.e. \
         `T(p) + R t(p) < T(100) + R t(100)` for R rays, at R < (T(100) - T(p)) / (t(p) - t(100)) with t the \
         measured seconds per ray; *always* when the sampled tree's rays are no slower, *never* when its build is no \
         faster (*above N*: slower build but faster rays, so only more than N rays pay). Times per ray are wall \
         times on a possibly shared machine (see the load average above): differences of a few percent between \
         percents are within their noise, which can turn a large break-even count into *always*; the counts \
         (nodes, tests, measured cost) are exact and repeatable.\n"
    )?;
    Ok(())
}

/// One traced scene: its ray counts, then each of its tables and notes.
fn scene_section(w: &mut String, appendix: &mut String, d: &ReportData, t: &Traced) -> Result<()> {
    writeln!(w, "### {}\n", scene_title(t.scene))?;
    ray_counts(w, t)?;
    let wide = wide_table(t);
    counted(w, d, t, &wide)?;
    best_model(w, d, t)?;
    disagreement(w, d, t)?;
    let timed = format!(
        "T(p) = {}; trace s, Mrays/s and ns/ray: tracing all the tree's rays once (1 thread or all threads, \
         faster of {} runs); break-even rays: both",
        total_stages(&t.g),
        TIMING_RUNS
    );
    writeln!(w, "Build and trace time, and the break-even ray count.\n")?;
    wide.select(&[
        "mode",
        "percent",
        "T(p) s",
        "trace s",
        "Mrays/s 1 thread",
        "Mrays/s all threads",
        "ns/ray",
        "ns/ray x",
        "break-even rays",
    ])
    .write(w, &caption(&t.all_rays, &timed))?;
    writeln!(appendix, "### {}: real rays, every column in one table\n", scene_title(t.scene))?;
    wide.write(appendix, &caption(&t.all_rays, &format!("SAH and measured cost counted, not timed; {timed}")))?;
    per_type(w, appendix, t)?;
    heatmaps_and_plots(w, d, t)
}

/// "Rays per tree: ..." from the first traced line.
fn ray_counts(w: &mut String, t: &Traced) -> Result<()> {
    let Some(s) = t.g.iter().find(|s| s.med("primary_rays").is_some()) else { return Ok(()) };
    let n = |r: &str| s.med(&format!("{r}_rays")).unwrap_or(0.0);
    let hf = |r: &str| 100.0 * s.med(&format!("{r}_hit_fraction")).unwrap_or(0.0);
    let per_tree: f64 = RAY_TYPES.iter().map(|r| n(r.name())).sum();
    let trees: usize = t.g.iter().filter(|s| s.med("primary_rays").is_some()).map(|s| s.seeds).sum();
    writeln!(
        w,
        "Rays per tree: {:.0} primary ({:.1}% hit), {:.0} shadow ({:.1}% blocked), {:.0} bounce ({:.1}% hit) = \
         {:.0} rays; {} rays through the {trees} trees of this scene, each traced once counted and {} times \
         timed.\n",
        n("primary"),
        hf("primary"),
        n("shadow"),
        hf("shadow"),
        n("bounce"),
        hf("bounce"),
        per_tree,
        ray_count(per_tree * trees as f64),
        2 * TIMING_RUNS
    )?;
    Ok(())
}

/// One wide table of every number per line (mode, percent), kept whole in the appendix; the body shows
/// it in narrow parts.
fn wide_table(t: &Traced) -> Table {
    let mut wide = Table::new(t.head(&[
        "SAH cost",
        "SAH x",
        "measured cost/ray",
        "measured x",
        "primary",
        "shadow",
        "bounce",
        "Mrays/s 1 thread",
        "Mrays/s all threads",
        "T(p) s",
        "trace s",
        "ns/ray",
        "ns/ray x",
        "break-even rays",
    ]));
    for s in &t.g {
        let rays: Option<f64> = RAY_TYPES.iter().map(|r| s.med(&format!("{}_rays", r.name()))).sum::<Option<f64>>();
        let mr = |secs: Option<f64>| Some(rays? / secs? * 1e-6);
        let mut cells = t.lead(s);
        cells.extend([
            f(s.med("sah_cost"), 1),
            f(s.sah_ratio, 2),
            f(s.med("measured_cost"), 1),
            f(s.measured_ratio, 2),
            f(s.med("primary_measured_cost"), 1),
            f(s.med("shadow_measured_cost"), 1),
            f(s.med("bounce_measured_cost"), 1),
            f(mr(s.med("trace_seconds_1t")), 2),
            f(mr(s.med("trace_seconds")), 2),
            f(s.med("total_seconds"), 3),
            f(s.med("trace_seconds"), 3),
            f(s.med("seconds_per_ray").map(|v| v * 1e9), 0),
            f(s.seconds_per_ray_ratio, 2),
            s.break_even.map_or("-".into(), BreakEven::text),
        ]);
        wide.row(cells);
    }
    wide
}

/// The SAH estimate beside the measured cost, and their correlations.
fn counted(w: &mut String, d: &ReportData, t: &Traced, wide: &Table) -> Result<()> {
    let counted = format!(
        "none (counted: measured cost = trav {} x nodes + isect {} x tests per ray; primary, shadow, bounce: \
         per type)",
        t.params.trav_cost, t.params.isect_cost
    );
    writeln!(w, "Counted cost per ray: the SAH estimate beside the measured cost.\n")?;
    wide.select(&[
        "mode",
        "percent",
        "SAH cost",
        "SAH x",
        "measured cost/ray",
        "measured x",
        "primary",
        "shadow",
        "bounce",
    ])
    .write(w, &caption(&t.all_rays, &counted))?;
    for c in d.corr.iter().filter(|c| c.scene == t.scene && c.kind == "triangles") {
        writeln!(
            w,
            "Pearson correlation with the SAH cost over the {} percents{} (medians): measured cost **r = {}** \
             (primary {}, shadow {}, bounce {}); measured seconds per ray r = {}. Measured cost with measured \
             seconds per ray: r = {}.\n",
            c.percents,
            if t.multi { format!(" of the {} mode", c.mode) } else { String::new() },
            f(c.sah_vs_measured, 3),
            f(c.sah_vs_primary, 3),
            f(c.sah_vs_shadow, 3),
            f(c.sah_vs_bounce, 3),
            f(c.sah_vs_seconds_per_ray, 3),
            f(c.measured_vs_seconds_per_ray, 3)
        )?;
    }
    Ok(())
}

/// A line's SAH under `model` as a ratio to the full build's.
fn model_ratio(d: &ReportData, s: &SummaryRow, model: &str) -> Option<f64> {
    let col = model_metric(model);
    Some(s.med(&col)? / full_line(&d.lines, &s.scene, &s.kind)?.med(&col)?)
}

/// The SAH under the cost model whose SAH follows measured time best over this scene's trees.
fn best_model(w: &mut String, d: &ReportData, t: &Traced) -> Result<()> {
    let fit = d.fits.iter().find(|m| m.scene == t.scene && m.kind == "triangles");
    let (Some(fit), Some((model, r))) = (fit, &t.best) else {
        writeln!(
            w,
            "No cost model's SAH could be set against measured time here (fewer than 3 traced trees with the \
             models' SAH, or no spread).\n"
        )?;
        return Ok(());
    };
    let all_r: Vec<String> =
        fit.correlations.iter().map(|c| format!("{} {}", model_label(&c.model), f(c.r, 3))).collect();
    writeln!(
        w,
        "SAH under the cost model that best predicts measured time: Pearson r of each model's SAH with the \
         measured ns/ray over the {} traced trees of this scene (every mode, percent and seed): {}.\n",
        fit.trees,
        all_r.join(", ")
    )?;
    let best_head = format!("SAH (best-predicting model: {model}, r = {r:.3})");
    let mut table = Table::new(t.head(&[
        &best_head,
        "best-model SAH x",
        "SAH x (preset's costs)",
        "measured x",
        "ns/ray",
        "ns/ray x",
    ]));
    for s in &t.g {
        let mut cells = t.lead(s);
        cells.extend([
            f(s.med(&model_metric(model)), 1),
            f(model_ratio(d, s, model), 2),
            f(s.sah_ratio, 2),
            f(s.measured_ratio, 2),
            f(s.med("seconds_per_ray").map(|v| v * 1e9), 0),
            f(s.seconds_per_ray_ratio, 2),
        ]);
        table.row(cells);
    }
    table.write(
        w,
        &caption(
            &t.all_rays,
            &format!(
                "ns/ray: tracing all the tree's rays, all threads, faster of {TIMING_RUNS} runs, no build stage; SAH \
                 and measured cost counted, not timed"
            ),
        ),
    )
}

/// Where counted cost and measured time part ways (e.g. x158 against x1.7 at 1%), why.
fn disagreement(w: &mut String, d: &ReportData, t: &Traced) -> Result<()> {
    let smallest = t.g.iter().filter(|s| s.percent < 100.0).min_by(|a, b| a.percent.total_cmp(&b.percent));
    let Some(s) = smallest else { return Ok(()) };
    let (Some(mx), Some(tx)) = (s.measured_ratio, s.seconds_per_ray_ratio) else { return Ok(()) };
    if mx <= 1.5 * tx.max(1e-9) {
        return Ok(());
    }
    let under_best = t.best.as_ref().and_then(|(model, r)| {
        Some(format!(
            " Under the best-predicting model ({}, r = {r:.3}) the SAH there is x{:.2} of the full build's.",
            model_label(model),
            model_ratio(d, s, model)?
        ))
    });
    writeln!(
        w,
        "Counted cost and measured time disagree ({} at {}%: measured cost x{:.1}, ns/ray x{:.2}) because \
         the counted cost prices a triangle test at the preset's isect ({}) against 1 per node, while on \
         this kernel a 4-wide leaf test costs about a fifth of a node visit (`kdsample calibrate`: {:.1} ns \
         per node, {:.1} ns per test), so the extra tests of full leaves cost little time.{}\n",
        s.mode,
        s.percent,
        mx,
        tx,
        preset_isect(&s.preset),
        kdsample::kdtree::stats::CALIBRATED_NS_PER_NODE,
        kdsample::kdtree::stats::CALIBRATED_NS_PER_TEST,
        under_best.unwrap_or_default(),
    )?;
    Ok(())
}

/// Per ray type: nodes visited and triangles tested per ray, and Mrays/s on 1 thread / all threads.
fn per_type(w: &mut String, appendix: &mut String, t: &Traced) -> Result<()> {
    let mut per_type = Table::new(t.head(&[
        "primary nodes",
        "primary tests",
        "shadow nodes",
        "shadow tests",
        "bounce nodes",
        "bounce tests",
        "primary Mrays/s",
        "shadow Mrays/s",
        "bounce Mrays/s",
    ]));
    for s in &t.g {
        let m = |r: &str, x: &str| s.med(&format!("{r}_{x}"));
        let speed = |r: &str| format!("{} / {}", f(m(r, "mrays_1t"), 2), f(m(r, "mrays"), 2));
        let mut cells = t.lead(s);
        cells.extend([
            f(m("primary", "nodes_per_ray"), 1),
            f(m("primary", "tests_per_ray"), 1),
            f(m("shadow", "nodes_per_ray"), 1),
            f(m("shadow", "tests_per_ray"), 1),
            f(m("bounce", "nodes_per_ray"), 1),
            f(m("bounce", "tests_per_ray"), 1),
            speed("primary"),
            speed("shadow"),
            speed("bounce"),
        ]);
        per_type.row(cells);
    }
    let speeds = format!(
        "Mrays/s: tracing each type's rays alone, 1 thread / all threads, faster of {TIMING_RUNS} runs; no build stage"
    );
    writeln!(w, "Per ray type: nodes visited and triangles tested per ray, Mrays/s on 1 thread / all threads.\n")?;
    per_type
        .select(&[
            "mode",
            "percent",
            "primary nodes",
            "primary tests",
            "shadow nodes",
            "shadow tests",
            "bounce nodes",
            "bounce tests",
        ])
        .write(w, &caption(&t.all_rays, "none (counted nodes visited and triangles tested per ray of each type)"))?;
    per_type
        .select(&["mode", "percent", "primary Mrays/s", "shadow Mrays/s", "bounce Mrays/s"])
        .write(w, &caption(&t.all_rays, &speeds))?;
    if per_type.head.len() > MAX_BODY_COLUMNS {
        writeln!(appendix, "### {}: per ray type, every column in one table\n", scene_title(t.scene))?;
        per_type.write(appendix, &caption(&t.all_rays, &format!("nodes and tests counted; {speeds}")))?;
    }
    Ok(())
}

/// The scene's heatmaps (seed 1) and its two ray plots.
fn heatmaps_and_plots(w: &mut String, d: &ReportData, t: &Traced) -> Result<()> {
    let scene = t.scene;
    if let Some(h) = d.heat.iter().find(|h| h.scene == scene) {
        let names: Vec<String> =
            h.images.iter().map(|i| format!("{}% (largest pixel {})", i.percent, i.heat_max)).collect();
        writeln!(
            w,
            "Heatmaps, seed 1: nodes visited + triangles tested per pixel by its primary and shadow ray, \
             {0}x{0}, turbo colour map on one scale from 0 to {1} for both (legend under each image): {2}.\n",
            h.size,
            h.scale,
            names.join(" and ")
        )?;
        let cells: Vec<String> =
            h.images.iter().map(|i| format!("![{}% tree heatmap]({})", i.percent, i.file)).collect();
        writeln!(w, "{}\n", cells.join(" "))?;
    }
    let base = format!("plots/{}_triangles", super::super::context::slug(scene));
    for (suffix, what) in
        [("measured_vs_sah", "measured cost vs SAH cost"), ("trace_vs_build", "trace time vs build time")]
    {
        let p = format!("{base}_{suffix}.svg");
        if d.plots.contains(&p) {
            writeln!(w, "![{}: {what}]({p})\n", scene_title(scene))?;
        }
    }
    Ok(())
}
