//! A small renderer for looking at scenes and trees: primary rays from a pinhole camera, one shadow
//! ray per hit toward a point light (and optionally one diffuse bounce), Lambert shading, rows traced in
//! parallel. The heatmap mode shows the traversal cost per pixel instead of the surface.

use std::path::Path;

use anyhow::{Context, Result};
use glam::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use rayon::prelude::*;

use super::StandardView;
use super::rays::{bounce_ray, facing_normal};
use crate::output::write_atomic;
use kdsample::Accelerator;
use kdsample::geometry::Ray;
use kdsample::kdtree::traverse::RayCounters;

/// What a pixel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Shade {
    /// Lambert shading with shadows from the point light.
    Diffuse,
    /// The geometric normal (turned toward the eye) as a colour.
    Normals,
    /// Nodes visited plus triangles tested by the pixel's rays, through a colour map.
    Heatmap,
}

/// Where a heatmap's legend bar (colour scale and its counts) goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Legend {
    /// Over the image's bottom rows: the image keeps the requested size.
    Inside,
    /// Under the image, [`LEGEND_ROWS`] rows taller than requested.
    Below,
    /// No legend.
    None,
}

/// Render settings besides the view.
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    pub shade: Shade,
    /// Diffuse bounce rays per hit (0 or 1).
    pub bounces: u32,
    /// Seed of the bounce directions.
    pub seed: u64,
    /// Top of the heatmap's scale; `None`: the image's largest per-pixel count. Give two images the
    /// same value to compare them on one scale.
    pub heat_scale: Option<u64>,
    /// Map counts through log(1 + count), so that a cheap and a costly tree both show structure on
    /// one scale; the legend then marks the powers of ten.
    pub heat_log: bool,
    /// Where a heatmap's legend goes.
    pub legend: Legend,
}

/// A rendered image: RGB rows (top first) and, per pixel, the traversal count of its rays.
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
    /// Nodes visited + triangles tested per pixel (primary, shadow and bounce rays).
    pub counts: Vec<u64>,
    /// The largest per-pixel count.
    pub heat_max: u64,
    /// The count at the top of the heatmap's scale (the legend's maximum).
    pub heat_scale: u64,
}

const BACKGROUND: Vec3 = Vec3::new(0.08, 0.09, 0.11);
const ALBEDO: Vec3 = Vec3::new(0.85, 0.78, 0.66);
/// Rows of the legend bar under a heatmap.
pub const LEGEND_ROWS: u32 = 24;

/// Radiance along `ray` and its rays' traversal count; `depth` bounces remain.
fn trace<A: Accelerator>(
    accel: &A,
    tris: &[[Vec3; 3]],
    view: &StandardView,
    ray: &Ray,
    depth: u32,
    rng: &mut Pcg64,
    c: &mut RayCounters,
) -> (Vec3, Vec3) {
    let Some(hit) = accel.closest_hit(ray, c) else { return (BACKGROUND, Vec3::ZERO) };
    let n = facing_normal(&tris[hit.prim as usize], ray.dir);
    let shadow = view.shadow_ray(ray, hit.t, n);
    let lit = !accel.any_hit(&shadow, c);
    let direct = if lit { n.dot(shadow.dir).max(0.0) } else { 0.0 };
    let mut radiance = ALBEDO * (0.15 + 0.85 * direct);
    if depth > 0 {
        let bounce_ray = bounce_ray(ray, hit.t, n, view.diag, rng);
        let (bounce, _) = trace(accel, tris, view, &bounce_ray, depth - 1, rng, c);
        if bounce != BACKGROUND {
            radiance += ALBEDO * bounce * 0.5;
        }
    }
    (radiance, n)
}

/// Renders `view` with `opts`. Heatmaps get a legend bar of [`LEGEND_ROWS`] rows where
/// `opts.legend` puts it.
pub fn render<A: Accelerator>(accel: &A, tris: &[[Vec3; 3]], view: &StandardView, opts: &RenderOptions) -> Image {
    render_with(accel, tris, view, opts, &|_| {})
}

