//! The experiment's plots (plotters, SVG and PNG): per scene and kind, SAH cost against total time with
//! each point labelled by its percent (the thesis's Figures 9-12), SAH cost and time against percent; for
//! traced triangle trees, measured cost against SAH cost (with Pearson's r) and trace time against build time.
//! Each mode (refill, refine) is one series, in its own colour, named in the legend.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::analysis::pearson;
use super::context::{Thesis, slug};
use super::format::{scene_title, short_number};
use super::summary::{Agg, SummaryRow, full_line, groups, modes};
use super::{tmp_path, write_atomic};

/// Font files tried, in order, for the plots' text (plotters' pure-Rust ab_glyph backend needs one).
const FONT_PATHS: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
];

/// Registers a system font as "sans-serif" once; the error says which files were tried.
fn ensure_font() -> Result<()> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(format!("no TrueType font found (tried {}); install fonts-dejavu-core", FONT_PATHS.join(", ")))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

/// A chart of named series of (x, y, label) points.
struct Chart<'a> {
    title: String,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<Series>,
    log_x: bool,
    log_y: bool,
}

/// One mode's points, joined by a line in the order given; `label` is its legend text. `spread` holds,
/// per point, the y range over the seeds (drawn as an error bar when it is not a single value).
struct Series {
    name: String,
    label: String,
    points: Vec<(f64, f64, String)>,
    spread: Vec<Option<(f64, f64)>>,
    /// A reference curve (the thesis's): grey, dashed, unlabelled points.
    reference: bool,
}

/// Line and marker colours per series: refill blue, refine orange, then more (colour-blind safe, Okabe-Ito).
const SERIES_COLOURS: [RGBColor; 4] =
    [RGBColor(0, 114, 178), RGBColor(230, 120, 0), RGBColor(0, 158, 115), RGBColor(204, 121, 167)];

/// Colour of the series named `name` at position `i`: fixed for the two modes, so every plot agrees.
fn series_colour(name: &str, i: usize) -> RGBColor {
    if name.starts_with("thesis") {
        // The thesis's curves in greys, one shade each.
        let g = [110, 140, 170, 195][i % 4];
        return RGBColor(g, g, g);
    }
    match name {
        "refill" => SERIES_COLOURS[0],
        "refine" => SERIES_COLOURS[1],
        _ => SERIES_COLOURS[(i + 2) % SERIES_COLOURS.len()],
    }
}

/// The chart's coordinate type: two f64 axes (log axes hold log10 of the values).
type Coords = Cartesian2d<RangedCoordf64, RangedCoordf64>;

/// Maps plotters' drawing errors (backend-typed) into ours.
fn drawn<T, E: std::fmt::Debug>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("{e:?}"))
}

/// The axes' ranges (log10 units on log axes), padded by 8% so that no point touches the frame.
fn axis_ranges(c: &Chart) -> (f64, f64, f64, f64) {
    let all = || c.series.iter().flat_map(|s| &s.points);
    let (mut x0, mut x1) = all().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (mut y0, mut y1) = all().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    for (lo, hi) in c.series.iter().flat_map(|s| s.spread.iter().flatten()) {
        (y0, y1) = (y0.min(*lo), y1.max(*hi));
    }
    if c.log_x {
        x0 = x0.max(1e-9).log10();
        x1 = x1.max(1e-9).log10();
    }
    if c.log_y {
        y0 = y0.max(1e-9).log10();
        y1 = y1.max(1e-9).log10();
    }
    let pad = |a: f64, b: f64| {
        let d = if b > a { (b - a) * 0.08 } else { a.abs().max(1.0) * 0.1 };
        (a - d, b + d)
    };
    let ((x0, x1), (y0, y1)) = (pad(x0, x1), pad(y0, y1));
    (x0, x1, y0, y1)
}

