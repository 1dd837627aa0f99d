//! report.md: the verdict, the thesis's tables regenerated beside its own figures, the measured-rays
//! section and the modes side by side.

use std::fmt::Write as _;

use anyhow::Result;

use super::Plan;
use super::table::*;
use super::trace::{Heatmaps, RAY_TYPES};
use super::{analysis::*, context::*, summary::*};
use kdsample::kdtree::BuildParams;
use kdsample::scene::PrimKind;

/// `12.3 s`, or `40.0 s in all (12.3 s in this invocation, resumed)` after a resume.
pub(super) fn wall_time_text(ctx: &serde_json::Value) -> String {
    let now = ctx["wall_seconds"].as_f64().unwrap_or(0.0);
    let total = ctx["wall_seconds_total"].as_f64().unwrap_or(now);
    if total > now + 0.05 {
        format!("{total:.1} s in all ({now:.1} s in this invocation, resumed)")
    } else {
        format!("{now:.1} s")
    }
}

pub(super) fn f(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// What report.md shows besides the summary: correlations, heatmaps and plot files.
pub(super) struct Extras<'a> {
    pub(super) corr: &'a [Correlation],
    pub(super) fits: &'a [ModelFit],
    pub(super) heat: &'a [Heatmaps],
    pub(super) plots: &'a [String],
    /// Full builds by `--full-builders` (mode `full`).
    pub(super) alts: &'a [SummaryRow],
}

