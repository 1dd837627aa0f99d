//! The thesis's Figures 2-8 regenerated per primitive kind (tree structure, SAH cost, build, refill and
//! total time per percent, nodes and levels), and our ratios to 100% beside the thesis's.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::format::{f, scene_title};
use super::super::report_data::ReportData;
use super::super::summary::{SummaryRow, groups};
use super::table::{MAX_BODY_COLUMNS, Table, caption, no_times_caption, rays_text, total_stages, untraced_rays};
use kdsample::scene::PrimKind;

/// The thesis mode's lines of one kind: its scenes, lines and percents in the run's order.
struct KindLines<'a> {
    kind: PrimKind,
    name: String,
    scenes: Vec<&'a str>,
    lines: Vec<&'a SummaryRow>,
    percents: Vec<f64>,
}

impl<'a> KindLines<'a> {
    fn of(summary: &'a [SummaryRow], groups: &'a [(String, String)], kind: PrimKind) -> KindLines<'a> {
        let name = kind.to_string();
        let scenes = groups.iter().filter(|(_, k)| *k == name).map(|(s, _)| s.as_str()).collect();
        let lines: Vec<&SummaryRow> = summary.iter().filter(|s| s.kind == name).collect();
        let mut percents: Vec<f64> = Vec::new();
        for s in &lines {
            if !percents.contains(&s.percent) {
                percents.push(s.percent);
            }
        }
        KindLines { kind, name, scenes, lines, percents }
    }

    fn get(&self, scene: &str, p: f64) -> Option<&'a SummaryRow> {
        self.lines.iter().copied().find(|s| s.scene == scene && s.percent == p)
    }

    /// The rays text of the build-time tables: none, and why.
    fn build_rays(&self) -> String {
        format!(
            "none for these times ({})",
            if self.kind == PrimKind::Triangles {
                "rays are timed apart, in section \"Real rays\""
            } else {
                "points are never traced"
            }
        )
    }
}

/// The section of one kind (nothing when the run has none of it).
pub(super) fn kind_section(w: &mut String, appendix: &mut String, d: &ReportData, kind: PrimKind) -> Result<()> {
    let groups = groups(&d.thesis_lines);
    let k = KindLines::of(&d.thesis_lines, &groups, kind);
    if k.scenes.is_empty() {
        return Ok(());
    }
    writeln!(w, "## {}\n", k.name)?;
    structure_tables(w, &k)?;
    percent_tables(w, d, &k)?;
    node_tables(w, &k)?;
    ratio_tables(w, appendix, d, &k)
}

/// Figure 2: depth limit, levels reached and primitives of the full build (scenes in groups, so that
/// no table is wider than the body allows).
fn structure_tables(w: &mut String, k: &KindLines) -> Result<()> {
    writeln!(w, "### Tree levels and primitive numbers (thesis Figure 2)\n")?;
    for chunk in k.scenes.chunks(MAX_BODY_COLUMNS - 1) {
        let mut t = Table::new(std::iter::once(String::new()).chain(chunk.iter().map(|s| scene_title(s))));
        let row = |name: &str, val: &dyn Fn(&SummaryRow) -> String| -> Vec<String> {
            std::iter::once(name.to_string())
                .chain(
                    chunk.iter().map(|s| k.get(s, 100.0).or_else(|| k.get(s, k.percents[0])).map_or("-".into(), val)),
                )
                .collect()
        };
        t.row(row("max tree levels allowed", &|s| s.max_depth_limit.to_string()));
        t.row(row("levels reached (full build)", &|s| f(s.med("max_depth"), 0)));
        t.row(row("primitives", &|s| s.primitives.to_string()));
        t.write(w, &no_times_caption("tree structure of the full build"))?;
    }
    Ok(())
}

/// Figures 3 and 4 and more: one table per metric of percent x scene (SAH cost, build, refill and
/// total time; measured time per ray for triangles).
fn percent_tables(w: &mut String, d: &ReportData, k: &KindLines) -> Result<()> {
    let build_rays = k.build_rays();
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
            caption(&build_rays, &total_stages(&k.lines)),
        ),
    ];
    if k.kind == PrimKind::Triangles {
        // ray_seconds: the primary and shadow rays' time (bounce rays are left out of this column).
        let view = d.plan.ray_view;
        let rays = rays_text(&k.lines, &["primary", "shadow"], view).unwrap_or_else(|| untraced_rays(&k.name));
        tables.push((
            format!(
                "Measured time per ray, ns (standard view at {view}x{view}, primary + one shadow ray per hit, all \
                 threads, faster of two runs)"
            ),
            "ray_seconds",
            0,
            1e9,
            caption(
                &format!("{rays}; bounce rays are not in this column (section \"Real rays\" adds them)"),
                &format!(
                    "trace only, all threads, faster of {} runs; no build stage",
                    super::super::trace::TIMING_RUNS
                ),
            ),
        ));
    }
    for (title, m, digits, scale, cap) in tables {
        writeln!(w, "### {title}\n")?;
        for chunk in k.scenes.chunks(MAX_BODY_COLUMNS - 1) {
            let mut t = Table::new(std::iter::once("percent".to_string()).chain(chunk.iter().map(|s| scene_title(s))));
            for &p in &k.percents {
                let cells = chunk.iter().map(|s| f(k.get(s, p).and_then(|r| r.med(m)).map(|v| v * scale), digits));
                t.row(std::iter::once(p.to_string()).chain(cells).collect());
            }
            t.write(w, &cap)?;
        }
    }
    Ok(())
}