/// As [`render`], calling `rows_done(n)` as rows are finished (for progress).
pub fn render_with<A: Accelerator>(
    accel: &A,
    tris: &[[Vec3; 3]],
    view: &StandardView,
    opts: &RenderOptions,
    rows_done: &(dyn Fn(u64) + Sync),
) -> Image {
    let (w, h) = (view.width as usize, view.height as usize);
    let mut colour = vec![Vec3::ZERO; w * h];
    let mut counts = vec![0u64; w * h];
    colour.par_chunks_mut(w).zip(counts.par_chunks_mut(w)).enumerate().for_each(|(y, (crow, nrow))| {
        let mut rng = Pcg64::seed_from_u64(opts.seed ^ (y as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        for x in 0..w {
            let mut c = RayCounters::default();
            let ray = view.primary_ray(x as u32, y as u32);
            let (radiance, n) = trace(accel, tris, view, &ray, opts.bounces, &mut rng, &mut c);
            crow[x] = match opts.shade {
                Shade::Normals if n != Vec3::ZERO => n * 0.5 + 0.5,
                _ => radiance,
            };
            nrow[x] = c.nodes + c.tests;
        }
        rows_done(1);
    });
    let heat_max = counts.iter().copied().max().unwrap_or(0);
    let heat_scale = opts.heat_scale.unwrap_or(heat_max).max(1);
    let mut rgb: Vec<u8> = Vec::with_capacity(w * h * 3);
    for (i, c) in colour.iter().enumerate() {
        let px = match opts.shade {
            Shade::Heatmap => turbo(heat_fraction(counts[i], heat_scale, opts.heat_log)),
            Shade::Diffuse => gamma(*c),
            Shade::Normals => to_u8(*c),
        };
        rgb.extend_from_slice(&px);
    }
    let mut height = view.height;
    if opts.shade == Shade::Heatmap && opts.legend != Legend::None {
        let mut bar = Vec::new();
        legend(&mut bar, view.width, heat_scale, opts.heat_log);
        if opts.legend == Legend::Below {
            rgb.extend_from_slice(&bar);
            height += LEGEND_ROWS;
        } else {
            // The bar's last rows over the image's last rows (all of it once the image is tall enough).
            let n = bar.len().min(rgb.len());
            let at = rgb.len() - n;
            rgb[at..].copy_from_slice(&bar[bar.len() - n..]);
        }
    }
    Image { width: view.width, height, rgb, counts, heat_max, heat_scale }
}

fn to_u8(c: Vec3) -> [u8; 3] {
    c.to_array().map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}

fn gamma(c: Vec3) -> [u8; 3] {
    to_u8(Vec3::from_array(c.to_array().map(|v| v.clamp(0.0, 1.0).powf(1.0 / 2.2))))
}

/// Google's Turbo colour map (polynomial approximation by Ruofei Du), `x` in [0, 1].
#[allow(clippy::excessive_precision)] // the published coefficients, kept as published
pub fn turbo(x: f32) -> [u8; 3] {
    let x = x.clamp(0.0, 1.0);
    let poly = |c: [f32; 6]| c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))));
    let r = poly([0.13572138, 4.6153926, -42.66032258, 132.13108234, -152.94239396, 59.28637943]);
    let g = poly([0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604]);
    let b = poly([0.1066733, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973]);
    to_u8(Vec3::new(r, g, b))
}

/// Where `count` falls on a scale topped by `scale`, linear or logarithmic, in [0, 1].
fn heat_fraction(count: u64, scale: u64, log: bool) -> f32 {
    let scale = scale.max(1);
    let f = if log { ((1 + count) as f64).ln() / ((1 + scale) as f64).ln() } else { count as f64 / scale as f64 };
    f.clamp(0.0, 1.0) as f32
}

