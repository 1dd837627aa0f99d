//! Scene input: meshes from OBJ and PLY files and pbrt scene files (optionally gzipped) and built-in
//! procedural scenes.
//!
//! Every loader produces a [`Mesh`] of triangles (polygons fan-triangulated); [`Scene::from_mesh`]
//! then drops zero-area triangles and counts them.

pub mod builtin;
pub mod obj;
pub mod pbrt;
pub mod ply;

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::geometry::{Aabb, is_degenerate};

/// Raw triangle mesh as a loader produces it.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// A loaded scene: its triangles (degenerate ones removed) and where it came from.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The spec it was loaded from: a path or `builtin:NAME[:SIZE]`.
    pub name: String,
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Zero-area triangles left out of `triangles`.
    pub degenerate_skipped: usize,
    pub bounds: Aabb,
    /// What the loader wants the user told (skipped shapes, flattened instances); empty for meshes.
    pub notes: Vec<String>,
}

/// Which primitives a tree is built over.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrimKind {
    /// The scene's triangles (default).
    Triangles,
    /// The scene's distinct vertex positions as zero-size primitives.
    Points,
    /// Three zero-size points per triangle, in triangle order, duplicates kept: the thesis's point set
    /// (its BMW's 2,378,178 primitives are about 3 x 792,746 triangles).
    Corners,
}

impl PrimKind {
    /// Whether the primitives are points (no surface: no rays can be traced through the tree).
    pub fn is_points(self) -> bool {
        matches!(self, PrimKind::Points | PrimKind::Corners)
    }
}

impl std::fmt::Display for PrimKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PrimKind::Triangles => "triangles",
            PrimKind::Points => "points",
            PrimKind::Corners => "corners",
        })
    }
}

/// Where in a file a problem is: a line (text formats) or an element (PLY element and index).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    Line(usize),
    Element(String, usize),
    None,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::Line(l) => write!(f, ":{l}"),
            Location::Element(e, i) => write!(f, " ({e} {i})"),
            Location::None => Ok(()),
        }
    }
}

/// Everything that can go wrong reading a scene. Messages name the file, where, and what.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("{path}: unknown scene format (expected .obj, .ply, .pbrt, optionally .gz)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}{loc}: {msg}")]
    Parse { path: PathBuf, loc: Location, msg: String },
    #[error("{path}{loc}: face index {index} out of range ({count} vertices)")]
    IndexOutOfRange { path: PathBuf, loc: Location, index: i64, count: usize },
    #[error("{path}{loc}: non-finite vertex coordinate")]
    NonFinite { path: PathBuf, loc: Location },
    #[error("{path}: no faces")]
    NoFaces { path: PathBuf },
    #[error("{path}: every face is degenerate (zero area)")]
    AllDegenerate { path: PathBuf },
    #[error("unknown built-in scene '{name}' (see `kdsample scenes`)")]
    UnknownBuiltin { name: String },
    #[error("built-in scene '{name}': bad size '{size}': {msg}")]
    BadBuiltinSize { name: String, size: String, msg: String },
}

/// File formats we read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Obj,
    Ply,
    Pbrt,
}

/// Detects the format and compression from the file name.
pub fn detect_format(path: &Path) -> Option<(Format, bool)> {
    let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
    let (stem, gz) = match name.strip_suffix(".gz") {
        Some(s) => (s.to_string(), true),
        None => (name, false),
    };
    if stem.ends_with(".obj") {
        Some((Format::Obj, gz))
    } else if stem.ends_with(".ply") {
        Some((Format::Ply, gz))
    } else if stem.ends_with(".pbrt") {
        Some((Format::Pbrt, gz))
    } else {
        None
    }
}

/// Opens `path` for buffered reading, decompressing gzip when `gz`.
pub fn open_reader(path: &Path, gz: bool) -> Result<Box<dyn BufRead>, SceneError> {
    let file = File::open(path).map_err(|err| SceneError::Io { path: path.to_path_buf(), err })?;
    let raw: Box<dyn Read> = if gz { Box::new(flate2::read::MultiGzDecoder::new(file)) } else { Box::new(file) };
    Ok(Box::new(BufReader::with_capacity(1 << 20, raw)))
}