/// The title and, for several series, a legend strip under it (outside the plotting area, so it hides
/// no point); returns the area left for the chart.
fn draw_title_and_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart,
    k: i32,
) -> Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    let kf = k as u32;
    let titled = drawn(root.titled(&c.title, ("sans-serif", 20 * k)))?;
    // Entries in rows of at most three, so a thesis curve or two still fit across.
    let rows = c.series.len().div_ceil(3) as i32;
    let (strip, body) = titled.split_vertically(24 * k * rows + 6 * k);
    let entry = k * c.series.iter().map(|s| 50 + 8 * s.label.chars().count() as i32).max().unwrap_or(130);
    let per_row = c.series.len().min(3) as i32;
    for (i, s) in c.series.iter().enumerate() {
        let (row, col) = (i as i32 / 3, i as i32 % 3);
        let x = (strip.dim_in_pixel().0 as i32 - entry * per_row) / 2 + col * entry;
        let y = 12 * k + 24 * k * row;
        let colour = series_colour(&s.name, i);
        drawn(strip.draw(&PathElement::new(vec![(x, y), (x + 28 * k, y)], colour.stroke_width(3 * kf))))?;
        if !s.reference {
            drawn(strip.draw(&Circle::new((x + 14 * k, y), 4 * kf, colour.filled())))?;
        }
        drawn(strip.draw(&Text::new(s.label.clone(), (x + 36 * k, y - 9 * k), ("sans-serif", 16 * k).into_font())))?;
    }
    Ok(body)
}

/// Grid lines and labels at 1, 2 and 5 times the powers of ten on the log axes (plotters would space
/// them evenly in the exponent: 1.58, 2.51, ...); `full` is the backend's own area for the labels.
fn draw_log_ticks<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Coords>,
    full: &DrawingArea<DB, Shift>,
    c: &Chart,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
    k: i32,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let grid = RGBColor(225, 225, 225);
    let font = ("sans-serif", 13 * k).into_font();
    if c.log_x {
        for v in log_ticks(x0, x1) {
            let x = v.log10();
            drawn(chart.draw_series(LineSeries::new([(x, y0), (x, y1)], grid)))?;
            let (px, py) = chart.backend_coord(&(x, y0));
            let label = short_number(v);
            let at = (px - 3 * k * label.len() as i32, py + 6 * k);
            drawn(full.draw(&Text::new(label, at, font.clone())))?;
        }
    }
    if c.log_y {
        for v in log_ticks(y0, y1) {
            let y = v.log10();
            drawn(chart.draw_series(LineSeries::new([(x0, y), (x1, y)], grid)))?;
            let (px, py) = chart.backend_coord(&(x0, y));
            let label = short_number(v);
            let at = (px - 8 * k - 7 * k * label.len() as i32, py - 6 * k);
            drawn(full.draw(&Text::new(label, at, font.clone())))?;
        }
    }
    Ok(())
}

/// Series `i`: its line (dashed for a reference curve), the spread over seeds as capped bars, and its
/// points with their labels.
fn draw_one_series<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Coords>,
    full: &DrawingArea<DB, Shift>,
    c: &Chart,
    i: usize,
    k: i32,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (s, kf) = (&c.series[i], k as u32);
    let lg = |v: f64, on: bool| if on { v.max(1e-9).log10() } else { v };
    let colour = series_colour(&s.name, i);
    let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (lg(p.0, c.log_x), lg(p.1, c.log_y))).collect();
    if s.reference {
        drawn(chart.draw_series(DashedLineSeries::new(pts, 6 * kf, 4 * kf, colour.stroke_width(2 * kf))))?;
        return Ok(());
    }
    // Segment by segment: plotters joins a thick polyline with mitres, which spike out of the plot
    // where short segments turn sharply (a cluster of refined trees at nearly one point).
    for w in pts.windows(2) {
        drawn(chart.draw_series(LineSeries::new(w.to_vec(), colour.stroke_width(2 * kf))))?;
    }
    // The spread over seeds: a vertical bar with caps from the smallest to the largest value.
    for (&(x, _), sp) in pts.iter().zip(&s.spread) {
        let Some((lo, hi)) = *sp else { continue };
        if lo >= hi {
            continue;
        }
        let (lo, hi) = (lg(lo, c.log_y), lg(hi, c.log_y));
        drawn(chart.draw_series(LineSeries::new([(x, lo), (x, hi)], colour.stroke_width(kf))))?;
        for y in [lo, hi] {
            let (px, py) = chart.backend_coord(&(x, y));
            drawn(full.draw(&PathElement::new(vec![(px - 4 * k, py), (px + 4 * k, py)], colour.stroke_width(kf))))?;
        }
    }
    // Point labels: alternately above and below the line, and skipped where a label of this series
    // was already drawn within a label's width (close percents such as 4% and 5% on a log axis).
    let dy = if i.is_multiple_of(2) { -16 * k } else { 4 * k };
    let mut last: Option<(i32, i32)> = None;
    let mut keep = Vec::with_capacity(pts.len());
    for &(x, y) in &pts {
        let (px, py) = chart.backend_coord(&(x, y));
        let near = last.is_some_and(|(lx, ly)| (px - lx).abs() < 30 * k && (py - ly).abs() < 14 * k);
        keep.push(!near);
        if !near {
            last = Some((px, py));
        }
    }
    drawn(chart.draw_series(pts.iter().zip(&s.points).zip(keep).map(|((&(x, y), p), show)| {
        let label = if show { p.2.clone() } else { String::new() };
        EmptyElement::at((x, y))
            + Circle::new((0, 0), 4 * kf, colour.filled())
            + Text::new(label, (6 * k, dy), ("sans-serif", 13 * k).into_font().color(&colour))
    })))?;
    Ok(())
}

