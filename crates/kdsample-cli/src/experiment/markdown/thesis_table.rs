//! The thesis's own scene side by side: our BMW rows beside the thesis's BMW column (Figures 3-8 from
//! `data/thesis.json`), with ratios to 100% and relative differences, for report.md.

use std::fmt::Write as _;

use anyhow::Result;

use super::super::context::{Thesis, ThesisLine, scene_lines};
use super::super::format::scene_title;
use super::super::summary::SummaryRow;
use super::table::{Table, caption, no_times_caption};

/// Whether a scene spec is the thesis's BMW (a file named `bmw-m6*`, as in `../shared/scenes/bmw-m6/`).
pub fn is_bmw(scene: &str) -> bool {
    std::path::Path::new(scene)
        .file_name()
        .is_some_and(|f| f.to_string_lossy().to_ascii_lowercase().starts_with("bmw-m6"))
}

/// How well one group of our rows reproduces the thesis's BMW column, by the bars: the SAH's
/// ratio to 100% within 15% at every percent, the nodes within 25% at 100, 50, 10 and 1%.
#[derive(Default)]
struct Fit {
    sah: Vec<f64>,
    /// (percent, |ours / thesis - 1|) of the SAH's ratio to 100%.
    ratio: Vec<(f64, f64)>,
    /// (percent, |ours / thesis - 1|) of the nodes.
    nodes: Vec<(f64, f64)>,
    /// |ours - thesis| of floor(log2 nodes) + 1 against the thesis's levels.
    levels: Vec<f64>,
}

impl Fit {
    fn add(
        &mut self,
        l: &ThesisLine,
        sah: Option<f64>,
        ratio: Option<(f64, f64)>,
        nodes: Option<f64>,
        lv: Option<f64>,
    ) {
        self.sah.extend(sah.map(|s| (s / l.sah_cost).ln().abs()));
        self.ratio.extend(ratio.map(|(o, t)| (l.percent, (o / t - 1.0).abs())));
        self.nodes.extend(nodes.map(|n| (l.percent, (n / l.nodes - 1.0).abs())));
        self.levels.extend(lv.map(|v| (v - l.levels).abs()));
    }

    /// The residuals and a plain statement of what is reproduced and what not.
    fn write(&self, w: &mut String) -> Result<()> {
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let ln_mean = |v: &[(f64, f64)]| mean(&v.iter().map(|&(_, d)| (1.0 + d).ln()).collect::<Vec<_>>());
        let worst = |v: &[(f64, f64)]| v.iter().copied().fold((f64::NAN, 0.0), |a, b| if b.1 >= a.1 { b } else { a });
        let key: Vec<(f64, f64)> =
            self.nodes.iter().copied().filter(|(p, _)| [100.0, 50.0, 10.0, 1.0].contains(p)).collect();
        let (rp, rw) = worst(&self.ratio);
        let (np, nw) = worst(&key);
        let yes = |ok: bool| if ok { "reproduced" } else { "not reproduced" };
        writeln!(
            w,
            "Residuals (mean |ln(ours / thesis)| over the percents; 0 = exact, 0.1 = about 10% off): SAH {:.3}, SAH \
             ratio to 100% {:.3}, nodes {:.3}; log2 levels off by {:.1} on average.\n",
            mean(&self.sah),
            ln_mean(&self.ratio),
            ln_mean(&self.nodes),
            mean(&self.levels),
        )?;
        writeln!(
            w,
            "- SAH ratio to 100% within 15% at every percent: {} (worst {:.0}% at {rp}%).\n- Nodes within 25% at \
             100, 50, 10 and 1%: {} (worst {:.0}% at {np}%).\n- Levels (floor(log2 nodes) + 1) within one of the \
             thesis's: {} of {} percents.\n",
            yes(!self.ratio.is_empty() && rw <= 0.15),
            100.0 * rw,
            yes(key.len() == 4 && nw <= 0.25),
            100.0 * nw,
            self.levels.iter().filter(|&&d| d <= 1.0).count(),
            self.levels.len(),
        )?;
        Ok(())
    }
}

