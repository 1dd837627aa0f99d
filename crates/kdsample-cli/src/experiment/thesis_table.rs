//! The thesis's own scene side by side: our BMW rows beside the thesis's BMW column (Figures 3-8 from
//! `data/thesis.json`), with ratios to 100% and relative differences, for report.md.

use std::fmt::Write as _;

use anyhow::Result;

use super::report::{SummaryRow, Thesis};
use super::table::{Table, caption, no_times_caption};

/// One percent of one of the thesis's scenes: SAH cost, nodes, levels and build time (its machine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThesisLine {
    pub percent: f64,
    pub sah_cost: f64,
    pub nodes: f64,
    pub levels: f64,
    pub build_seconds: f64,
}

/// The thesis's lines for scene `name` ("bmw", "dragon", ...), one per percent it has every figure for.
pub fn scene_lines(th: &Thesis, name: &str) -> Vec<ThesisLine> {
    let col = |m: &std::collections::BTreeMap<String, Vec<f64>>, i: usize| m.get(name).and_then(|v| v.get(i)).copied();
    th.percents
        .iter()
        .enumerate()
        .filter_map(|(i, &percent)| {
            Some(ThesisLine {
                percent,
                sah_cost: col(&th.sah_cost, i)?,
                nodes: col(&th.nodes, i)?,
                levels: col(&th.levels, i)?,
                build_seconds: col(&th.build_seconds, i)?,
            })
        })
        .collect()
}

/// Whether a scene spec is the thesis's BMW (a file named `bmw-m6*`, as in `../shared/scenes/bmw-m6/`).
pub fn is_bmw(scene: &str) -> bool {
    std::path::Path::new(scene)
        .file_name()
        .is_some_and(|f| f.to_string_lossy().to_ascii_lowercase().starts_with("bmw-m6"))
}

/// `ours / thesis - 1` as a signed percentage.
fn rel(ours: Option<f64>, thesis: f64) -> String {
    ours.filter(|_| thesis != 0.0).map_or("-".into(), |o| format!("{:+.0}%", 100.0 * (o / thesis - 1.0)))
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The section "The thesis's BMW beside ours": one table per BMW scene and kind of the `mode` rows, or
/// nothing when the run has no BMW.
pub fn section(w: &mut String, appendix: &mut String, th: &Thesis, summary: &[SummaryRow], mode: &str) -> Result<()> {
    let lines = scene_lines(th, "bmw");
    let mut groups: Vec<(&str, &str, &str)> = Vec::new();
    for s in summary.iter().filter(|s| s.mode == mode && is_bmw(&s.scene)) {
        let g = (s.scene.as_str(), s.kind.as_str(), s.preset.as_str());
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    if groups.is_empty() || lines.is_empty() {
        return Ok(());
    }
    writeln!(w, "## The thesis's BMW beside ours\n")?;
    let t100 = lines.iter().find(|l| l.percent == 100.0).copied();
    for (scene, kind, preset) in groups {
        let rows: Vec<&SummaryRow> =
            summary.iter().filter(|s| s.mode == mode && s.scene == scene && s.kind == kind).collect();
        let first = rows[0];
        writeln!(
            w,
            "`{scene}`, {kind} ({} primitives; the thesis's: {}), preset `{preset}`, {mode} mode, medians over \
             {} seed(s). *x* is the ratio to the same column's 100% line; *diff* is ours / thesis - 1; *levels* \
             is our deepest leaf's depth, the root at 0. Build times: ours are the builder's wall seconds here, the thesis's are on its machine, so compare \
             their ratios.\n",
            first.primitives,
            th.scenes.iter().find(|t| t.name == "bmw").map_or(0, |t| t.primitives),
            first.seeds
        )?;
        let mut t = Table::new([
            "percent", "SAH", "thesis", "diff", "SAH x", "thesis x", "nodes", "thesis", "diff", "levels", "thesis",
            "diff", "build s", "thesis s", "build x", "thesis x",
        ]);
        let mut worst: Option<(f64, f64)> = None;
        for l in &lines {
            let Some(r) = rows.iter().find(|r| r.percent == l.percent) else { continue };
            let (sah, nodes, levels, build) =
                (r.med("sah_cost"), r.med("nodes"), r.med("max_depth"), r.med("build_seconds"));
            let tx = |v: f64, f: fn(&ThesisLine) -> f64| t100.map(|t| v / f(&t));
            if let Some(s) = sah {
                let d = (s / l.sah_cost).ln().abs();
                if worst.is_none_or(|(_, wd)| d > wd) {
                    worst = Some((l.percent, d));
                }
            }
            t.row(vec![
                l.percent.to_string(),
                num(sah, 2),
                format!("{:.2}", l.sah_cost),
                rel(sah, l.sah_cost),
                num(r.sah_ratio, 2),
                num(tx(l.sah_cost, |t| t.sah_cost), 2),
                num(nodes, 0),
                format!("{:.0}", l.nodes),
                rel(nodes, l.nodes),
                num(levels, 0),
                format!("{:.0}", l.levels),
                rel(levels, l.levels),
                num(build, 2),
                format!("{:.0}", l.build_seconds),
                num(r.build_ratio, 3),
                num(tx(l.build_seconds, |t| t.build_seconds), 3),
            ]);
        }
        // Narrow parts in the body (columns by position: the header repeats "thesis" and "diff").
        let part = |cols: &[usize]| Table {
            head: cols.iter().map(|&i| t.head[i].clone()).collect(),
            rows: t.rows.iter().map(|r| cols.iter().map(|&i| r[i].clone()).collect()).collect(),
        };
        let no_rays = "none (no ray is traced for these numbers)";
        part(&[0, 1, 2, 3, 4, 5]).write(w, &no_times_caption("SAH cost, ours and the thesis's"))?;
        part(&[0, 6, 7, 8, 9, 10, 11]).write(w, &no_times_caption("node counts and levels, ours and the thesis's"))?;
        let build_caption = caption(
            no_rays,
            "build only (ours: the builder on the sample, here; the thesis's: its build time, its machine)",
        );
        part(&[0, 12, 13, 14, 15]).write(w, &build_caption)?;
        writeln!(appendix, "### The thesis's BMW beside ours: `{scene}`, {kind}, every column in one table\n")?;
        t.write(appendix, &build_caption)?;
        if let Some((p, _)) = worst {
            writeln!(w, "The SAH differs most at {p}%.")?;
        }
        writeln!(
            w,
            "Why they differ: the thesis's trees stop at 15-18 levels; ours reach the depth limit. For \
             zero-size primitives a plane at a cluster's edge cuts off empty space, and with the empty bonus \
             that always beats a leaf (cost 1 + 0.5 p n < n), so clusters of more than 32 points are shaved \
             down to the limit (many empty leaves); exact duplicate corners (a BMW position appears about 5.8 \
             times) cannot be separated at all. At low percents the tree on a p% sample stops at 32 sampled \
             primitives a leaf, so a refilled leaf holds about 3200/p: our SAH grows far faster than the \
             thesis's, whose trees kept more, smaller leaves (its node count falls only 4.6x from 100% to \
             1%). The thesis states neither its cost constants nor how it treats coincident points; build \
             times are its machine's and its builder's.\n"
        )?;
    }
    Ok(())
}
