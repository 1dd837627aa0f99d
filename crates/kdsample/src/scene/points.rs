//! Point cloud text (`.xyz`, `.pts`, `.txt`): one point per line as `x y z`, separated by spaces, tabs
//! or commas; extra columns (intensity, colour, normal) ignored; `#` starts a comment; a first line
//! holding a single count (Leica `.pts`) is skipped.
use std::io::BufRead;
use std::path::Path;

use glam::Vec3;

use super::{Location, Mesh, SceneError, quote};

/// Reads a point cloud: positions only, no triangles.
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let mut mesh = Mesh::default();
    let mut line = Vec::new();
    let mut lineno = 0usize;
    let mut seen_data = false;
    loop {
        line.clear();
        lineno += 1;
        match reader.read_until(b'\n', &mut line) {
            Ok(0) => break,
            Ok(_) => {}
            Err(err) => return Err(SceneError::Io { path: path.into(), err }),
        }
        let err = |msg: String| SceneError::Parse { path: path.into(), loc: Location::Line(lineno), msg };
        let text = std::str::from_utf8(&line).map_err(|_| err("invalid UTF-8 (not a text point file?)".into()))?;
        let text = text.split_once('#').map_or(text, |(t, _)| t);
        let mut words = text.split(|c: char| c.is_ascii_whitespace() || c == ',').filter(|w| !w.is_empty());
        let Some(first) = words.next() else { continue };
        let mut p = [0f32; 3];
        let mut n = 0;
        for (dst, w) in p.iter_mut().zip(std::iter::once(first).chain(&mut words)) {
            *dst = w.parse().map_err(|_| err(format!("malformed coordinate '{}'", quote(w))))?;
            n += 1;
        }
        if n < 3 {
            // A lone count on the first data line is the .pts header.
            if n == 1 && !seen_data && first.parse::<u64>().is_ok() {
                seen_data = true;
                continue;
            }
            return Err(err(format!("point has {n} numbers (expected x y z)")));
        }
        seen_data = true;
        let p = Vec3::from_array(p);
        if !p.is_finite() {
            return Err(SceneError::NonFinite { path: path.into(), loc: Location::Line(lineno) });
        }
        mesh.positions.push(p);
    }
    if mesh.positions.is_empty() {
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg: "no points".into() });
    }
    Ok(mesh)
}