/// Appends a legend: the colour bar from 0 to `max`, labelled with both numbers (and, on a log scale,
/// the powers of ten between them).
fn legend(rgb: &mut Vec<u8>, width: u32, max: u64, log: bool) {
    let w = width as usize;
    // Digits twice as large on pictures of 384 pixels and more; the strip stays LEGEND_ROWS high.
    let k = if w >= 384 { 2 } else { 1 };
    let (bar, text_y) = if k == 2 { (2..12, 13) } else { (4..14, 16) };
    let mut rows = vec![[20u8, 20, 24]; w * LEGEND_ROWS as usize];
    for y in bar {
        for x in 0..w {
            rows[y * w + x] = turbo(x as f32 / (w.max(2) - 1) as f32);
        }
    }
    draw_text(&mut rows, w, 2, text_y, "0", k);
    let label = max.to_string();
    let right = w.saturating_sub(2 + label.len() * 4 * k);
    draw_text(&mut rows, w, right, text_y, &label, k);
    if log {
        let mut p = 10u64;
        while p < max {
            let x = (heat_fraction(p, max, true) * (w.max(2) - 1) as f32) as usize;
            let text = p.to_string();
            if x > 8 * k && x + text.len() * 4 * k + 4 * k < right {
                for y in 2..text_y {
                    rows[y * w + x] = [255, 255, 255];
                }
                draw_text(&mut rows, w, x.saturating_sub(text.len() * 2 * k), text_y, &text, k);
            }
            p = p.saturating_mul(10);
        }
    }
    for px in rows {
        rgb.extend_from_slice(&px);
    }
}

/// Draws decimal digits in a 3x5 pixel font at (x, y), each font pixel `k` x `k` image pixels.
fn draw_text(rows: &mut [[u8; 3]], w: usize, x: usize, y: usize, text: &str, k: usize) {
    const DIGITS: [[u8; 5]; 10] = [
        [7, 5, 5, 5, 7],
        [2, 6, 2, 2, 7],
        [7, 1, 7, 4, 7],
        [7, 1, 7, 1, 7],
        [5, 5, 7, 1, 1],
        [7, 4, 7, 1, 7],
        [7, 4, 7, 5, 7],
        [7, 1, 1, 1, 1],
        [7, 5, 7, 5, 7],
        [7, 5, 7, 1, 7],
    ];
    for (i, ch) in text.bytes().enumerate() {
        let Some(glyph) = ch.checked_sub(b'0').and_then(|d| DIGITS.get(d as usize)) else { continue };
        for (dy, bits) in glyph.iter().enumerate() {
            for dx in 0..3 {
                if bits & (4 >> dx) == 0 {
                    continue;
                }
                for (sx, sy) in (0..k).flat_map(|a| (0..k).map(move |b| (a, b))) {
                    let (px, py) = (x + (i * 4 + dx) * k + sx, y + dy * k + sy);
                    if px < w && py * w + px < rows.len() {
                        rows[py * w + px] = [255, 255, 255];
                    }
                }
            }
        }
    }
}

/// Writes an RGB image as PNG, via a temporary file renamed into place (never half-written).
/// Image formats `render` writes, chosen by the output's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Jpeg,
}

impl ImageFormat {
    /// The format `path`'s extension names (`.png`, `.jpg`, `.jpeg`, any case), or an error that
    /// names the file and the extensions known.
    pub fn of(path: &Path) -> Result<ImageFormat> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(ImageFormat::Png),
            Some("jpg" | "jpeg") => Ok(ImageFormat::Jpeg),
            _ => anyhow::bail!(
                "{}: unknown image format {} (use .png, .jpg or .jpeg)",
                path.display(),
                ext.map_or("(no extension)".to_string(), |e| format!("'.{e}'"))
            ),
        }
    }
}

/// Writes an RGB image in the format its extension names (see [`ImageFormat::of`]), whole.
pub fn write_image(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    match ImageFormat::of(path)? {
        ImageFormat::Png => write_png(path, width, height, rgb),
        ImageFormat::Jpeg => {
            let mut bytes = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 92)
                .encode(rgb, width, height, image::ColorType::Rgb8)
                .with_context(|| format!("{}: cannot encode", path.display()))?;
            write_atomic(path, &bytes)
        }
    }
}

/// Writes an RGB image as PNG, whole.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().with_context(|| format!("{}: cannot encode", path.display()))?;
        writer.write_image_data(rgb).with_context(|| format!("{}: cannot encode", path.display()))?;
    }
    write_atomic(path, &bytes)
}
