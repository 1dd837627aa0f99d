//! "Recommendations": the knee and ray-budget criteria, their table per scene and kind, the other
//! builders' full builds, and the verdict in words with the ray counts over which it holds.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::format::{f, ray_count, scene_title};
use super::super::full_build::is_embree;
use super::super::report_data::ReportData;
use super::super::summary::SummaryRow;
use super::table::{caption, rays_text, total_stages};

/// The section.
pub(super) fn section(w: &mut String, d: &ReportData) -> Result<()> {
    criteria(w, d)?;
    table(w, d)?;
    if !d.alts.is_empty() {
        full_builds(w, d)?;
    }
    writeln!(
        w,
        "\n(b) in words, with the ray counts over which the chosen mode and percent stay the best of all pairs \
         (the lower envelope of the lines `T + R x t_ray`):\n"
    )?;
    for r in &d.recs {
        writeln!(w, "- {}", r.sentence)?;
    }
    writeln!(w, "\nThe thesis concluded that 50% is the best trade-off for its scenes.\n")?;
    Ok(())
}

/// The two criteria, (a) knee and (b) ray budget, and the caption of their table.
fn criteria(w: &mut String, d: &ReportData) -> Result<()> {
    let plan = d.plan;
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
    let rec_lines: Vec<&SummaryRow> = d.lines.iter().collect();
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
    Ok(())
}

/// One row per scene and kind: the knee, the budget's choice and its time beside the fastest full build's.
fn table(w: &mut String, d: &ReportData) -> Result<()> {
    writeln!(
        w,
        "| scene | kind | (a) knee mode | (a) knee percent | knee score | (b) budget mode, percent (builder) | \
         T + R x t_ray (s) | fastest full build's T + R x t_ray (s, builder) | t_ray from |"
    )?;
    writeln!(w, "|---|---|---|---|---|---|---|---|---|")?;
    let named = |v: String, b: &Option<String>| b.as_ref().map_or(v.clone(), |b| format!("{v} ({b})"));
    for r in &d.recs {
        let choice = match (&r.budget_mode, r.budget_percent) {
            (Some(m), Some(p)) => named(format!("{m} {p}%"), &r.budget_builder),
            _ => "-".into(),
        };
        writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            scene_title(&r.scene),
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
    Ok(())
}

/// The full builds by every builder (`--full-builders`) beside the preset's own.
fn full_builds(w: &mut String, d: &ReportData) -> Result<()> {
    writeln!(
        w,
        "\nFull builds by builder (`--full-builders`; the preset's own builder is the 100% line of the tables \
         above; medians over the seeds; an exact and a pruned build give the same tree):\n"
    )?;
    if d.alts.iter().any(|s| is_embree(&s.builder)) {
        writeln!(
            w,
            "Embree's rows are its BVH (`rtcCommitScene` at that build quality, on kdsample's thread count) traced \
             on the same rays by `rtcIntersect1` / `rtcOccluded1` from the root; a BVH has no SAH cost here.\n"
        )?;
    }
    writeln!(w, "| scene | kind | builder | build + cost T (s) | T x full | SAH x full | t_ray (ns) | t_ray x full |")?;
    writeln!(w, "|---|---|---|---|---|---|---|---|")?;
    for s in d.thesis_lines.iter().filter(|s| s.percent == 100.0).chain(&d.alts) {
        writeln!(
            w,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            scene_title(&s.scene),
            s.kind,
            s.builder,
            f(s.med("total_seconds"), 3),
            f(s.total_ratio, 2),
            f(s.sah_ratio.filter(|_| !is_embree(&s.builder)), 3),
            f(s.med("seconds_per_ray").map(|t| t * 1e9), 1),
            f(s.seconds_per_ray_ratio, 2)
        )?;
    }
    Ok(())
}
