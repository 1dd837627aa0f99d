//! STL via stl_io: binary, or ASCII with any number of `solid ... endsolid` blocks (stl_io reads one, so
//! the text is split first). Vertices are welded bitwise, as the OBJ of the same mesh would share them.
use std::collections::HashMap;
use std::io::{BufRead, Cursor, Read};
use std::path::Path;

use glam::Vec3;

use super::{Location, Mesh, SceneError, quote, warn};

/// Reads an STL file, ASCII or binary (told apart by the size a binary header implies, then `solid`).
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).map_err(|err| SceneError::Io { path: path.into(), err })?;
    let binary_count = bytes.get(80..84).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64);
    let exact_binary = binary_count.is_some_and(|n| 84 + 50 * n == bytes.len() as u64);
    if !exact_binary && bytes.trim_ascii_start().starts_with(b"solid") {
        return ascii(path, &bytes);
    }
    let Some(count) = binary_count else {
        let msg = "not an STL file (too short for binary STL and not starting with 'solid')".into();
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
    };
    let room = (bytes.len() as u64 - 84) / 50;
    if room < count {
        let msg = format!("file ends early: room for {room} of the {count} triangles the binary STL header announces");
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
    }
    if room > count || (bytes.len() - 84) % 50 != 0 {
        warn(
            path,
            &format!(
                "{} bytes after the {count} triangles of the binary STL ignored",
                bytes.len() as u64 - 84 - 50 * count
            ),
        );
    }
    bytes.truncate(84 + 50 * count as usize);
    // stl_io takes a header starting with "solid " for ASCII; the header carries nothing we need.
    bytes[0] = 0;
    // The count is checked against the file size above, so reserving for it is safe; a closed mesh
    // has about half as many vertices as triangles.
    let mut welder = Welder::with_capacity(count as usize);
    let mut cursor = Cursor::new(bytes);
    let triangles = stl_io::create_stl_reader(&mut cursor).map_err(|e| io_error(path, 0, &e))?;
    for (i, t) in triangles.enumerate() {
        let t = t.map_err(|e| io_error(path, i, &e))?;
        welder.add(path, i, t.vertices.map(|v| Vec3::from_array(v.0)))?;
    }
    welder.finish(path)
}

/// Reads ASCII STL: each `solid` block through stl_io.
fn ascii(path: &Path, bytes: &[u8]) -> Result<Mesh, SceneError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()].iter().filter(|&&b| b == b'\n').count();
        SceneError::Parse { path: path.into(), loc: Location::Line(line), msg: "invalid UTF-8 in ASCII STL".into() }
    })?;
    let mut welder = Welder::default();
    let mut block = String::new();
    let mut start_line = 0;
    let mut facets = 0usize;
    for (n, line) in text.lines().enumerate() {
        let word = line.split_ascii_whitespace().next().unwrap_or("");
        if start_line == 0 {
            match word {
                "" => continue,
                // stl_io wants "solid NAME": the name is optional in the format.
                "solid" => {
                    start_line = n + 1;
                    block.clear();
                    block.push_str("solid s\n");
                    continue;
                }
                _ => {
                    let msg = format!("expected 'solid', found '{}'", quote(line));
                    return Err(SceneError::Parse { path: path.into(), loc: Location::Line(n + 1), msg });
                }
            }
        }
        block.push_str(line);
        block.push('\n');
        if word == "endsolid" {
            facets = read_solid(path, &block, start_line, facets, &mut welder)?;
            start_line = 0;
        }
    }
    if start_line != 0 {
        let msg = "file ends early: 'solid' without 'endsolid'".into();
        return Err(SceneError::Parse { path: path.into(), loc: Location::Line(start_line), msg });
    }
    welder.finish(path)
}

