//! The experiment's plots (plotters, SVG and PNG): per scene and kind, SAH cost against total time with
//! each point labelled by its percent (the thesis's Figures 9-12), SAH cost and time against percent; for
//! traced triangle trees, measured cost against SAH cost (with Pearson's r) and trace time against build time.
//! Each mode (refill, refine) is one series, in its own colour, named in the legend.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{SummaryRow, groups, modes, pearson, slug};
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

/// One mode's points, joined by a line in the order given; `label` is its legend text.
struct Series {
    name: String,
    label: String,
    points: Vec<(f64, f64, String)>,
}

/// Line and marker colours per series: refill blue, refine orange, then more (colour-blind safe, Okabe-Ito).
const SERIES_COLOURS: [RGBColor; 4] =
    [RGBColor(0, 114, 178), RGBColor(230, 120, 0), RGBColor(0, 158, 115), RGBColor(204, 121, 167)];

/// Colour of the series named `name` at position `i`: fixed for the two modes, so every plot agrees.
fn series_colour(name: &str, i: usize) -> RGBColor {
    match name {
        "refill" => SERIES_COLOURS[0],
        "refine" => SERIES_COLOURS[1],
        _ => SERIES_COLOURS[(i + 2) % SERIES_COLOURS.len()],
    }
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let all = || c.series.iter().flat_map(|s| &s.points);
    let (mut x0, mut x1) = all().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (mut y0, mut y1) = all().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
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
    (x0, x1) = pad(x0, x1);
    (y0, y1) = pad(y0, y1);
    // Several series: a legend strip under the title, outside the plotting area, so it hides no point.
    let legend = c.series.len() > 1;
    let body = if legend {
        let titled = root.titled(&c.title, ("sans-serif", 20)).map_err(|e| anyhow!("{e:?}"))?;
        let (strip, body) = titled.split_vertically(30);
        let entry = c.series.iter().map(|s| 60 + 9 * s.label.len() as i32).max().unwrap_or(130);
        let mut x = (strip.dim_in_pixel().0 as i32 - entry * c.series.len() as i32) / 2;
        for (i, s) in c.series.iter().enumerate() {
            let colour = series_colour(&s.name, i);
            strip
                .draw(&PathElement::new(vec![(x, 15), (x + 28, 15)], colour.stroke_width(3)))
                .map_err(|e| anyhow!("{e:?}"))?;
            strip.draw(&Circle::new((x + 14, 15), 4, colour.filled())).map_err(|e| anyhow!("{e:?}"))?;
            strip
                .draw(&Text::new(s.label.clone(), (x + 36, 6), ("sans-serif", 16).into_font()))
                .map_err(|e| anyhow!("{e:?}"))?;
            x += entry;
        }
        body
    } else {
        root.clone()
    };
    let mut builder = ChartBuilder::on(&body);
    if !legend {
        builder.caption(&c.title, ("sans-serif", 20));
    }
    let mut chart = builder
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e:?}"))?;
    // Linear axes get plotters' ticks with short labels; log axes get ticks at 1, 2 and 5 times the
    // powers of ten, drawn below (plotters would space them evenly in the exponent: 1.58, 2.51, ...).
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(c.x_label).y_desc(c.y_label).x_label_formatter(&|v: &f64| short_number(*v));
    mesh.y_label_formatter(&|v: &f64| short_number(*v));
    if c.log_x {
        mesh.x_labels(0).disable_x_mesh();
    }
    if c.log_y {
        mesh.y_labels(0).disable_y_mesh();
    }
    mesh.draw().map_err(|e| anyhow!("{e:?}"))?;
    let grid = RGBColor(225, 225, 225);
    let font = ("sans-serif", 13).into_font();
    if c.log_x {
        for v in log_ticks(x0, x1) {
            let x = v.log10();
            chart.draw_series(LineSeries::new([(x, y0), (x, y1)], grid)).map_err(|e| anyhow!("{e:?}"))?;
            let (px, py) = chart.backend_coord(&(x, y0));
            let label = short_number(v);
            let at = (px - 3 * label.len() as i32, py + 6);
            root.draw(&Text::new(label, at, font.clone())).map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    if c.log_y {
        for v in log_ticks(y0, y1) {
            let y = v.log10();
            chart.draw_series(LineSeries::new([(x0, y), (x1, y)], grid)).map_err(|e| anyhow!("{e:?}"))?;
            let (px, py) = chart.backend_coord(&(x0, y));
            let label = short_number(v);
            let at = (px - 8 - 7 * label.len() as i32, py - 6);
            root.draw(&Text::new(label, at, font.clone())).map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    let lg = |v: f64, on: bool| if on { v.max(1e-9).log10() } else { v };
    for (i, s) in c.series.iter().enumerate() {
        let colour = series_colour(&s.name, i);
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (lg(p.0, c.log_x), lg(p.1, c.log_y))).collect();
        chart.draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2))).map_err(|e| anyhow!("{e:?}"))?;
        // Labels above the line for the first series, below it for the second, so two modes at the same
        // percent do not print over each other.
        let dy = if i % 2 == 0 { -16 } else { 4 };
        chart
            .draw_series(pts.iter().zip(&s.points).map(|(&(x, y), p)| {
                EmptyElement::at((x, y))
                    + Circle::new((0, 0), 4, colour.filled())
                    + Text::new(p.2.clone(), (6, dy), ("sans-serif", 13).into_font().color(&colour))
            }))
            .map_err(|e| anyhow!("{e:?}"))?;
    }
    root.present().map_err(|e| anyhow!("{e:?}"))?;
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

