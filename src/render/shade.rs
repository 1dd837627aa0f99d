//! A small renderer for looking at scenes and trees: primary rays from a pinhole camera, one shadow
//! ray per hit toward a point light, Lambert shading, tiles traced in parallel.

use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use glam::Vec3;
use rayon::prelude::*;

use super::StandardView;
use crate::geometry::triangle_normal;
use crate::kdtree::TriangleAccel;
use crate::kdtree::traverse::NoCounters;

/// Renders `view` as 8-bit RGB rows, top row first.
pub fn render_diffuse(accel: &TriangleAccel, tris: &[[Vec3; 3]], view: &StandardView) -> Vec<u8> {
    let (w, h) = (view.width as usize, view.height as usize);
    let mut rgb = vec![0u8; w * h * 3];
    rgb.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
        for x in 0..w {
            let ray = view.primary_ray(x as u32, y as u32);
            let c = match accel.closest_hit(&ray, &mut NoCounters) {
                None => Vec3::new(0.08, 0.09, 0.11),
                Some(hit) => {
                    let [a, b, c] = tris[hit.prim as usize];
                    let n = triangle_normal(a, b, c);
                    let n = if n.dot(ray.dir) > 0.0 { -n } else { n };
                    let shadow = view.shadow_ray(&ray, hit.t, n);
                    let lit = !accel.any_hit(&shadow, &mut NoCounters);
                    let diffuse = if lit { n.dot(shadow.dir).max(0.0) } else { 0.0 };
                    Vec3::new(0.85, 0.78, 0.66) * (0.15 + 0.85 * diffuse)
                }
            };
            let px = &mut row[x * 3..x * 3 + 3];
            for (k, v) in c.to_array().iter().enumerate() {
                // sRGB-ish gamma 2.2.
                px[k] = (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0 + 0.5) as u8;
            }
        }
    });
    rgb
}

/// Writes an RGB image as PNG, via a temporary file renamed into place (never half-written).
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    let tmp = path.with_extension("png.tmp");
    {
        let file = std::fs::File::create(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
        let mut enc = png::Encoder::new(BufWriter::new(file), width, height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().with_context(|| format!("{}: cannot write", tmp.display()))?;
        writer.write_image_data(rgb).with_context(|| format!("{}: cannot write", tmp.display()))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(())
}