/// report.md: context, the thesis's Figures 2-8 regenerated, ratios beside the thesis's, measured rays,
/// recommendations, plots.
pub(super) fn markdown(
    plan: &Plan,
    ctx: &serde_json::Value,
    summary: &[SummaryRow],
    recs: &[Recommendation],
    ex: &Extras,
    plot_error: Option<&str>,
) -> Result<String> {
    let plots = ex.plots;
    let th = thesis()?;
    let mut md = String::new();
    let w = &mut md;
    writeln!(w, "# Sampled construction of SAH k-d trees: the thesis's experiment\n")?;
    writeln!(
        w,
        "kdsample {} on {} ({} threads), {}; wall time {}; load average {} at the end.\n",
        ctx["version"].as_str().unwrap_or(""),
        ctx["cpu_model"].as_str().unwrap_or(""),
        ctx["threads"],
        ctx["date"].as_str().unwrap_or(""),
        wall_time_text(ctx),
        f(ctx["load_average"].as_f64(), 2)
    )?;
    writeln!(w, "## Verdict\n")?;
    writeln!(w, "For a budget of {:.0} rays per tree (`--ray-budget`):\n", plan.ray_budget)?;
    for line in verdict_lines(recs) {
        writeln!(w, "- {line}")?;
    }
    writeln!(w, "\n{}\n", thesis_agreement(summary))?;
    writeln!(
        w,
        "Method: for each scene, kind, percent p and seed: shuffle the primitives with a seeded PCG generator \
         (points: the distinct vertices; corners: three per triangle, duplicates kept), take the first ceil(p% x N), build the SAH tree on them, empty its leaves, \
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
    let all = summary;
    let all_modes = modes(all);
    let thesis_mode = plan.thesis_mode().name();
    if all_modes.iter().any(|m| m != "refill") {
        writeln!(
            w,
            "Modes: **refill** is the method above, the thesis's; **refine** then builds, exactly and with the same \
             builder, on every refilled leaf that the preset's stopping rules, applied to its full primitive count \
             and the full set's depth budget, would still split (the tree on the sample is sized by the top rule \
             `{}`), so the leaves are the full build's kind again. At 100% both modes are the full build. The \
             thesis's tables below show the **{thesis_mode}** mode; section *Refill and refine side by side* \
             compares the modes, and the recommendation chooses mode and percent together. Ratios (*x*) are to \
             the full build, the {thesis_mode} mode's 100% line.\n",
            kdsample::sample::TopRule::DEFAULT.name()
        )?;
    }
    let thesis_lines: Vec<SummaryRow> = all.iter().filter(|s| s.mode == thesis_mode).cloned().collect();
    thesis_comparison(w, &thesis_lines, thesis_mode, all_modes.iter().any(|m| m == "refine"))?;
    let summary = &thesis_lines[..];
    let groups = groups(summary);
    let mut appendix = String::new();
    for kind in [PrimKind::Points, PrimKind::Corners, PrimKind::Triangles] {
        let kname = kind.to_string();
        let scenes: Vec<&str> = groups.iter().filter(|(_, k)| *k == kname).map(|(s, _)| s.as_str()).collect();
        if scenes.is_empty() {
            continue;
        }
        let get = |scene: &str, p: f64| summary.iter().find(|s| s.scene == scene && s.kind == kname && s.percent == p);
        let lines: Vec<&SummaryRow> = summary.iter().filter(|s| s.kind == kname).collect();
        let percents: Vec<f64> = {
            let mut v: Vec<f64> = Vec::new();
            for s in &lines {
                if !v.contains(&s.percent) {
                    v.push(s.percent);
                }
            }
            v
        };
        writeln!(w, "## {kname}\n")?;
        // Figure 2 (scenes in groups, so that no table is wider than the body allows)
        writeln!(w, "### Tree levels and primitive numbers (thesis Figure 2)\n")?;
        for chunk in scenes.chunks(MAX_BODY_COLUMNS - 1) {
            let mut t = Table::new(std::iter::once("").chain(chunk.iter().copied()));
            let row = |name: &str, val: &dyn Fn(&SummaryRow) -> String| -> Vec<String> {
                std::iter::once(name.to_string())
                    .chain(chunk.iter().map(|s| get(s, 100.0).or_else(|| get(s, percents[0])).map_or("-".into(), val)))
                    .collect()
            };
            t.row(row("max tree levels allowed", &|s| s.max_depth_limit.to_string()));
            t.row(row("levels reached (full build)", &|s| f(s.med("max_depth"), 0)));
            t.row(row("primitives", &|s| s.primitives.to_string()));
            t.write(w, &no_times_caption("tree structure of the full build"))?;
        }
        // Figures 3 and 4
        let untraced = untraced_rays(&kname);
        let build_rays = format!(
            "none for these times ({})",
            if kind == PrimKind::Triangles {
                "rays are timed apart, in section \"Real rays\""
            } else {
                "points are never traced"
            }
        );
        let mut tables = vec![
            (
                "SAH cost per percent (thesis Figure 3)".to_string(),
                "sah_cost",
                3,
                1.0,
                no_times_caption("SAH cost counted on the refilled tree, the preset's trav and isect"),
            ),
            (
                "Build time per percent, builder only, seconds (thesis Figure 4)".to_string(),
                "build_seconds",
                3,
                1.0,
                caption(&build_rays, "build only (the builder on the sample; no sample, refill or cost)"),
            ),
            (
                "Refill time per percent, seconds".to_string(),
                "refill_seconds",
                3,
                1.0,
                caption(&build_rays, "refill only (emptying the leaves and refilling them with all primitives)"),
            ),
            (
                "Total time per percent: sample + build + refill + cost, seconds".to_string(),
                "total_seconds",
                3,
                1.0,
                caption(&build_rays, &total_stages(&lines)),
            ),
        ];
        if kind == PrimKind::Triangles {
            // ray_seconds: the primary and shadow rays' time (bounce rays are left out of this column).
            let rays = rays_text(&lines, &["primary", "shadow"], plan.ray_view).unwrap_or_else(|| untraced.clone());
            tables.push((
                format!(
                    "Measured time per ray, ns (standard view at {0}x{0}, primary + one shadow ray per hit, all \
                     threads, faster of two runs)",
                    plan.ray_view
                ),
                "ray_seconds",
                0,
                1e9,
                caption(
                    &format!("{rays}; bounce rays are not in this column (section \"Real rays\" adds them)"),
                    &format!("trace only, all threads, faster of {} runs; no build stage", super::trace::TIMING_RUNS),
                ),
            ));
        }
        for (title, m, digits, scale, cap) in tables {
            writeln!(w, "### {title}\n")?;
            for chunk in scenes.chunks(MAX_BODY_COLUMNS - 1) {
                let mut t = Table::new(std::iter::once("percent").chain(chunk.iter().copied()));
                for &p in &percents {
                    let cells = chunk.iter().map(|s| f(get(s, p).and_then(|r| r.med(m)).map(|v| v * scale), digits));
                    t.row(std::iter::once(p.to_string()).chain(cells).collect());
                }
                t.write(w, &cap)?;
            }
        }
        // Figures 5-8
        for s in &scenes {
            writeln!(w, "### Nodes and levels per percent: {s} (thesis Figures 5-8)\n")?;
            let mut t = Table::new([
                "percent",
                "sample",
                "nodes",
                "inner nodes",
                "leaves",
                "leaves with 1 primitive",
                "empty leaves",
                "levels",
                "primitive refs",
            ]);
            for &p in &percents {
                let Some(r) = get(s, p) else { continue };
                t.row(vec![
                    p.to_string(),
                    r.sample_size.to_string(),
                    f(r.med("nodes"), 0),
                    f(r.med("inner_nodes"), 0),
                    f(r.med("leaves"), 0),
                    f(r.med("leaves_one_prim"), 0),
                    f(r.med("empty_leaves"), 0),
                    f(r.med("max_depth"), 0),
                    f(r.med("prim_refs"), 0),
                ]);
            }
            t.write(w, &no_times_caption("node counts and levels of the refilled tree"))?;
        }
        // Ratios beside the thesis's: SAH and time in two narrow tables, the full width in the appendix.
        let title = "Ratios to 100%: SAH cost x, build time x (ours: total time), beside the thesis's";
        writeln!(w, "### {title}\n")?;
        writeln!(
            w,
            "Ours are {kname}; the thesis's columns are **the thesis's own figures** (points, its machine; from \
             `data/thesis.json`).\n"
        )?;
        let ti100 = th.percents.iter().position(|&q| q == 100.0);
        let thesis_ratio = |m: &std::collections::BTreeMap<String, Vec<f64>>, name: &str, p: f64| {
            let v = m.get(name)?;
            Some(v[th.percents.iter().position(|&q| q == p)?] / v[ti100?])
        };
        let mut head: Vec<String> = vec!["percent".into()];
        for s in &scenes {
            head.extend([format!("{s} SAH x"), format!("{s} time x")]);
        }
        for t in &th.scenes {
            head.extend([format!("thesis {} SAH x", t.name), format!("thesis {} time x", t.name)]);
        }
        let mut wide = Table::new(head);
        for &p in &percents {
            let mut cells = vec![p.to_string()];
            for s in &scenes {
                let r = get(s, p);
                cells.extend([f(r.and_then(|r| r.sah_ratio), 3), f(r.and_then(|r| r.total_ratio), 3)]);
            }
            for t in &th.scenes {
                cells.extend([
                    f(thesis_ratio(&th.sah_cost, &t.name, p), 3),
                    f(thesis_ratio(&th.build_seconds, &t.name, p), 3),
                ]);
            }
            wide.row(cells);
        }
        let thesis_cols = th.scenes.len();
        let per_table = (MAX_BODY_COLUMNS - 1).saturating_sub(thesis_cols).max(1);
        for (what, suffix, times) in [
            ("SAH cost", "SAH x", no_times_caption("SAH cost ratios, ours and the thesis's")),
            (
                "Time",
                "time x",
                caption(
                    &build_rays,
                    &format!("ours: total, {}; the thesis's: its build time on its machine", total_stages(&lines)),
                ),
            ),
        ] {
            writeln!(w, "{what} as a ratio to 100%, ours beside the thesis's scenes:\n")?;
            for chunk in scenes.chunks(per_table) {
                let mut names: Vec<String> = vec!["percent".into()];
                names.extend(chunk.iter().map(|s| format!("{s} {suffix}")));
                names.extend(th.scenes.iter().map(|t| format!("thesis {} {suffix}", t.name)));
                let mut t = wide.select(&names.iter().map(String::as_str).collect::<Vec<_>>());
                // The body's headers name the scene alone (the paragraph says which ratio).
                t.head =
                    t.head.iter().map(|h| h.strip_suffix(&format!(" {suffix}")).unwrap_or(h).to_string()).collect();
                t.write(w, &times)?;
            }
        }
        if wide.head.len() > MAX_BODY_COLUMNS {
            writeln!(w, "Both ratios in one table: appendix, *{kname}: ratios to 100%*.\n")?;
            writeln!(appendix, "### {kname}: ratios to 100%, SAH cost x and time x in one table\n")?;
            wide.write(
                &mut appendix,
                &caption(&build_rays, &format!("time x: ours {}; the thesis's its build time", total_stages(&lines))),
            )?;
        }
    }
    super::thesis_table::section(w, &mut appendix, &th, all, thesis_mode)?;
    measured_section(w, &mut appendix, plan, all, ex)?;
    if all_modes.len() > 1 {
        side_by_side(w, all, &all_modes, ex.fits, plan.ray_view)?;
    }
    // Recommendations
    writeln!(w, "## Recommendations\n")?;
    writeln!(
        w,
        "With T(p) the median total time (sample + build + refill + refine + cost) and C(p) the median SAH cost \
         at p%, both chosen over every mode and percent of the run:\n\n\
         - **(a) knee** (the thesis's criterion made explicit): among p < 100, the mode and p maximising \
         `(1 - T(p)/T(100)) / (C(p)/C(100) - 1)`, the build-time saving per unit of relative SAH-cost increase; \
         a p whose cost did not rise at all while time fell scores infinity (ties: larger saving).\n\
         - **(b) ray budget**: the mode and p minimising `T(p) + R x t_ray(p)` for R = {} rays. For triangles t_ray is \
         measured: the mean seconds per ray (all threads) over the standard view's primary rays at {}x{} pixels, \
         one shadow ray and one diffuse bounce ray per hit, traced through that very tree (section *Real rays*). \
         For points (no surface, no rays) t_ray = C(p) x the scene's measured seconds per SAH unit on its 100% \
         triangle tree (\"scaled\"), or C(p) x 1 ns without one (\"nominal\", e.g. with `--no-trace`).\n",
        plan.ray_budget, plan.ray_view, plan.ray_view
    )?;
    let rec_lines: Vec<&SummaryRow> = all.iter().collect();
    let rec_rays = match rays_text(&rec_lines, &["primary", "shadow", "bounce"], plan.ray_view) {
        Some(r) => format!(
            "R = {} rays priced at t_ray, the mean over {r} where measured, else estimated from the SAH",
            ray_count(plan.ray_budget)
        ),
        None => format!("R = {} rays priced from the SAH (no ray was traced)", ray_count(plan.ray_budget)),
    };
    writeln!(
        w,
        "{}\n",
        caption(
            &rec_rays,
            &format!("T = {}; T + R x t_ray adds the rays' trace time (all threads)", total_stages(&rec_lines))
        )
    )?;
    writeln!(
        w,
        "| scene | kind | (a) knee mode | (a) knee percent | knee score | (b) budget mode, percent (builder) | \
         T + R x t_ray (s) | fastest full build's T + R x t_ray (s, builder) | t_ray from |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
    let named = |v: String, b: &Option<String>| b.as_ref().map_or(v.clone(), |b| format!("{v} ({b})"));
    for r in recs {
        let choice = match (&r.budget_mode, r.budget_percent) {
            (Some(m), Some(p)) => named(format!("{m} {p}%"), &r.budget_builder),
            _ => "-".into(),
        };
        writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scene,
            r.kind,
            r.knee_mode.as_deref().unwrap_or("-"),
            r.knee_percent.map_or("-".into(), |p| p.to_string()),
            f(r.knee_score, 2),
            choice,
            f(r.budget_seconds, 3),
            named(f(r.full_budget_seconds, 3), &r.full_builder),
            r.ray_cost_source
        )?;
    }
    if !ex.alts.is_empty() {
        writeln!(
            w,
            "\nFull builds by builder (`--full-builders`; the preset's own builder is the 100% line of the tables \
             above; medians over the seeds; an exact and a pruned build give the same tree):\n"
        )?;
        writeln!(
            w,
            "| scene | kind | builder | build + cost T (s) | T x full | SAH x full | t_ray (ns) | t_ray x full |"
        )?;
        writeln!(w, "|---|---|---|---|---|---|---|---|")?;
        for s in summary.iter().filter(|s| s.percent == 100.0 && s.mode == plan.thesis_mode().name()).chain(ex.alts) {
            writeln!(
                w,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                s.scene,
                s.kind,
                s.builder,
                f(s.med("total_seconds"), 3),
                f(s.total_ratio, 2),
                f(s.sah_ratio, 3),
                f(s.med("seconds_per_ray").map(|t| t * 1e9), 1),
                f(s.seconds_per_ray_ratio, 2)
            )?;
        }
    }
    writeln!(
        w,
        "\n(b) in words, with the ray counts over which the chosen mode and percent stay the best of all pairs \
         (the lower envelope of the lines `T + R x t_ray`):\n"
    )?;
    for r in recs {
        writeln!(w, "- {}", r.sentence)?;
    }
    writeln!(w, "\nThe thesis concluded that 50% is the best trade-off for its scenes.\n")?;
    // Plots
    writeln!(w, "## Plots (thesis Figures 9-12 and more)\n")?;
    if let Some(e) = plot_error {
        writeln!(w, "Plots could not be drawn: {e}\n")?;
    }
    for p in plots.iter().filter(|p| p.ends_with(".svg") && !is_ray_plot(p)) {
        writeln!(w, "![{p}]({p})\n")?;
    }
    writeln!(w, "PNG versions of every plot are beside the SVGs in `plots/`.\n")?;
    if !appendix.is_empty() {
        writeln!(w, "{APPENDIX_HEADING}\n")?;
        writeln!(w, "The tables the body shows in narrow parts, each whole, wider than {MAX_BODY_COLUMNS} columns.\n")?;
        w.push_str(&appendix);
    }
    writeln!(w, "---\nThesis data: {}. {}", th.source, th.note)?;
    Ok(md)
}

/// The heading of the appendix of full-width tables, at the end of report.md.
pub const APPENDIX_HEADING: &str = "## Appendix: full-width tables";

/// Whether a plot file belongs to the measured-rays section (drawn there, not in the general list).
pub(super) fn is_ray_plot(p: &str) -> bool {
    p.contains("_measured_vs_sah") || p.contains("_trace_vs_build")
}

/// The section on real rays: per scene, SAH beside measured cost, speed, build time and break-even rays;
/// correlations; heatmaps; the two ray plots.
pub(super) fn measured_section(
    w: &mut String,
    appendix: &mut String,
    plan: &Plan,
    summary: &[SummaryRow],
    ex: &Extras,
) -> Result<()> {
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
    let params = BuildParams::preset(plan.triangles_preset);
    let all_modes = modes(summary);
    let multi = all_modes.len() > 1;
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
        v = plan.ray_view,
        runs = super::trace::TIMING_RUNS,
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
    for scene in &scenes {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == *scene && s.kind == "triangles").collect();
        writeln!(w, "### {scene}\n")?;
        if let Some(s) = g.iter().find(|s| s.med("primary_rays").is_some()) {
            let n = |t: &str| s.med(&format!("{t}_rays")).unwrap_or(0.0);
            let hf = |t: &str| 100.0 * s.med(&format!("{t}_hit_fraction")).unwrap_or(0.0);
            let per_tree: f64 = RAY_TYPES.iter().map(|t| n(t.name())).sum();
            let trees: usize = g.iter().filter(|s| s.med("primary_rays").is_some()).map(|s| s.seeds).sum();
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
                2 * super::trace::TIMING_RUNS
            )?;
        }
        // One wide table of every number per line (mode, percent), kept whole in the appendix; the body
        // shows it in narrow parts. With several modes a first column names each line's mode.
        let mut head: Vec<&str> = if multi { vec!["mode"] } else { Vec::new() };
        head.extend([
            "percent",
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
        ]);
        let mut wide = Table::new(head);
        for s in &g {
            let rays: Option<f64> = RAY_TYPES.iter().map(|t| s.med(&format!("{}_rays", t.name()))).sum::<Option<f64>>();
            let mr = |secs: Option<f64>| Some(rays? / secs? * 1e-6);
            let mut cells: Vec<String> = if multi { vec![s.mode.clone()] } else { Vec::new() };
            cells.extend([
                s.percent.to_string(),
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
        let all_rays = rays_text(&g, &["primary", "shadow", "bounce"], plan.ray_view)
            .unwrap_or_else(|| untraced_rays("triangles"));
        let counted = format!(
            "none (counted: measured cost = trav {} x nodes + isect {} x tests per ray; primary, shadow, bounce: \
             per type)",
            params.trav_cost, params.isect_cost
        );
        let timed = format!(
            "T(p) = {}; trace s, Mrays/s and ns/ray: tracing all the tree's rays once (1 thread or all threads, \
             faster of {} runs); break-even rays: both",
            total_stages(&g),
            super::trace::TIMING_RUNS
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
        .write(w, &caption(&all_rays, &counted))?;
        for c in ex.corr.iter().filter(|c| c.scene == *scene && c.kind == "triangles") {
            writeln!(
                w,
                "Pearson correlation with the SAH cost over the {} percents{} (medians): measured cost **r = {}** \
                 (primary {}, shadow {}, bounce {}); measured seconds per ray r = {}. Measured cost with measured \
                 seconds per ray: r = {}.\n",
                c.percents,
                if multi { format!(" of the {} mode", c.mode) } else { String::new() },
                f(c.sah_vs_measured, 3),
                f(c.sah_vs_primary, 3),
                f(c.sah_vs_shadow, 3),
                f(c.sah_vs_bounce, 3),
                f(c.sah_vs_seconds_per_ray, 3),
                f(c.measured_vs_seconds_per_ray, 3)
            )?;
        }
        // The SAH under the cost model whose SAH follows measured time best over this scene's trees.
        let fit = ex.fits.iter().find(|m| m.scene == *scene && m.kind == "triangles");
        let best = fit.and_then(|m| Some((m.best_model.clone()?, m.best_r?)));
        let best_ratio = |s: &SummaryRow, model: &str| {
            let col = model_metric(model);
            Some(s.med(&col)? / full_line(summary, &s.scene, &s.kind)?.med(&col)?)
        };
        if let (Some(fit), Some((model, r))) = (fit, &best) {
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
            let mut head: Vec<String> = if multi { vec!["mode".into()] } else { Vec::new() };
            head.extend(
                [
                    "percent",
                    &best_head,
                    "best-model SAH x",
                    "SAH x (preset's costs)",
                    "measured x",
                    "ns/ray",
                    "ns/ray x",
                ]
                .map(String::from),
            );
            let mut t = Table::new(head);
            for s in &g {
                let mut cells: Vec<String> = if multi { vec![s.mode.clone()] } else { Vec::new() };
                cells.extend([
                    s.percent.to_string(),
                    f(s.med(&model_metric(model)), 1),
                    f(best_ratio(s, model), 2),
                    f(s.sah_ratio, 2),
                    f(s.measured_ratio, 2),
                    f(s.med("seconds_per_ray").map(|v| v * 1e9), 0),
                    f(s.seconds_per_ray_ratio, 2),
                ]);
                t.row(cells);
            }
            t.write(
                w,
                &caption(
                    &all_rays,
                    &format!(
                        "ns/ray: tracing all the tree's rays, all threads, faster of {} runs, no build stage; SAH \
                         and measured cost counted, not timed",
                        super::trace::TIMING_RUNS
                    ),
                ),
            )?;
        } else {
            writeln!(
                w,
                "No cost model's SAH could be set against measured time here (fewer than 3 traced trees with the \
                 models' SAH, or no spread).\n"
            )?;
        }
        // Where counted cost and measured time part ways (e.g. x158 against x1.7 at 1%), say why.
        let smallest = g.iter().filter(|s| s.percent < 100.0).min_by(|a, b| a.percent.total_cmp(&b.percent));
        if let Some(s) = smallest
            && let (Some(mx), Some(tx)) = (s.measured_ratio, s.seconds_per_ray_ratio)
            && mx > 1.5 * tx.max(1e-9)
        {
            let under_best = best.as_ref().and_then(|(model, r)| {
                Some(format!(
                    " Under the best-predicting model ({}, r = {r:.3}) the SAH there is x{:.2} of the full build's.",
                    model_label(model),
                    best_ratio(s, model)?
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
                plan_isect(&s.preset),
                kdsample::kdtree::stats::CALIBRATED_NS_PER_NODE,
                kdsample::kdtree::stats::CALIBRATED_NS_PER_TEST,
                under_best.unwrap_or_default(),
            )?;
        }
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
        .write(w, &caption(&all_rays, &timed))?;
        writeln!(appendix, "### {scene}: real rays, every column in one table\n")?;
        wide.write(appendix, &caption(&all_rays, &format!("SAH and measured cost counted, not timed; {timed}")))?;
        // Per ray type
        let mut head: Vec<&str> = if multi { vec!["mode"] } else { Vec::new() };
        head.extend([
            "percent",
            "primary nodes",
            "primary tests",
            "shadow nodes",
            "shadow tests",
            "bounce nodes",
            "bounce tests",
            "primary Mrays/s",
            "shadow Mrays/s",
            "bounce Mrays/s",
        ]);
        let mut per_type = Table::new(head);
        for s in &g {
            let m = |t: &str, x: &str| s.med(&format!("{t}_{x}"));
            let speed = |t: &str| format!("{} / {}", f(m(t, "mrays_1t"), 2), f(m(t, "mrays"), 2));
            let mut cells: Vec<String> = if multi { vec![s.mode.clone()] } else { Vec::new() };
            cells.extend([
                s.percent.to_string(),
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
            "Mrays/s: tracing each type's rays alone, 1 thread / all threads, faster of {} runs; no build stage",
            super::trace::TIMING_RUNS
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
            .write(w, &caption(&all_rays, "none (counted nodes visited and triangles tested per ray of each type)"))?;
        per_type
            .select(&["mode", "percent", "primary Mrays/s", "shadow Mrays/s", "bounce Mrays/s"])
            .write(w, &caption(&all_rays, &speeds))?;
        if per_type.head.len() > MAX_BODY_COLUMNS {
            writeln!(appendix, "### {scene}: per ray type, every column in one table\n")?;
            per_type.write(appendix, &caption(&all_rays, &format!("nodes and tests counted; {speeds}")))?;
        }
        if let Some(h) = ex.heat.iter().find(|h| h.scene == *scene) {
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
        let base = format!("plots/{}_triangles", slug(scene));
        for (suffix, what) in
            [("measured_vs_sah", "measured cost vs SAH cost"), ("trace_vs_build", "trace time vs build time")]
        {
            let p = format!("{base}_{suffix}.svg");
            if ex.plots.contains(&p) {
                writeln!(w, "![{scene}: {what}]({p})\n")?;
            }
        }
    }
    Ok(())
}

/// The modes side by side per scene, kind and percent: each cell holds one value per mode, in `modes`
/// order, against the same full build, so a reader compares refill and refine at a glance.
pub(super) fn side_by_side(
    w: &mut String,
    summary: &[SummaryRow],
    modes: &[String],
    fits: &[ModelFit],
    plan_view: u32,
) -> Result<()> {
    let order = modes.join(" / ");
    writeln!(w, "## Refill and refine side by side\n")?;
    writeln!(
        w,
        "Every cell holds one value per mode: **{order}**. *total s* is T(p), the whole pipeline's wall time \
         (sample + build + refill + refine + cost), *time x* its ratio to the full build's, *SAH x* the SAH \
         cost's; *ns/ray* the measured mean time per primary, shadow and bounce ray (all threads), *rays x* the \
         mean over all three types as a ratio to the full build's; *break-even rays*: below this many rays that \
         mode and percent beats the full build in build + trace time (*always*: faster build and rays no slower; \
         *never*: build no faster). At 100% both modes build the full build's tree.\n"
    )?;
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let rays = g.iter().any(|s| s.med("seconds_per_ray").is_some());
        let mut percents: Vec<f64> = Vec::new();
        for s in &g {
            if !percents.contains(&s.percent) {
                percents.push(s.percent);
            }
        }
        writeln!(w, "### {scene} ({kind})\n")?;
        let rays_caption = if rays {
            rays_text(&g, &["primary", "shadow", "bounce"], plan_view).unwrap_or_else(|| untraced_rays(&kind))
        } else {
            untraced_rays(&kind)
        };
        let times = if rays {
            format!(
                "total s = {}; ns/ray: tracing each type's rays, all threads; break-even rays: both",
                total_stages(&g)
            )
        } else {
            format!("total s = {}", total_stages(&g))
        };
        writeln!(w, "{}\n", caption(&rays_caption, &times))?;
        let mut head = vec!["percent", "total s", "time x", "SAH x", "refined leaves"];
        if rays {
            head.extend(["primary ns/ray", "shadow ns/ray", "bounce ns/ray", "rays x", "break-even rays"]);
        }
        writeln!(w, "| {} |", head.join(" | "))?;
        writeln!(w, "|{}", "---|".repeat(head.len()))?;
        for &p in &percents {
            let cell = |val: &dyn Fn(&SummaryRow) -> String| -> String {
                modes
                    .iter()
                    .map(|m| g.iter().find(|s| s.mode == *m && s.percent == p).map_or("-".into(), |s| val(s)))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            let mut cells = vec![
                p.to_string(),
                cell(&|s| f(s.med("total_seconds"), 3)),
                cell(&|s| f(s.total_ratio, 2)),
                cell(&|s| f(s.sah_ratio, 3)),
                cell(&|s| f(s.med("refined_leaves"), 0)),
            ];
            if rays {
                cells.extend([
                    cell(&|s| f(s.ns_per_ray("primary"), 0)),
                    cell(&|s| f(s.ns_per_ray("shadow"), 0)),
                    cell(&|s| f(s.ns_per_ray("bounce"), 0)),
                    cell(&|s| f(s.seconds_per_ray_ratio, 2)),
                    cell(&|s| s.break_even.map_or("-".into(), BreakEven::text)),
                ]);
            }
            writeln!(w, "| {} |", cells.join(" | "))?;
        }
        writeln!(w)?;
        // The SAH under the cost model that best predicts this scene's measured time, per percent.
        if rays
            && let Some(fit) = fits.iter().find(|m| m.scene == scene && m.kind == kind)
            && let (Some(model), Some(r)) = (&fit.best_model, fit.best_r)
        {
            let col = model_metric(model);
            let full = full_line(summary, &scene, &kind).and_then(|s| s.med(&col));
            let cells: Vec<String> = percents
                .iter()
                .map(|&p| {
                    let per_mode: Vec<String> = modes
                        .iter()
                        .map(|m| {
                            let s = g.iter().find(|s| s.mode == *m && s.percent == p);
                            f(s.and_then(|s| Some(s.med(&col)? / full?)), 2)
                        })
                        .collect();
                    format!("{p}%: {}", per_mode.join(" / "))
                })
                .collect();
            writeln!(
                w,
                "SAH (best-predicting model: {model}, r = {r:.3}; {}) as a ratio to the full build's, {order}: {}.\n",
                model_label(model),
                cells.join("; ")
            )?;
        }
    }
    Ok(())
}

/// The thesis's numbers against ours at 1%, one line per scene and kind: (min, max) of the thesis's SAH
/// ratio and levels over its scenes.
/// A (min, max) range.
type Range = (f64, f64);

fn thesis_ranges(t: &Thesis) -> Option<(Range, Range, Range)> {
    let at = |p: f64| t.percents.iter().position(|&q| q == p);
    let (i100, i1) = (at(100.0)?, at(1.0)?);
    let range = |v: Vec<f64>| v.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let sah = range(t.sah_cost.values().filter_map(|v| Some(v.get(i1)? / v.get(i100)?)).collect());
    let levels = range(t.levels.values().flat_map(|v| v.iter().copied()).collect());
    let sample = range(t.scenes.iter().map(|s| (s.primitives as f64 * 0.01).ceil()).collect());
    Some((sah, levels, sample))
}

/// How many times more primitives a thesis leaf held at 1% than at 100%, over its scenes (leaves =
/// (nodes + 1) / 2 of its binary trees; points lie in one leaf each), as (min, max).
fn thesis_leaf_growth(t: &Thesis) -> Option<(f64, f64)> {
    let (i100, i1) = (t.percents.iter().position(|&q| q == 100.0)?, t.percents.iter().position(|&q| q == 1.0)?);
    let g: Vec<f64> = t.nodes.values().filter_map(|v| Some((v.get(i100)? + 1.0) / (v.get(i1)? + 1.0))).collect();
    (!g.is_empty()).then(|| g.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x))))
}

/// "Thesis comparison": why our figures differ from the thesis's, each reason with the number from this
/// run beside the thesis's (primitives, cost constants, depth, sample size at 1%).
fn thesis_comparison(w: &mut String, lines: &[SummaryRow], mode: &str, refine: bool) -> Result<()> {
    let Ok(t) = thesis() else { return Ok(()) };
    let Some(((s_lo, s_hi), (l_lo, l_hi), (n_lo, n_hi))) = thesis_ranges(&t) else { return Ok(()) };
    let tg = thesis_leaf_growth(&t);
    writeln!(w, "## Thesis comparison\n")?;
    writeln!(
        w,
        "The thesis's SAH cost at 1% was x{s_lo:.2}-x{s_hi:.2} of its full build's, its trees {l_lo:.0}-{l_hi:.0} \
         levels deep, its 1% samples {}-{} primitives (its Figures 2-8). Ours differ for these reasons, each \
         measured in this run ({mode} mode, medians over seeds):\n",
        ray_count(n_lo),
        ray_count(n_hi)
    )?;
    writeln!(
        w,
        "Per scene and kind at its smallest percent p (1% in a default run): SAH x to the full build, levels, \
         sample size and primitives per non-empty leaf after the refill.\n"
    )?;
    writeln!(w, "{}\n", no_times_caption("SAH ratios, levels, sample sizes and leaf fill, all counted"))?;
    writeln!(
        w,
        "| scene | kind | preset | p | SAH x at p | levels at 100% / p | depth limit | sample at p | leaf holds after refill |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
    let mut growth: Vec<f64> = Vec::new();
    for (scene, kind) in groups(lines) {
        let g: Vec<&SummaryRow> = lines.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let smallest = g.iter().min_by(|a, b| a.percent.total_cmp(&b.percent));
        let (Some(full), Some(one)) = (g.iter().find(|s| s.percent == 100.0), smallest.filter(|s| s.percent < 100.0))
        else {
            continue;
        };
        // Primitives per non-empty leaf: references over leaves that hold something.
        let per_leaf =
            |s: &SummaryRow| Some(s.med("prim_refs")? / (s.med("leaves")? - s.med("empty_leaves")?).max(1.0));
        growth.extend(per_leaf(one).zip(per_leaf(full)).map(|(a, b)| a / b.max(1e-9)));
        writeln!(
            w,
            "| {scene} | {kind} | {} | {}% | x{} | {} / {} | {} | {} | {} (full build: {}) |",
            one.preset,
            one.percent,
            f(one.sah_ratio, 1),
            f(full.med("max_depth"), 0),
            f(one.med("max_depth"), 0),
            one.max_depth_limit,
            ray_count(one.sample_size as f64),
            f(per_leaf(one), 1),
            f(per_leaf(full), 1),
        )?;
    }
    writeln!(
        w,
        "\n- **Primitives.** The thesis built on points: three per triangle, duplicates kept (its BMW's \
         2,378,178 primitives are 3 x 792,746 triangles; `--kind corners` reproduces it). A point lies in \
         exactly one leaf; a triangle is referenced by every leaf its clipped box overlaps, so a triangle tree \
         holds more references per leaf and its refilled leaves grow faster as p falls.\n\
         - **Cost constants.** The thesis states none; least-squares fits to its BMW give its own builder \
         trav 3-4.1 and isect 0.04-0.1 (the `thesis` and `thesis-fit` presets; docs/THESIS.md). Triangles here use pbrt-v3's isect 80, under which the SAH of a \
         leaf grows 80 times faster with its count than a node's traversal: absolute SAH values differ by that \
         factor, and a refilled leaf that holds 1/p times too many primitives costs 1/p times more.\n\
         - **Depth.** The thesis's text says depth 50 and leaves of 1..32 points, but its trees were {l_lo:.0}-{l_hi:.0} \
         levels, and its BMW's node counts fit a depth limit of 19 with leaves of one point (`thesis-fit`, \
         docs/THESIS.md); pbrt's rule splits down to one primitive per leaf within 8 + 1.3 log2 N levels. A deep tree \
         built on a sample has leaves sized for the sample (the table's last column), which the refill then \
         fills with about 100/p times as many primitives; the thesis's trees, bounded by depth, had large leaves \
         at high percents already, so refilling them changed their cost by less: by its node counts a thesis leaf held x{}-x{} as many \
         primitives at 1% as at 100%; ours hold x{}-x{} at p (the table's last column).\n\
         - **Sample size at 1%.** The thesis's scenes had 0.43M-5.5M primitives, so its 1% samples were \
         {}-{}; the built-in scenes of a quick run are far smaller (the table's 1% sample column), and a tree \
         decided on a few hundred primitives places its splits less well (plots `*_sah_ratio_vs_percent` \
         draw the thesis's curves beside ours).\n",
        tg.map_or("-".into(), |g| format!("{:.1}", g.0)),
        tg.map_or("-".into(), |g| format!("{:.1}", g.1)),
        f(growth.iter().copied().reduce(f64::min), 1),
        f(growth.iter().copied().reduce(f64::max), 1),
        ray_count(n_lo),
        ray_count(n_hi)
    )?;
    if refine {
        writeln!(
            w,
            "Refine mode removes the gap: it builds on every refilled leaf that the full set's rules would \
             still split, so its SAH stays near the full build's at every percent (section *Refill and refine \
             side by side*).\n"
        )?;
    }
    Ok(())
}

/// The intersection cost of a preset named in a summary line ("-" for an unknown name).
fn plan_isect(preset: &str) -> String {
    kdsample::kdtree::Preset::from_name(preset)
        .map_or("-".into(), |p| super::plot::short_number(kdsample::kdtree::BuildParams::preset(p).isect_cost as f64))
}

/// A cost model's name with its costs, e.g. `calibrated (trav 10.66 : isect 2.33)`.
pub(super) fn model_label(name: &str) -> String {
    kdsample::kdtree::stats::COST_MODELS.iter().find(|m| m.name == name).map_or(name.to_string(), |m| {
        format!(
            "{} (trav {} : isect {})",
            m.name,
            super::plot::short_number(m.trav),
            super::plot::short_number(m.isect)
        )
    })
}
