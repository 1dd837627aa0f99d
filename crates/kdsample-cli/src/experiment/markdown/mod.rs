//! report.md from [`ReportData`]: the verdict, the thesis's tables regenerated beside its own figures,
//! the measured-rays section, the modes side by side, the recommendations and the plots. Every function
//! here formats; the numbers are computed in `report_data` and `analysis`.

use std::fmt::Write as _;

use anyhow::Result;

use super::analysis::{thesis_agreement, verdict_lines};
use super::format::{f, wall_time_text};
use super::report_data::ReportData;
use kdsample::scene::PrimKind;

mod comparison;
mod figures;
mod measured;
mod modes;
mod recommendations;
pub mod table;
pub mod thesis_table;

use table::MAX_BODY_COLUMNS;

/// The heading of the appendix of full-width tables, at the end of report.md.
pub const APPENDIX_HEADING: &str = "## Appendix: full-width tables";

/// report.md: context, verdict and method, then each section in turn; wide tables collect in an
/// appendix at the end.
pub fn markdown(d: &ReportData) -> Result<String> {
    let mut md = String::new();
    let w = &mut md;
    head(w, d)?;
    method(w, d)?;
    comparison::section(w, d)?;
    let mut appendix = String::new();
    for kind in [PrimKind::Points, PrimKind::Corners, PrimKind::Triangles] {
        figures::kind_section(w, &mut appendix, d, kind)?;
    }
    thesis_table::section(w, &mut appendix, &d.thesis, &d.lines, d.thesis_mode)?;
    measured::section(w, &mut appendix, d)?;
    if d.modes.len() > 1 {
        modes::section(w, d)?;
    }
    recommendations::section(w, d)?;
    plots(w, d)?;
    if !appendix.is_empty() {
        writeln!(w, "{APPENDIX_HEADING}\n")?;
        writeln!(w, "The tables the body shows in narrow parts, each whole, wider than {MAX_BODY_COLUMNS} columns.\n")?;
        w.push_str(&appendix);
    }
    writeln!(w, "---\nThesis data: {}. {}", d.thesis.source, d.thesis.note)?;
    Ok(md)
}

/// The title, the machine and wall time, and the verdict.
fn head(w: &mut String, d: &ReportData) -> Result<()> {
    let ctx = &d.ctx;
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
    writeln!(w, "For a budget of {:.0} rays per tree (`--ray-budget`):\n", d.plan.ray_budget)?;
    for line in verdict_lines(&d.recs) {
        writeln!(w, "- {line}")?;
    }
    writeln!(w, "\n{}\n", thesis_agreement(&d.lines))?;
    Ok(())
}

/// The method in a paragraph, the scenes, and the modes when the run has more than refill.
fn method(w: &mut String, d: &ReportData) -> Result<()> {
    let plan = d.plan;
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
            "Scenes: the {} built-in set, four procedural scenes of different character, at sizes chosen for a short \
             run (this one's wall time is on the first line; on this project's 2-vCPU AMD EPYC, 2026-12-23, the \
             default run took 9 min 44 s and `--quick` 92 s; the thesis's scenes had 0.43M to 5.5M points; larger \
             sizes are available, see `kdsample scenes`).\n",
            if plan.quick { "`--quick`" } else { "default" }
        )?;
    }
    if d.modes.iter().any(|m| m != "refill") {
        let thesis_mode = d.thesis_mode;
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
    Ok(())
}

/// Whether a plot file belongs to the measured-rays section (drawn there, not in the general list).
fn is_ray_plot(p: &str) -> bool {
    p.contains("_measured_vs_sah") || p.contains("_trace_vs_build")
}

/// The plots not shown in the measured-rays section, or why none could be drawn.
fn plots(w: &mut String, d: &ReportData) -> Result<()> {
    writeln!(w, "## Plots (thesis Figures 9-12 and more)\n")?;
    if let Some(e) = &d.plot_error {
        writeln!(w, "Plots could not be drawn: {e}\n")?;
    }
    for p in d.plots.iter().filter(|p| p.ends_with(".svg") && !is_ray_plot(p)) {
        writeln!(w, "![{p}]({p})\n")?;
    }
    writeln!(w, "PNG versions of every plot are beside the SVGs in `plots/`.\n")?;
    Ok(())
}