/// Draws `c` on `root`; `k` scales every size in pixels (fonts, strokes, margins): 1 for the SVG, 2
/// for the PNG, which is drawn at twice the SVG's size.
fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart, k: i32) -> Result<()>
where
    DB::ErrorType: 'static,
{
    drawn(root.fill(&WHITE))?;
    // Room above the title, whose glyphs would otherwise touch the top edge.
    // `full` keeps the backend's own coordinates for what is placed by `backend_coord` (ticks, caps).
    let full = root.clone();
    let root = root.margin(8 * k, 0, 0, 0);
    let ranges = axis_ranges(c);
    let (x0, x1, y0, y1) = ranges;
    let legend = c.series.len() > 1;
    let body = if legend { draw_title_and_legend(&root, c, k)? } else { root.clone() };
    let mut builder = ChartBuilder::on(&body);
    if !legend {
        builder.caption(&c.title, ("sans-serif", 20 * k));
    }
    let mut chart = drawn(
        builder.margin(12 * k).x_label_area_size(40 * k).y_label_area_size(70 * k).build_cartesian_2d(x0..x1, y0..y1),
    )?;
    // Linear axes get plotters' ticks with short labels; log axes get their own (draw_log_ticks).
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(c.x_label).y_desc(c.y_label).x_label_formatter(&|v: &f64| short_number(*v));
    mesh.label_style(("sans-serif", 12 * k)).axis_desc_style(("sans-serif", 14 * k)).max_light_lines(4);
    mesh.y_label_formatter(&|v: &f64| short_number(*v));
    if c.log_x {
        mesh.x_labels(0).disable_x_mesh();
    }
    if c.log_y {
        mesh.y_labels(0).disable_y_mesh();
    }
    drawn(mesh.draw())?;
    draw_log_ticks(&mut chart, &full, c, ranges, k)?;
    for i in 0..c.series.len() {
        draw_one_series(&mut chart, &full, c, i, k)?;
    }
    drawn(root.present())?;
    Ok(())
}

/// The values 1, 2 and 5 times a power of ten whose logarithms lie in `[lo, hi]` (log10 units).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mut v = Vec::new();
    for k in (lo.floor() as i32)..=(hi.ceil() as i32) {
        for m in [1.0, 2.0, 5.0] {
            let t = m * 10f64.powi(k);
            if (lo..=hi).contains(&t.log10()) {
                v.push(t);
            }
        }
    }
    v
}

/// Writes `c` as `dir/name.svg` and `dir/name.png` (each via a temporary file); returns the relative names.
fn write_chart(dir: &Path, name: &str, c: &Chart) -> Result<Vec<String>> {
    let mut svg = String::new();
    draw(SVGBackend::with_string(&mut svg, (800, 560)).into_drawing_area(), c, 1)?;
    write_atomic(&dir.join(format!("{name}.svg")), svg.as_bytes())?;
    let png: PathBuf = dir.join(format!("{name}.png"));
    let tmp = tmp_path(&png);
    // PNG at 2x (1600 x 1120) for print; the SVG scales by itself.
    draw(BitMapBackend::new(&tmp, (1600, 1120)).into_drawing_area(), c, 2)?;
    std::fs::rename(&tmp, &png).with_context(|| format!("renaming {}", tmp.display()))?;
    Ok(vec![format!("plots/{name}.svg"), format!("plots/{name}.png")])
}

