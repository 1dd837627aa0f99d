//! "Refill and refine side by side": per scene, kind and percent, each cell holds one value per mode
//! against the same full build, so a reader compares the modes at a glance.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::format::{f, model_label, scene_title};
use super::super::report_data::ReportData;
use super::super::summary::{BreakEven, SummaryRow, full_line, groups, model_metric};
use super::table::{caption, rays_text, total_stages, untraced_rays};

/// The section: what the cells mean, then one table per scene and kind.
pub(super) fn section(w: &mut String, d: &ReportData) -> Result<()> {
    let order = d.modes.join(" / ");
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
    for (scene, kind) in groups(&d.lines) {
        let g: Vec<&SummaryRow> = d.lines.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let mut percents: Vec<f64> = Vec::new();
        for s in &g {
            if !percents.contains(&s.percent) {
                percents.push(s.percent);
            }
        }
        let rays = g.iter().any(|s| s.med("seconds_per_ray").is_some());
        writeln!(w, "### {} ({kind})\n", scene_title(&scene))?;
        table(w, d, &g, &percents, &kind, rays)?;
        if rays {
            best_model_line(w, d, &g, &percents, &scene, &kind)?;
        }
    }
    Ok(())
}

/// One scene and kind's table, its caption first.
fn table(w: &mut String, d: &ReportData, g: &[&SummaryRow], percents: &[f64], kind: &str, rays: bool) -> Result<()> {
    let rays_caption = if rays {
        rays_text(g, &["primary", "shadow", "bounce"], d.plan.ray_view).unwrap_or_else(|| untraced_rays(kind))
    } else {
        untraced_rays(kind)
    };
    let times = if rays {
        format!("total s = {}; ns/ray: tracing each type's rays, all threads; break-even rays: both", total_stages(g))
    } else {
        format!("total s = {}", total_stages(g))
    };
    writeln!(w, "{}\n", caption(&rays_caption, &times))?;
    let mut head = vec!["percent", "total s", "time x", "SAH x", "refined leaves"];
    if rays {
        head.extend(["primary ns/ray", "shadow ns/ray", "bounce ns/ray", "rays x", "break-even rays"]);
    }
    writeln!(w, "| {} |", head.join(" | "))?;
    writeln!(w, "|{}", "---|".repeat(head.len()))?;
    for &p in percents {
        let cell = |val: &dyn Fn(&SummaryRow) -> String| -> String {
            d.modes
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
    Ok(())
}

/// The SAH under the cost model that best predicts this scene's measured time, per percent and mode.
fn best_model_line(
    w: &mut String,
    d: &ReportData,
    g: &[&SummaryRow],
    percents: &[f64],
    scene: &str,
    kind: &str,
) -> Result<()> {
    let Some(fit) = d.fits.iter().find(|m| m.scene == scene && m.kind == kind) else { return Ok(()) };
    let (Some(model), Some(r)) = (&fit.best_model, fit.best_r) else { return Ok(()) };
    let col = model_metric(model);
    let full = full_line(&d.lines, scene, kind).and_then(|s| s.med(&col));
    let cells: Vec<String> = percents
        .iter()
        .map(|&p| {
            let per_mode: Vec<String> = d
                .modes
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
        "SAH (best-predicting model: {model}, r = {r:.3}; {}) as a ratio to the full build's, {}: {}.\n",
        model_label(model),
        d.modes.join(" / "),
        cells.join("; ")
    )?;
    Ok(())
}