/// `ours / thesis - 1` as a signed percentage.
fn rel(ours: Option<f64>, thesis: f64) -> String {
    ours.filter(|_| thesis != 0.0).map_or("-".into(), |o| format!("{:+.0}%", 100.0 * (o / thesis - 1.0)))
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// Our rows of one BMW group beside the thesis's lines, every column, and how well they fit.
fn bmw_table(lines: &[ThesisLine], rows: &[&SummaryRow]) -> (Table, Fit) {
    let t100 = lines.iter().find(|l| l.percent == 100.0).copied();
    let mut t = Table::new([
        "percent",
        "SAH",
        "thesis",
        "diff",
        "SAH x",
        "thesis x",
        "diff x",
        "nodes",
        "thesis",
        "diff",
        "deepest",
        "log2 levels",
        "thesis levels",
        "build s",
        "thesis s",
        "build x",
        "thesis x",
    ]);
    let mut fit = Fit::default();
    for l in lines {
        let Some(r) = rows.iter().find(|r| r.percent == l.percent) else { continue };
        let (sah, nodes, deepest, build) =
            (r.med("sah_cost"), r.med("nodes"), r.med("max_depth"), r.med("build_seconds"));
        let tx = |v: f64, f: fn(&ThesisLine) -> f64| t100.map(|t| v / f(&t));
        let thesis_x = tx(l.sah_cost, |t| t.sah_cost);
        let log2_levels = nodes.map(|n| n.log2().floor() + 1.0);
        fit.add(l, sah, r.sah_ratio.zip(thesis_x), nodes, log2_levels);
        t.row(vec![
            l.percent.to_string(),
            num(sah, 2),
            format!("{:.2}", l.sah_cost),
            rel(sah, l.sah_cost),
            num(r.sah_ratio, 2),
            num(thesis_x, 2),
            thesis_x.map_or("-".into(), |tx| rel(r.sah_ratio, tx)),
            num(nodes, 0),
            format!("{:.0}", l.nodes),
            rel(nodes, l.nodes),
            num(deepest, 0),
            num(log2_levels, 0),
            format!("{:.0}", l.levels),
            num(build, 2),
            format!("{:.0}", l.build_seconds),
            num(r.build_ratio, 3),
            num(tx(l.build_seconds, |t| t.build_seconds), 3),
        ]);
    }
    (t, fit)
}

/// Why our BMW rows differ from the thesis's: the builder's reading of section 4.3.1 and its bounds.
fn why_they_differ(
    w: &mut String,
    th: &Thesis,
    lines: &[ThesisLine],
    rows: &[&SummaryRow],
    preset: &str,
) -> Result<()> {
    let first = rows[0];
    let sampled_per_leaf = |nodes: f64, sample: f64| sample / ((nodes + 1.0) / 2.0);
    let thesis_1 = lines.iter().find(|l| l.percent == 1.0);
    let ours_1 = rows.iter().find(|r| r.percent == 1.0);
    let bmw_n = th.scenes.iter().find(|t| t.name == "bmw").map_or(0, |t| t.primitives) as f64;
    let params = kdsample::kdtree::Preset::from_name(preset).map(kdsample::kdtree::BuildParams::preset);
    if first.builder.starts_with("sorted") {
        let (leaf, depth) = params.map_or((0, 0), |p| (p.leaf_size, p.max_depth_for(0)));
        if (leaf, depth) == (32, 50) {
            write!(
                w,
                "Why they differ: this is the thesis's builder as its section 4.3.1 reads (sorted points, \
                 index splits, (1 - eb) on every split, leaf at 1..32 or depth 50, retries on the other axes). \
                 Its trees grow with the sample, about 2 nodes per 16-32 sampled points, where the thesis's \
                 barely do (its nodes fall only {:.1}x from 100% to 1% for 100x fewer points)",
                lines.first().zip(thesis_1).map_or(f64::NAN, |(a, b)| a.nodes / b.nodes),
            )?;
        } else {
            write!(
                w,
                "Why they differ: this is the thesis's builder (section 4.3.1: sorted points, index splits, \
                 (1 - eb) on every split, retries on the other axes) with a leaf at 1..{leaf} and depth \
                 {depth}, the bounds that reproduce its node counts, not its text's (1..32 and 50; \
                 `--preset thesis`). Its nodes fall only {:.1}x from 100% to 1% for 100x fewer points",
                lines.first().zip(thesis_1).map_or(f64::NAN, |(a, b)| a.nodes / b.nodes),
            )?;
        }
        if let (Some(t1), Some(o1)) = (thesis_1, ours_1) {
            write!(
                w,
                ": at 1% the thesis's {:.0} nodes for about {:.0} sampled points mean about {:.1} points a leaf, \
                 below its own leaf rule of 1..32 (ours: {:.1})",
                t1.nodes,
                bmw_n / 100.0,
                sampled_per_leaf(t1.nodes, bmw_n / 100.0),
                o1.med("nodes").map_or(f64::NAN, |n| sampled_per_leaf(n, o1.sample_size as f64)),
            )?;
        }
        writeln!(
            w,
            ". So something the text does not describe bounded the thesis's trees at high percents and let \
             them split further at low ones; docs/THESIS.md sets every reading and bound tried beside it \
             (`cargo run --release --example thesis_fit`), with the costs the thesis leaves open fitted by \
             least squares. Its SAH grows steadily as p falls, ours stays flat to 10% and then jumps: that \
             curve no variant tried reproduces. Build times are its machine's and its builder's.\n"
        )?;
    } else {
        writeln!(
            w,
            "Why they differ: this preset is pbrt's builder with the thesis's depth and leaf size, not the \
             thesis's own (`--preset thesis`). For zero-size primitives a plane at a cluster's edge cuts off \
             empty space, and with the empty bonus that always beats a leaf (cost 1 + 0.5 p n < n), so clusters \
             of more than 32 points are shaved down to the limit (many empty leaves); exact duplicate corners \
             (a BMW position appears about 5.8 times) cannot be separated at all. At low percents the tree on a \
             p% sample stops at 32 sampled primitives a leaf, so a refilled leaf holds about 3200/p: our SAH \
             grows far faster than the thesis's. Build times are its machine's and its builder's.\n"
        )?;
    }
    Ok(())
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
    for (scene, kind, preset) in groups {
        let rows: Vec<&SummaryRow> =
            summary.iter().filter(|s| s.mode == mode && s.scene == scene && s.kind == kind).collect();
        let first = rows[0];
        let title = scene_title(scene);
        writeln!(
            w,
            "`{title}`, {kind} ({} primitives; the thesis's: {}), preset `{preset}`, {mode} mode, medians over \
             {} seed(s). *x* is the ratio to the same column's 100% line; *diff* is ours / thesis - 1; *deepest* \
             is our deepest leaf's depth, the root at 0. Build times: ours are the builder's wall seconds here, the thesis's are on its machine, so compare \
             their ratios.\n",
            first.primitives,
            th.scenes.iter().find(|t| t.name == "bmw").map_or(0, |t| t.primitives),
            first.seeds
        )?;
        let (t, fit) = bmw_table(&lines, &rows);
        // Narrow parts in the body (columns by position: the header repeats "thesis" and "diff").
        let part = |cols: &[usize]| Table {
            head: cols.iter().map(|&i| t.head[i].clone()).collect(),
            rows: t.rows.iter().map(|r| cols.iter().map(|&i| r[i].clone()).collect()).collect(),
        };
        let no_rays = "none (no ray is traced for these numbers)";
        part(&[0, 1, 2, 3, 4, 5, 6]).write(w, &no_times_caption("SAH cost, ours and the thesis's"))?;
        part(&[0, 7, 8, 9, 10, 11, 12]).write(
            w,
            &no_times_caption(
                "node counts and levels, ours and the thesis's (deepest: our deepest leaf, the root at 0; log2 \
                 levels: floor(log2 nodes) + 1, which equals the thesis's levels in 42 of its 44 cells)",
            ),
        )?;
        let build_caption = caption(
            no_rays,
            "build only (ours: the builder on the sample, here; the thesis's: its build time, its machine)",
        );
        part(&[0, 13, 14, 15, 16]).write(w, &build_caption)?;
        writeln!(appendix, "### The thesis's BMW beside ours: `{title}`, {kind}, every column in one table\n")?;
        t.write(appendix, &build_caption)?;
        fit.write(w)?;
        why_they_differ(w, th, &lines, &rows, preset)?;
    }
    Ok(())
}