/// Feeds one `solid` block (starting on line `line`) to stl_io; returns the facet count so far.
fn read_solid(
    path: &Path,
    block: &str,
    line: usize,
    mut facets: usize,
    welder: &mut Welder,
) -> Result<usize, SceneError> {
    let mut cursor = Cursor::new(block.as_bytes());
    let triangles = stl_io::create_stl_reader(&mut cursor).map_err(|e| io_error(path, facets, &e))?;
    for t in triangles {
        let t = t.map_err(|e| {
            let msg = match e.kind() {
                std::io::ErrorKind::UnexpectedEof => "solid ends inside a facet".to_string(),
                _ if e.to_string().starts_with("expected finite") => {
                    return SceneError::NonFinite { path: path.into(), loc: Location::Element("facet".into(), facets) };
                }
                _ => "malformed facet (expected facet normal, outer loop, 3 vertex lines, endloop, endfacet)".into(),
            };
            SceneError::Parse {
                path: path.into(),
                loc: Location::Element("facet".into(), facets),
                msg: format!("{msg}, in the solid of line {line}"),
            }
        })?;
        welder.add(path, facets, t.vertices.map(|v| Vec3::from_array(v.0)))?;
        facets += 1;
    }
    Ok(facets)
}

fn io_error(path: &Path, facet: usize, e: &std::io::Error) -> SceneError {
    let msg = match e.kind() {
        std::io::ErrorKind::UnexpectedEof => "file ends early".to_string(),
        _ => "malformed STL".to_string(),
    };
    SceneError::Parse { path: path.into(), loc: Location::Element("facet".into(), facet), msg }
}

/// Bitwise vertex welding: each distinct position once, triangles as indices.
#[derive(Default)]
pub(crate) struct Welder {
    index: HashMap<[u32; 3], u32, FxBuild>,
    mesh: Mesh,
}

impl Welder {
    /// A welder with room for `triangles` triangles.
    pub(crate) fn with_capacity(triangles: usize) -> Welder {
        let mut w =
            Welder { index: HashMap::with_capacity_and_hasher(triangles / 2 + 1, FxBuild), mesh: Mesh::default() };
        w.mesh.triangles.reserve(triangles);
        w.mesh.positions.reserve(triangles / 2 + 1);
        w
    }

    /// Adds triangle `i` (for messages) with corners `corners`.
    pub(crate) fn add(&mut self, path: &Path, i: usize, corners: [Vec3; 3]) -> Result<(), SceneError> {
        let mut tri = [0u32; 3];
        for (dst, p) in tri.iter_mut().zip(corners) {
            if !p.is_finite() {
                return Err(SceneError::NonFinite { path: path.into(), loc: Location::Element("facet".into(), i) });
            }
            // -0.0 and 0.0 are the same vertex.
            let key = (p + Vec3::ZERO).to_array().map(f32::to_bits);
            let next = self.mesh.positions.len();
            *dst = *self.index.entry(key).or_insert_with(|| next as u32);
            if *dst as usize == next {
                if next == u32::MAX as usize {
                    let msg = "too many vertices".into();
                    return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
                }
                self.mesh.positions.push(p);
            }
        }
        self.mesh.triangles.push(tri);
        Ok(())
    }

    pub(crate) fn finish(self, path: &Path) -> Result<Mesh, SceneError> {
        if self.mesh.triangles.is_empty() {
            return Err(SceneError::NoFaces { path: path.into() });
        }
        Ok(self.mesh)
    }
}

/// The Fx hash (rustc's): fast for the fixed-size keys of welding, where SipHash's DoS resistance buys
/// nothing. A dozen lines instead of a dependency.
#[derive(Default, Clone, Copy)]
pub(crate) struct FxBuild;

impl std::hash::BuildHasher for FxBuild {
    type Hasher = Fx;
    fn build_hasher(&self) -> Fx {
        Fx(0)
    }
}

pub(crate) struct Fx(u64);

impl std::hash::Hasher for Fx {
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            self.write_u64(u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
        }
        for &b in chunks.remainder() {
            self.write_u64(b.into());
        }
    }
    fn write_u32(&mut self, v: u32) {
        self.write_u64(v.into());
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}
