//! "Thesis comparison": why our figures differ from the thesis's, each reason with this run's number
//! beside the thesis's.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::analysis::{thesis_leaf_growth, thesis_ranges};
use super::super::format::{f, ray_count, scene_title};
use super::super::report_data::ReportData;
use super::super::summary::{SummaryRow, groups};
use super::table::no_times_caption;

/// "Thesis comparison": why our figures differ from the thesis's, each reason with the number from this
/// run beside the thesis's (primitives, cost constants, depth, sample size at 1%).
pub(super) fn section(w: &mut String, d: &ReportData) -> Result<()> {
    let (t, lines, mode) = (&d.thesis, &d.thesis_lines[..], d.thesis_mode);
    let refine = d.modes.iter().any(|m| m == "refine");
    let Some(((s_lo, s_hi), (l_lo, l_hi), (n_lo, n_hi))) = thesis_ranges(t) else { return Ok(()) };
    let tg = thesis_leaf_growth(t);
    let tri_costs = triangle_costs(d.plan.triangles_preset);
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
        let scene = scene_title(&scene);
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
         trav 3-4.1 and isect 0.04-0.1 (the `thesis` and `thesis-fit` presets; docs/THESIS.md). {tri_costs} A refilled leaf that holds 1/p \
         times too many primitives costs 1/p times more.\n\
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

/// The sentence on the triangles' cost constants: this run's preset's, to which absolute SAH values scale.
fn triangle_costs(tp: kdsample::kdtree::Preset) -> String {
    let c = kdsample::kdtree::BuildParams::preset(tp);
    format!(
        "Triangles here use the `{}` preset's isect {} and trav {} (pbrt-v3's: 80 and 1): one more primitive in a \
         leaf costs as much as {} node traversals, and absolute SAH values differ from the thesis's by the ratio \
         of the constants.",
        tp.name(),
        c.isect_cost,
        c.trav_cost,
        c.isect_cost / c.trav_cost
    )
}