/// Figures 5-8: nodes, leaves and levels per percent, one table per scene.
fn node_tables(w: &mut String, k: &KindLines) -> Result<()> {
    for s in &k.scenes {
        writeln!(w, "### Nodes and levels per percent: {} (thesis Figures 5-8)\n", scene_title(s))?;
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
        for &p in &k.percents {
            let Some(r) = k.get(s, p) else { continue };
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
    Ok(())
}

/// One wide table of our SAH and time ratios to 100% per scene beside the thesis's own.
fn ratio_table(d: &ReportData, k: &KindLines) -> Table {
    let th = &d.thesis;
    let ti100 = th.percents.iter().position(|&q| q == 100.0);
    let thesis_ratio = |m: &std::collections::BTreeMap<String, Vec<f64>>, name: &str, p: f64| {
        let v = m.get(name)?;
        Some(v[th.percents.iter().position(|&q| q == p)?] / v[ti100?])
    };
    let mut head: Vec<String> = vec!["percent".into()];
    for s in &k.scenes {
        head.extend([format!("{} SAH x", scene_title(s)), format!("{} time x", scene_title(s))]);
    }
    for t in &th.scenes {
        head.extend([format!("thesis {} SAH x", t.name), format!("thesis {} time x", t.name)]);
    }
    let mut wide = Table::new(head);
    for &p in &k.percents {
        let mut cells = vec![p.to_string()];
        for s in &k.scenes {
            let r = k.get(s, p);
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
    wide
}

/// Ratios beside the thesis's: SAH and time in two narrow tables, the full width in the appendix.
fn ratio_tables(w: &mut String, appendix: &mut String, d: &ReportData, k: &KindLines) -> Result<()> {
    let (th, kname, build_rays) = (&d.thesis, &k.name, k.build_rays());
    let title = "Ratios to 100%: SAH cost x, build time x (ours: total time), beside the thesis's";
    writeln!(w, "### {title}\n")?;
    writeln!(
        w,
        "Ours are {kname}; the thesis's columns are **the thesis's own figures** (points, its machine; from \
         `data/thesis.json`).\n"
    )?;
    let wide = ratio_table(d, k);
    let per_table = (MAX_BODY_COLUMNS - 1).saturating_sub(th.scenes.len()).max(1);
    for (what, suffix, times) in [
        ("SAH cost", "SAH x", no_times_caption("SAH cost ratios, ours and the thesis's")),
        (
            "Time",
            "time x",
            caption(
                &build_rays,
                &format!("ours: total, {}; the thesis's: its build time on its machine", total_stages(&k.lines)),
            ),
        ),
    ] {
        writeln!(w, "{what} as a ratio to 100%, ours beside the thesis's scenes:\n")?;
        for chunk in k.scenes.chunks(per_table) {
            let mut names: Vec<String> = vec!["percent".into()];
            names.extend(chunk.iter().map(|s| format!("{} {suffix}", scene_title(s))));
            names.extend(th.scenes.iter().map(|t| format!("thesis {} {suffix}", t.name)));
            let mut t = wide.select(&names.iter().map(String::as_str).collect::<Vec<_>>());
            // The body's headers name the scene alone (the paragraph says which ratio).
            t.head = t.head.iter().map(|h| h.strip_suffix(&format!(" {suffix}")).unwrap_or(h).to_string()).collect();
            t.write(w, &times)?;
        }
    }
    if wide.head.len() > MAX_BODY_COLUMNS {
        writeln!(w, "Both ratios in one table: appendix, *{kname}: ratios to 100%*.\n")?;
        writeln!(appendix, "### {kname}: ratios to 100%, SAH cost x and time x in one table\n")?;
        wide.write(
            appendix,
            &caption(&build_rays, &format!("time x: ours {}; the thesis's its build time", total_stages(&k.lines))),
        )?;
    }
    Ok(())
}