/// SAH cost relative to the full build against the sample percent, per mode, with the spread over seeds,
/// beside the thesis's own curves (its Figure 2 as ratios to its 100%, dashed grey): the one plot where
/// our numbers and the thesis's share a scale. None without a full build to divide by.
fn sah_ratio_chart(
    scene: &str,
    kind: &str,
    g: &[&SummaryRow],
    summary: &[SummaryRow],
    modes: &[String],
    t: &Thesis,
) -> Option<Chart<'static>> {
    let full = full_line(summary, scene, kind)?.med("sah_cost")?;
    if full <= 0.0 {
        return None;
    }
    let mut series: Vec<Series> = modes
        .iter()
        .filter_map(|m| {
            let pts: Vec<_> =
                g.iter().filter(|s| s.mode == *m).filter_map(|s| Some((s.percent, s.agg("sah_cost")?))).collect();
            (!pts.is_empty()).then(|| Series {
                name: m.clone(),
                label: format!("ours, {m}"),
                spread: pts.iter().map(|(_, a)| Some((a.min / full, a.max / full))).collect(),
                points: pts.iter().map(|(p, a)| (*p, a.median / full, format!("{p}%"))).collect(),
                reference: false,
            })
        })
        .collect();
    for (name, sah) in &t.sah_cost {
        let Some(&base) = sah.first().filter(|b| **b > 0.0) else { continue };
        let points = t.percents.iter().zip(sah).map(|(p, v)| (*p, v / base, String::new())).collect::<Vec<_>>();
        series.push(Series {
            name: format!("thesis {name}"),
            label: format!("thesis: {name}"),
            spread: vec![None; points.len()],
            points,
            reference: true,
        });
    }
    Some(Chart {
        title: format!("{} ({kind}): SAH / full build's, ours and the thesis's", scene_title(scene)),
        x_label: "sample percent (log scale)",
        y_label: "SAH cost / full build's (log scale)",
        series,
        log_x: true,
        log_y: true,
    })
}

/// One series per mode of (x, y) pairs of the named medians (x `percent`: the sample percent), each
/// point labelled by its percent, with y's spread over the seeds.
fn mode_series(g: &[&SummaryRow], modes: &[String], x: &str, y: &str) -> Vec<Series> {
    modes
        .iter()
        .map(|m| {
            let pts: Vec<(f64, &SummaryRow, Agg)> = g
                .iter()
                .filter(|s| s.mode == *m)
                .filter_map(|s| Some((if x == "percent" { s.percent } else { s.med(x)? }, *s, s.agg(y)?)))
                .collect();
            Series {
                name: m.clone(),
                label: m.clone(),
                spread: pts.iter().map(|(_, _, a)| Some((a.min, a.max))).collect(),
                points: pts.iter().map(|(xv, s, a)| (*xv, a.median, format!("{}%", s.percent))).collect(),
                reference: false,
            }
        })
        .filter(|s| !s.points.is_empty())
        .collect()
}

/// The x label of total-time axes: the stages that the total covers.
fn time_label(log_cost: bool) -> &'static str {
    if log_cost {
        "total time: sample + build + refill + refine + cost (s)"
    } else {
        "total time: sample + build + refill + cost (s)"
    }
}

