//! OFF (Object File Format, as in the Princeton and ModelNet data sets), ASCII: an optional keyword
//! `[ST][C][N][4][n]OFF` (only 3-D), counts `vertices faces edges`, vertex lines `x y z ...` (normals,
//! colours, texture coordinates after x y z ignored), face lines `n i1 .. in ...` (colours ignored);
//! `#` starts a comment. Polygons are fan-triangulated.
use std::io::{BufRead, Read};
use std::path::Path;

use glam::Vec3;

use super::{Location, Mesh, SceneError, quote};

/// Whether `word` is an OFF header keyword (`OFF`, `COFF`, `NOFF`, `CNOFF`, `STOFF`, `4OFF`, ...).
pub fn is_off_keyword(word: &[u8]) -> bool {
    let Some(prefix) = word.strip_suffix(b"OFF") else { return false };
    let mut rest = prefix;
    for p in [&b"ST"[..], b"C", b"N", b"4", b"n"] {
        rest = rest.strip_prefix(p).unwrap_or(rest);
    }
    rest.is_empty()
}

/// Reads an OFF mesh.
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).map_err(|err| SceneError::Io { path: path.into(), err })?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count();
        SceneError::Parse {
            path: path.into(),
            loc: Location::Line(line),
            msg: "invalid UTF-8 (binary OFF is not supported)".into(),
        }
    })?;
    // Non-empty lines with comments removed, numbered from 1.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split_once('#').map_or(l, |(t, _)| t).trim()))
        .filter(|(_, l)| !l.is_empty());
    let err = |line: usize, msg: String| SceneError::Parse { path: path.into(), loc: Location::Line(line), msg };
    let eof = |what: String| SceneError::Parse {
        path: path.into(),
        loc: Location::None,
        msg: format!("file ends early: {what}"),
    };

    let (mut lineno, mut first) = lines.next().ok_or_else(|| eof("no header".into()))?;
    let keyword = first.split_ascii_whitespace().next().unwrap_or("");
    if is_off_keyword(keyword.as_bytes()) {
        if keyword.contains('4') {
            return Err(err(lineno, format!("'{}': only 3-D OFF is supported", quote(keyword))));
        }
        if keyword.starts_with('n') || keyword.contains("nOFF") {
            return Err(err(lineno, format!("'{}': OFF of other dimensions is not supported", quote(keyword))));
        }
        first = first[keyword.len()..].trim();
        if first.starts_with("BINARY") {
            return Err(err(lineno, "binary OFF is not supported".into()));
        }
        if first.is_empty() {
            (lineno, first) = lines.next().ok_or_else(|| eof("no vertex and face counts".into()))?;
        }
    } else if !keyword.starts_with(|c: char| c.is_ascii_digit()) {
        return Err(err(lineno, format!("not an OFF file (first line '{}', expected OFF)", quote(first))));
    }
    let counts: Vec<&str> = first.split_ascii_whitespace().collect();
    let count = |k: usize| -> Result<usize, SceneError> {
        let s = counts.get(k).copied().unwrap_or("");
        s.parse().map_err(|_| err(lineno, format!("expected 'vertices faces edges' counts, found '{}'", quote(first))))
    };
    let (nv, nf) = (count(0)?, count(1)?);
    if u32::try_from(nv).is_err() {
        return Err(err(lineno, format!("too many vertices ({nv})")));
    }

    let mut mesh = Mesh::default();
    mesh.positions.reserve(nv.min(1 << 20));
    for i in 0..nv {
        let (l, line) = lines.next().ok_or_else(|| eof(format!("{i} of {nv} vertices read")))?;
        let mut p = [0f32; 3];
        let mut words = line.split_ascii_whitespace();
        for dst in &mut p {
            let w = words.next().ok_or_else(|| err(l, "vertex needs x y z".into()))?;
            *dst = w.parse().map_err(|_| err(l, format!("malformed vertex coordinate '{}'", quote(w))))?;
        }
        let p = Vec3::from_array(p);
        if !p.is_finite() {
            return Err(SceneError::NonFinite { path: path.into(), loc: Location::Line(l) });
        }
        mesh.positions.push(p);
    }
    mesh.triangles.reserve(nf.min(1 << 20));
    let mut corners = Vec::new();
    for i in 0..nf {
        let (l, line) = lines.next().ok_or_else(|| eof(format!("{i} of {nf} faces read")))?;
        let mut words = line.split_ascii_whitespace();
        let n_text = words.next().unwrap_or("");
        let n: usize = n_text.parse().map_err(|_| err(l, format!("malformed face size '{}'", quote(n_text))))?;
        if n < 3 {
            return Err(err(l, format!("face has {n} vertices (need at least 3)")));
        }
        corners.clear();
        for _ in 0..n {
            let w = words.next().ok_or_else(|| err(l, format!("face lists fewer than its {n} vertices")))?;
            let index: i64 = w.parse().map_err(|_| err(l, format!("malformed face index '{}'", quote(w))))?;
            match u32::try_from(index) {
                Ok(v) if (v as usize) < nv => corners.push(v),
                _ => {
                    return Err(SceneError::IndexOutOfRange {
                        path: path.into(),
                        loc: Location::Line(l),
                        index,
                        count: nv,
                    });
                }
            }
        }
        for k in 2..n {
            mesh.triangles.push([corners[0], corners[k - 1], corners[k]]);
        }
    }
    if mesh.triangles.is_empty() && mesh.positions.is_empty() {
        return Err(SceneError::NoFaces { path: path.into() });
    }
    Ok(mesh)
}