impl Scene {
    /// Loads a scene from a file path or a `builtin:NAME[:SIZE]` spec.
    pub fn load(spec: &str) -> Result<Scene, SceneError> {
        if let Some(rest) = spec.strip_prefix("builtin:") {
            let (name, size) = match rest.split_once(':') {
                Some((n, s)) => (n, Some(s)),
                None => (rest, None),
            };
            let mesh = builtin::generate(name, size)?;
            return Scene::from_mesh(spec, mesh, Path::new(spec));
        }
        let path = Path::new(spec);
        let (format, gz) = detect_format(path).ok_or_else(|| SceneError::UnknownFormat { path: path.to_path_buf() })?;
        let mut notes = Vec::new();
        let mesh = match format {
            Format::Obj => obj::load(path, open_reader(path, gz)?)?,
            Format::Ply => ply::load(path, open_reader(path, gz)?)?,
            Format::Pbrt => {
                let (mesh, summary) = pbrt::load(path, gz)?;
                notes.extend(summary.skipped_warning());
                notes.extend(summary.instance_note());
                mesh
            }
        };
        let mut scene = Scene::from_mesh(spec, mesh, path)?;
        scene.notes = notes;
        Ok(scene)
    }

    /// Validates a mesh (indices in range, coordinates finite, at least one face) and drops zero-area
    /// triangles. Loaders check with better locations first; this is the backstop.
    pub fn from_mesh(name: &str, mesh: Mesh, path: &Path) -> Result<Scene, SceneError> {
        let n = mesh.positions.len();
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(SceneError::NonFinite { path: path.into(), loc: Location::Element("vertex".into(), i) });
        }
        for (f, tri) in mesh.triangles.iter().enumerate() {
            if let Some(&bad) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(SceneError::IndexOutOfRange {
                    path: path.into(),
                    loc: Location::Element("triangle".into(), f),
                    index: bad as i64,
                    count: n,
                });
            }
        }
        if mesh.triangles.is_empty() {
            return Err(SceneError::NoFaces { path: path.into() });
        }
        let total = mesh.triangles.len();
        let p = &mesh.positions;
        let triangles: Vec<[u32; 3]> = mesh
            .triangles
            .into_iter()
            .filter(|t| !is_degenerate(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]))
            .collect();
        if triangles.is_empty() {
            return Err(SceneError::AllDegenerate { path: path.into() });
        }
        let bounds = Aabb::from_points(triangles.iter().flat_map(|t| t.iter().map(|&i| &p[i as usize])));
        Ok(Scene {
            name: name.to_string(),
            degenerate_skipped: total - triangles.len(),
            positions: mesh.positions,
            triangles,
            bounds,
            notes: Vec::new(),
        })
    }

    /// The three corners of triangle `i`.
    #[inline]
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let t = self.triangles[i];
        [self.positions[t[0] as usize], self.positions[t[1] as usize], self.positions[t[2] as usize]]
    }

    /// All triangles as corner triples, in index order.
    pub fn triangle_soup(&self) -> Vec<[Vec3; 3]> {
        (0..self.triangles.len()).map(|i| self.triangle(i)).collect()
    }

    /// Every triangle's three corners in triangle order, duplicates kept (the `corners` kind).
    pub fn corners(&self) -> Vec<Vec3> {
        self.triangles.iter().flat_map(|t| t.map(|i| self.positions[i as usize])).collect()
    }

    /// The distinct vertices used by some triangle (bitwise-equal positions merged), in first-use order.
    pub fn unique_points(&self) -> Vec<Vec3> {
        let mut seen = std::collections::HashSet::with_capacity(self.positions.len());
        let mut out = Vec::with_capacity(self.positions.len());
        for t in &self.triangles {
            for &i in t {
                let p = self.positions[i as usize];
                // -0.0 and 0.0 are the same point.
                let key = (p + Vec3::ZERO).to_array().map(f32::to_bits);
                if seen.insert(key) {
                    out.push(p);
                }
            }
        }
        out
    }
}