/// The charts of every scene and kind: SAH cost against total time and against the percent, and total
/// time against the percent.
fn cost_and_time_charts(
    scene: &str,
    kind: &str,
    g: &[&SummaryRow],
    modes: &[String],
) -> Result<Vec<(&'static str, Chart<'static>)>> {
    let cost_vs_time = mode_series(g, modes, "total_seconds", "sah_cost");
    if cost_vs_time.is_empty() {
        bail!("no data to plot for {scene} {kind}");
    }
    // Refined SAH costs sit near the full build's, refilled ones grow as 1/p: on one chart only a log
    // scale shows both.
    let log_cost = cost_vs_time.len() > 1;
    let cost_label = if log_cost { "SAH cost (log scale)" } else { "SAH cost" };
    Ok(vec![
        (
            "cost_vs_time",
            Chart {
                title: format!("{} ({kind}): SAH cost vs total time", scene_title(scene)),
                x_label: time_label(log_cost),
                y_label: cost_label,
                series: cost_vs_time,
                log_x: false,
                log_y: log_cost,
            },
        ),
        (
            "cost_vs_percent",
            Chart {
                title: format!("{} ({kind}): SAH cost vs sample percent", scene_title(scene)),
                x_label: "sample percent (log scale)",
                y_label: cost_label,
                series: mode_series(g, modes, "percent", "sah_cost"),
                log_x: true,
                log_y: log_cost,
            },
        ),
        (
            "time_vs_percent",
            Chart {
                title: format!("{} ({kind}): total time vs sample percent", scene_title(scene)),
                x_label: "sample percent (log scale)",
                y_label: "total time (s)",
                series: mode_series(g, modes, "percent", "total_seconds"),
                log_x: true,
                log_y: false,
            },
        ),
    ])
}

/// The charts of a traced scene: measured cost against the SAH (with Pearson's r over every mode's
/// points, and per mode when there are several), and trace time against build time; none untraced.
fn ray_charts(scene: &str, g: &[&SummaryRow], modes: &[String]) -> Vec<(&'static str, Chart<'static>)> {
    let mut measured = mode_series(g, modes, "sah_cost", "measured_cost");
    if measured.is_empty() {
        return Vec::new();
    }
    let r_of = |pts: &[(f64, f64, String)]| {
        pearson(&pts.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>()).map_or("-".to_string(), |r| format!("{r:.3}"))
    };
    let every: Vec<(f64, f64, String)> = measured.iter().flat_map(|s| s.points.iter().cloned()).collect();
    let r = r_of(&every);
    if measured.len() > 1 {
        for s in &mut measured {
            s.label = format!("{} (r = {})", s.name, r_of(&s.points));
        }
    }
    let log_cost = mode_series(g, modes, "total_seconds", "sah_cost").len() > 1;
    vec![
        (
            "measured_vs_sah",
            Chart {
                title: format!("{}: measured vs SAH cost per ray (Pearson r = {r})", scene_title(scene)),
                x_label: "SAH cost (log scale)",
                y_label: "measured cost per ray: trav x nodes + isect x tests (log scale)",
                series: measured,
                log_x: true,
                log_y: true,
            },
        ),
        (
            "trace_vs_build",
            Chart {
                title: format!("{}: trace time vs build time", scene_title(scene)),
                x_label: time_label(log_cost),
                y_label: "trace time, all rays, all threads (s)",
                series: mode_series(g, modes, "total_seconds", "trace_seconds"),
                log_x: false,
                log_y: false,
            },
        ),
    ]
}

/// Draws every plot for the summary into `dir`, the thesis's curves beside ours where they share a
/// scale; returns paths relative to the output directory.
pub fn write_plots(dir: &Path, summary: &[SummaryRow], thesis: &Thesis) -> Result<Vec<String>> {
    if summary.is_empty() {
        return Ok(Vec::new());
    }
    ensure_font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let mode_names = modes(summary);
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let base = format!("{}_{kind}", slug(&scene));
        let mut charts = cost_and_time_charts(&scene, &kind, &g, &mode_names)?;
        if let Some(c) = sah_ratio_chart(&scene, &kind, &g, summary, &mode_names, thesis) {
            charts.push(("sah_ratio_vs_percent", c));
        }
        charts.extend(ray_charts(&scene, &g, &mode_names));
        for (suffix, c) in &charts {
            files.extend(write_chart(dir, &format!("{base}_{suffix}"), c)?);
        }
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_ticks_are_one_two_five_times_powers_of_ten() {
        let t = log_ticks(0.0, 2.0);
        assert_eq!(t, vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]);
        assert_eq!(log_ticks(1.1, 1.5), vec![20.0]);
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(short_number(200000.0), "200k");
        assert_eq!(short_number(1_500_000.0), "1.5M");
        assert_eq!(short_number(12.0), "12");
        assert_eq!(short_number(0.25), "0.25");
        assert_eq!(short_number(2.5), "2.5");
        assert_eq!(short_number(350.0), "350");
        assert_eq!(short_number(0.0025), "0.0025");
        assert_eq!(short_number(0.003), "0.003");
    }
}