/// A tick label without noise: `200k`, `1.5M`, `12`, `0.25`, `0.0025`.
fn short_number(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
    };
    let a = v.abs();
    if a >= 1e6 {
        trim(format!("{:.1}", v / 1e6)) + "M"
    } else if a >= 1e4 {
        trim(format!("{:.1}", v / 1e3)) + "k"
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        trim(format!("{v:.2}"))
    } else if a == 0.0 {
        "0".into()
    } else {
        // Two significant digits, so that close ticks (0.0025, 0.003) stay distinct.
        let decimals = (1 - a.log10().floor() as i32).max(0) as usize;
        trim(format!("{v:.decimals$}"))
    }
}

/// Writes `c` as `dir/name.svg` and `dir/name.png` (each via a temporary file); returns the relative names.
fn write_chart(dir: &Path, name: &str, c: &Chart) -> Result<Vec<String>> {
    let mut svg = String::new();
    draw(SVGBackend::with_string(&mut svg, (800, 560)).into_drawing_area(), c)?;
    write_atomic(&dir.join(format!("{name}.svg")), svg.as_bytes())?;
    let png: PathBuf = dir.join(format!("{name}.png"));
    let tmp = tmp_path(&png);
    draw(BitMapBackend::new(&tmp, (800, 560)).into_drawing_area(), c)?;
    std::fs::rename(&tmp, &png).with_context(|| format!("renaming {}", tmp.display()))?;
    Ok(vec![format!("plots/{name}.svg"), format!("plots/{name}.png")])
}

/// Draws every plot for the summary into `dir`; returns paths relative to the output directory.
pub fn write_plots(dir: &Path, summary: &[SummaryRow]) -> Result<Vec<String>> {
    if summary.is_empty() {
        return Ok(Vec::new());
    }
    ensure_font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let mode_names = modes(summary);
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        // One series per mode of (x, y) pairs of the named medians, each point labelled by its percent.
        let pair = |x: &str, y: &str| -> Vec<Series> {
            mode_names
                .iter()
                .map(|m| Series {
                    name: m.clone(),
                    label: m.clone(),
                    points: g
                        .iter()
                        .filter(|s| s.mode == *m)
                        .filter_map(|s| {
                            let xv = if x == "percent" { s.percent } else { s.med(x)? };
                            Some((xv, s.med(y)?, format!("{}%", s.percent)))
                        })
                        .collect(),
                })
                .filter(|s| !s.points.is_empty())
                .collect()
        };
        let pick = |m: &str| pair("percent", m);
        let base = format!("{}_{kind}", slug(&scene));
        let cost_vs_time = pair("total_seconds", "sah_cost");
        if cost_vs_time.is_empty() {
            bail!("no data to plot for {scene} {kind}");
        }
        // Refined SAH costs sit near the full build's, refilled ones grow as 1/p: on one chart only a log
        // scale shows both.
        let log_cost = cost_vs_time.len() > 1;
        let cost_label = if log_cost { "SAH cost (log scale)" } else { "SAH cost" };
        let time_label = if log_cost {
            "total time: sample + build + refill + refine + cost (s)"
        } else {
            "total time: sample + build + refill + cost (s)"
        };
        let charts = [
            (
                "cost_vs_time",
                Chart {
                    title: format!("{scene} ({kind}): SAH cost vs total time"),
                    x_label: time_label,
                    y_label: cost_label,
                    series: cost_vs_time,
                    log_x: false,
                    log_y: log_cost,
                },
            ),
            (
                "cost_vs_percent",
                Chart {
                    title: format!("{scene} ({kind}): SAH cost vs sample percent"),
                    x_label: "sample percent (log scale)",
                    y_label: cost_label,
                    series: pick("sah_cost"),
                    log_x: true,
                    log_y: log_cost,
                },
            ),
            (
                "time_vs_percent",
                Chart {
                    title: format!("{scene} ({kind}): total time vs sample percent"),
                    x_label: "sample percent (log scale)",
                    y_label: "total time (s)",
                    series: pick("total_seconds"),
                    log_x: true,
                    log_y: false,
                },
            ),
        ];
        for (suffix, c) in &charts {
            files.extend(write_chart(dir, &format!("{base}_{suffix}"), c)?);
        }
        let mut measured = pair("sah_cost", "measured_cost");
        if measured.is_empty() {
            continue;
        }
        // Pearson's r over every mode's points together, and per mode when there are several.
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
        let ray_charts = [
            (
                "measured_vs_sah",
                Chart {
                    title: format!("{scene}: measured vs SAH cost per ray (Pearson r = {r})"),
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
                    title: format!("{scene}: trace time vs build time"),
                    x_label: time_label,
                    y_label: "trace time, all rays, all threads (s)",
                    series: pair("total_seconds", "trace_seconds"),
                    log_x: false,
                    log_y: false,
                },
            ),
        ];
        for (suffix, c) in &ray_charts {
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
