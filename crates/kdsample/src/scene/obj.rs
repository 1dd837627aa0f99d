//! Wavefront OBJ via tobj. tobj's errors carry no line number and it overflows (panics in debug) on some
//! bad normal indices, so a small line-numbered validator checks the text first; tobj then builds the mesh.
//! Faces that refer to missing texture coordinates or normals keep their positions: those references are
//! dropped (with one warning) before tobj sees the text.
use std::io::{BufRead, Cursor, Read};
use std::path::Path;

use glam::Vec3;

use super::{Location, Mesh, SceneError, quote, warn};

/// Reads an OBJ file: all groups and objects merged into one mesh, polygons fan-triangulated.
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).map_err(|err| SceneError::Io { path: path.to_path_buf(), err })?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let line = 1 + e.as_bytes()[..e.utf8_error().valid_up_to()].iter().filter(|&&b| b == b'\n').count();
        parse_error(path, line, "invalid UTF-8 (not a text OBJ file?)".into())
    })?;
    let Checked { dangling, nameless } = validate(path, &text)?;
    let text = if nameless.is_empty() {
        text
    } else {
        let lines: Vec<String> = nameless.iter().take(3).map(|l| l.to_string()).collect();
        let more = if nameless.len() > 3 { ", ..." } else { "" };
        warn(path, &format!("usemtl without a material name ignored (line {}{more})", lines.join(", ")));
        blank_lines(&text, &nameless)
    };
    let text = if dangling > 0 {
        warn(
            path,
            &format!(
                "{dangling} face corner(s) refer to missing texture coordinates or normals; their positions are kept"
            ),
        );
        drop_dangling(&text)
    } else {
        text
    };

    // The `..` covers tobj's feature-gated options (merging, reordering), off by default.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // Materials are irrelevant here: a missing or broken .mtl must not fail the load.
    let (models, _materials) =
        tobj::load_obj_buf(&mut Cursor::new(text.as_bytes()), &options, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|e| SceneError::Parse { path: path.into(), loc: Location::None, msg: format!("OBJ: {e}") })?;

    let mut mesh = Mesh::default();
    for model in &models {
        // With `single_index: false` every model has its own compacted positions, indexed from 0.
        let base = mesh.positions.len();
        mesh.positions.extend(model.mesh.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
        let too_many = || SceneError::Parse { path: path.into(), loc: Location::None, msg: "too many vertices".into() };
        for t in model.mesh.indices.chunks_exact(3) {
            let mut tri = [0u32; 3];
            for (dst, &i) in tri.iter_mut().zip(t) {
                *dst = u32::try_from(base + i as usize).map_err(|_| too_many())?;
            }
            mesh.triangles.push(tri);
        }
    }
    if mesh.triangles.is_empty() {
        // Vertices without faces: a point cloud (the caller decides whether that will do).
        mesh.positions = vertex_positions(&text);
        if mesh.positions.is_empty() {
            return Err(SceneError::NoFaces { path: path.into() });
        }
    }
    Ok(mesh)
}

fn parse_error(path: &Path, line: usize, msg: String) -> SceneError {
    SceneError::Parse { path: path.into(), loc: Location::Line(line), msg }
}

/// Rewrites the face and line records whose corners refer to missing `vt`/`vn` data to positions only.
fn drop_dangling(text: &str) -> String {
    let (mut nvt, mut nvn) = (0usize, 0usize);
    let mut out = String::with_capacity(text.len());
    for line in text.split_inclusive('\n') {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("vt") => nvt += 1,
            Some("vn") => nvn += 1,
            Some(kind @ ("f" | "l")) => {
                let dangling = words.clone().any(|w| {
                    let mut parts = w.split('/').skip(1);
                    let ok =
                        |s: Option<&str>, n| s.is_none_or(|s| s.is_empty() || s.parse().is_ok_and(|i| in_range(i, n)));
                    !(ok(parts.next(), nvt) && ok(parts.next(), nvn))
                });
                if dangling {
                    out.push_str(kind);
                    for w in words {
                        out.push(' ');
                        out.push_str(w.split('/').next().unwrap_or(w));
                    }
                    out.push('\n');
                    continue;
                }
            }
            _ => {}
        }
        out.push_str(line);
    }
    out
}

