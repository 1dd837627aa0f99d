//! The experiment's plots (plotters, SVG and PNG): per scene and kind, SAH cost against total time with
//! each point labelled by its percent (the thesis's Figures 9-12), SAH cost and time against percent; for
//! traced triangle trees, measured cost against SAH cost (with Pearson's r) and trace time against build time.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::report::{SummaryRow, groups, pearson, slug};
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

/// One series of (x, y, label) points.
struct Chart<'a> {
    title: String,
    x_label: &'a str,
    y_label: &'a str,
    points: Vec<(f64, f64, String)>,
    log_x: bool,
    log_y: bool,
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let (mut x0, mut x1) = c.points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (mut y0, mut y1) = c.points.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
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
    let mut chart = ChartBuilder::on(&root)
        .caption(&c.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e:?}"))?;
    let log_x = c.log_x;
    let xfmt =
        move |v: &f64| if log_x { format!("{}", (10f64.powf(*v) * 100.0).round() / 100.0) } else { format!("{v:.3}") };
    let yfmt = |v: &f64| format!("{:.0}", 10f64.powf(*v));
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(c.x_label).y_desc(c.y_label).x_label_formatter(&xfmt);
    if c.log_y {
        mesh.y_label_formatter(&yfmt);
    }
    mesh.draw().map_err(|e| anyhow!("{e:?}"))?;
    let lg = |v: f64, on: bool| if on { v.max(1e-9).log10() } else { v };
    let pts: Vec<(f64, f64)> = c.points.iter().map(|p| (lg(p.0, c.log_x), lg(p.1, c.log_y))).collect();
    chart.draw_series(LineSeries::new(pts.clone(), BLUE.stroke_width(2))).map_err(|e| anyhow!("{e:?}"))?;
    chart
        .draw_series(pts.iter().zip(&c.points).map(|(&(x, y), p)| {
            EmptyElement::at((x, y))
                + Circle::new((0, 0), 4, RED.filled())
                + Text::new(p.2.clone(), (6, -14), ("sans-serif", 14).into_font())
        }))
        .map_err(|e| anyhow!("{e:?}"))?;
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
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
    for (scene, kind) in groups(summary) {
        let g: Vec<&SummaryRow> = summary.iter().filter(|s| s.scene == scene && s.kind == kind).collect();
        let pick = |m: &str| -> Vec<(f64, f64, String)> {
            g.iter().filter_map(|s| Some((s.percent, s.med(m)?, format!("{}%", s.percent)))).collect()
        };
        let base = format!("{}_{kind}", slug(&scene));
        let cost_vs_time: Vec<(f64, f64, String)> = g
            .iter()
            .filter_map(|s| Some((s.med("total_seconds")?, s.med("sah_cost")?, format!("{}%", s.percent))))
            .collect();
        if cost_vs_time.is_empty() {
            bail!("no data to plot for {scene} {kind}");
        }
        let charts = [
            (
                "cost_vs_time",
                Chart {
                    title: format!("{scene} ({kind}): SAH cost vs total time"),
                    x_label: "total time: sample + build + refill + cost (s)",
                    y_label: "SAH cost",
                    points: cost_vs_time,
                    log_x: false,
                    log_y: false,
                },
            ),
            (
                "cost_vs_percent",
                Chart {
                    title: format!("{scene} ({kind}): SAH cost vs sample percent"),
                    x_label: "sample percent (log scale)",
                    y_label: "SAH cost",
                    points: pick("sah_cost"),
                    log_x: true,
                    log_y: false,
                },
            ),
            (
                "time_vs_percent",
                Chart {
                    title: format!("{scene} ({kind}): total time vs sample percent"),
                    x_label: "sample percent (log scale)",
                    y_label: "total time (s)",
                    points: pick("total_seconds"),
                    log_x: true,
                    log_y: false,
                },
            ),
        ];
        for (suffix, c) in &charts {
            files.extend(write_chart(dir, &format!("{base}_{suffix}"), c)?);
        }
        let pair = |x: &str, y: &str| -> Vec<(f64, f64, String)> {
            g.iter().filter_map(|s| Some((s.med(x)?, s.med(y)?, format!("{}%", s.percent)))).collect()
        };
        let measured = pair("sah_cost", "measured_cost");
        if measured.is_empty() {
            continue;
        }
        let r = pearson(&measured.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>());
        let r = r.map_or("-".to_string(), |r| format!("{r:.3}"));
        let ray_charts = [
            (
                "measured_vs_sah",
                Chart {
                    title: format!("{scene}: measured vs SAH cost per ray (Pearson r = {r})"),
                    x_label: "SAH cost (log scale)",
                    y_label: "measured cost per ray: trav x nodes + isect x tests (log scale)",
                    points: measured,
                    log_x: true,
                    log_y: true,
                },
            ),
            (
                "trace_vs_build",
                Chart {
                    title: format!("{scene}: trace time vs build time"),
                    x_label: "total build time: sample + build + refill + cost (s)",
                    y_label: "trace time, all rays, all threads (s)",
                    points: pair("total_seconds", "trace_seconds"),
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