/// Checks every line tobj would act on, so that bad numbers, bad indices and non-finite coordinates
/// are reported with their line. A little stricter than tobj: indices must refer to earlier data, and
/// vertex colours must be on all vertices or none. Returns the number of face corners whose texture
/// coordinate or normal index refers to nothing (lenient: their positions are kept).
fn validate(path: &Path, text: &str) -> Result<Checked, SceneError> {
    let mut dangling = 0usize;
    let mut nameless = Vec::new();
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    let mut colours: Option<bool> = None;
    for (lineno, line) in text.lines().enumerate() {
        let lineno = lineno + 1;
        let err = |msg: String| parse_error(path, lineno, msg);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut nums = [""; 7];
                let mut len = 0;
                for (dst, w) in nums.iter_mut().zip(&mut words) {
                    *dst = w;
                    len += 1;
                }
                let nums = &nums[..len];
                if !matches!(len, 3 | 4 | 6) {
                    let len = len + words.count();
                    return Err(err(format!("vertex has {len} numbers (expected x y z [w] or x y z r g b)")));
                }
                let mut p = [0f32; 3];
                for (dst, s) in p.iter_mut().zip(nums) {
                    *dst = s.parse().map_err(|_| err(format!("malformed vertex coordinate '{}'", quote(s))))?;
                }
                // tobj keeps colours in a separate array that only lines up if every vertex has one or none does.
                let coloured = len == 6;
                for s in &nums[3..] {
                    if coloured {
                        s.parse::<f32>().map_err(|_| err(format!("malformed vertex colour '{}'", quote(s))))?;
                    }
                }
                if *colours.get_or_insert(coloured) != coloured {
                    return Err(err("vertex colours must be given for all vertices or none".into()));
                }
                if let &[_, _, _, w] = nums {
                    let w: f32 = w.parse().map_err(|_| err(format!("malformed vertex weight '{}'", quote(w))))?;
                    if w == 0.0 {
                        return Err(err("vertex weight w is zero".into()));
                    }
                    p = p.map(|c| c / w);
                }
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(SceneError::NonFinite { path: path.into(), loc: Location::Line(lineno) });
                }
                nv += 1;
            }
            Some(kind @ ("vt" | "vn")) => {
                let need = if kind == "vt" { 2 } else { 3 };
                let what = if kind == "vt" { "texture coordinate" } else { "normal" };
                for _ in 0..need {
                    let s = words.next().ok_or_else(|| err(format!("{what} needs {need} numbers")))?;
                    s.parse::<f32>().map_err(|_| err(format!("malformed {what} '{}'", quote(s))))?;
                }
                if kind == "vt" {
                    nvt += 1;
                } else {
                    nvn += 1;
                }
            }
            Some("f" | "l") => {
                let mut corners = 0;
                for word in words {
                    corners += 1;
                    let mut parts = word.split('/');
                    let v = parts.next().unwrap_or_default();
                    let vt = parts.next().unwrap_or_default();
                    let vn = parts.next().unwrap_or_default();
                    if parts.next().is_some() || v.is_empty() {
                        return Err(err(format!("malformed face vertex '{}'", quote(word))));
                    }
                    let index =
                        |s: &str| s.parse::<i64>().map_err(|_| err(format!("malformed face index '{}'", quote(s))));
                    let i = index(v)?;
                    if !in_range(i, nv) {
                        return Err(SceneError::IndexOutOfRange {
                            path: path.into(),
                            loc: Location::Line(lineno),
                            index: i,
                            count: nv,
                        });
                    }
                    let mut ok = true;
                    for (s, n) in [(vt, nvt), (vn, nvn)] {
                        if !s.is_empty() {
                            ok &= in_range(index(s)?, n);
                        }
                    }
                    dangling += usize::from(!ok);
                }
                if corners == 0 {
                    return Err(err("face with no vertices".into()));
                }
            }
            // Other tools load these (the material is irrelevant here); tobj refuses them.
            Some("usemtl") if words.next().is_none() => nameless.push(lineno),
            _ => {}
        }
    }
    Ok(Checked { dangling, nameless })
}

/// What the validator found that the text is rewritten for before tobj reads it.
struct Checked {
    /// Face corners that refer to missing texture coordinates or normals.
    dangling: usize,
    /// Lines (1-based) of `usemtl` without a material name.
    nameless: Vec<usize>,
}

/// The text with the given lines (1-based, ascending) blanked, so later line numbers stay right.
fn blank_lines(text: &str, lines: &[usize]) -> String {
    let mut next = lines.iter().peekable();
    let mut out = String::with_capacity(text.len());
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if next.peek() == Some(&&(i + 1)) {
            next.next();
            out.push('\n');
        } else {
            out.push_str(line);
        }
    }
    out
}

/// The positions of the `v` records (checked by [`validate`]): a file of vertices without faces is a
/// point cloud.
fn vertex_positions(text: &str) -> Vec<Vec3> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut words = line.split_whitespace();
        if words.next() != Some("v") {
            continue;
        }
        let nums: Vec<f32> = words.take(4).map(|w| w.parse().unwrap_or(f32::NAN)).collect();
        let w = if nums.len() == 4 { nums[3] } else { 1.0 };
        out.push(Vec3::new(nums[0], nums[1], nums[2]) / w);
    }
    out
}

/// Whether a 1-based (or negative, relative) OBJ index refers to one of the `n` items defined so far.
fn in_range(i: i64, n: usize) -> bool {
    let n = n as i64;
    (1..=n).contains(&i) || (-n..=-1).contains(&i)
}
