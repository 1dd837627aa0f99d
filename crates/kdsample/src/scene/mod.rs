//! Scene input: meshes from OBJ, PLY, STL, OFF and glTF files and pbrt scene files, point clouds
//! (vertex-only PLY, XYZ text; LAS/LAZ with feature `laz`), all optionally gzipped, and built-in
//! procedural scenes.
//!
//! Every loader produces a [`Mesh`] of triangles (polygons fan-triangulated), or of positions only for a
//! point cloud; [`Scene::from_mesh`] then drops zero-area triangles and counts them.

pub mod builtin;
pub mod camera;
pub mod gltf;
#[cfg(feature = "laz")]
pub mod las;
pub mod obj;
pub mod off;
pub mod pbrt;
pub mod ply;
pub mod points;
pub mod stl;
pub mod view;

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use glam::Vec3;

pub use camera::Camera;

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
    /// The caller's face of each triangle in `triangles`: its index in the loaded mesh's triangle list
    /// (or the polygon's index for [`Scene::from_indexed`]), which survives dropped degenerate faces.
    pub face_ids: Vec<u32>,
    pub bounds: Aabb,
    /// What the loader wants the user told (skipped shapes, flattened instances); empty for meshes.
    pub notes: Vec<String>,
    /// The file's own camera (pbrt's `Camera "perspective"`, a glTF camera node); `None` for other
    /// formats, built-in scenes and caller arrays.
    pub camera: Option<Camera>,
}

/// Where each mesh's faces start in a scene of several ([`Scene::from_meshes`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Geometries {
    starts: Vec<u32>,
}

impl Geometries {
    /// Geometries whose faces start at `starts` (non-decreasing, the first 0), e.g. saved ones.
    pub fn from_starts(starts: Vec<u32>) -> Option<Geometries> {
        (starts.first() == Some(&0) && starts.windows(2).all(|w| w[0] <= w[1])).then_some(Geometries { starts })
    }

    /// Where each mesh's faces start.
    pub fn starts(&self) -> &[u32] {
        &self.starts
    }

    /// The number of meshes.
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    /// Whether there are no meshes.
    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    /// The (mesh, face within that mesh) of a scene face id ([`Scene::face_ids`], [`crate::RayHit::face`]).
    pub fn locate(&self, face: u32) -> (u32, u32) {
        let g = self.starts.partition_point(|&s| s <= face).saturating_sub(1);
        (g as u32, face - self.starts.get(g).copied().unwrap_or(0))
    }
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
    /// (its BMW's 2,378,178 primitives are about 3 x 792,746 triangles). In a point cloud every point
    /// is a corner.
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
    #[error("{path}: unknown scene format (expected {}, optionally .gz; see `kdsample scenes --formats`)", EXTENSIONS.join(", "))]
    UnknownFormat { path: PathBuf },
    #[error("{path}{loc}: {msg}")]
    Parse { path: PathBuf, loc: Location, msg: String },
    #[error("{path}{loc}: face index {index} out of range ({count} vertices)")]
    IndexOutOfRange { path: PathBuf, loc: Location, index: i64, count: usize },
    #[error("{path}{loc}: non-finite vertex coordinate")]
    NonFinite { path: PathBuf, loc: Location },
    #[error("{path}: no faces")]
    NoFaces { path: PathBuf },
    /// A folder was given where a scene file was expected; `inside` lists the scene files it holds.
    #[error("{path}: a folder, not a scene file; {}", folder_hint(inside))]
    Folder { path: PathBuf, inside: Vec<String> },
    #[error("{path} has no faces: it is a point cloud; use --kind points")]
    PointCloud { path: PathBuf },
    #[error("{path}: every face is degenerate (zero area)")]
    AllDegenerate { path: PathBuf },
    #[error("unknown built-in scene '{name}' (see `kdsample scenes`)")]
    UnknownBuiltin { name: String },
    #[error("built-in scene '{name}': bad size '{size}': {msg}")]
    BadBuiltinSize { name: String, size: String, msg: String },
}

/// `SceneError::Folder`'s advice: the scene files in the folder, or that there are none.
fn folder_hint(inside: &[String]) -> String {
    match inside {
        [] => format!("it holds no scene file ({}, optionally .gz)", EXTENSIONS.join(", ")),
        [one] => format!("give the scene file it holds: {one}"),
        many if many.len() <= 4 => format!("give one of the scene files it holds: {}", many.join(", ")),
        many => format!("give one of the {} scene files it holds, such as {}", many.len(), many[..3].join(", ")),
    }
}

/// The scene files directly inside folder `dir` (by extension, optionally .gz), sorted.
fn scene_files_in(dir: &Path) -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .filter(|p| {
                    let name = p.file_name().map_or(String::new(), |n| n.to_string_lossy().to_lowercase());
                    let name = name.strip_suffix(".gz").unwrap_or(&name);
                    EXTENSIONS.iter().any(|e| name.ends_with(e))
                })
                .map(|p| p.display().to_string())
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// File formats we read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Obj,
    Ply,
    /// STL, ASCII or binary.
    Stl,
    /// OFF, COFF, NOFF and friends (ASCII).
    Off,
    /// glTF 2.0: `.gltf` JSON or `.glb` binary.
    Gltf,
    /// Point cloud text: one `x y z ...` per line.
    Xyz,
    /// LAS / LAZ point clouds (feature `laz`).
    Las,
    /// pbrt-v3/v4 scene description (geometry only; it reads its own includes and meshes).
    Pbrt,
}

/// File name endings we recognise (each also with `.gz`).
pub const EXTENSIONS: [&str; 12] =
    [".obj", ".ply", ".stl", ".off", ".gltf", ".glb", ".xyz", ".pts", ".txt", ".las", ".laz", ".pbrt"];

/// What `kdsample scenes --formats` prints: one line per format.
pub const FORMATS: [(&str, &str, &str); 10] = [
    ("OBJ", ".obj", "polygons fan-triangulated, groups merged; missing vt/vn references keep their positions"),
    ("PLY", ".ply", "ASCII and binary; faces of any integer list type; vertex-only files are point clouds"),
    ("STL", ".stl", "ASCII (several solids per file) and binary; vertices welded bitwise"),
    ("OFF", ".off", "OFF, COFF, NOFF, CNOFF, STOFF (ASCII); comments allowed"),
    ("glTF 2.0", ".gltf .glb", "every mesh placed by its node's world transform; POINTS primitives are point clouds"),
    ("XYZ", ".xyz .pts .txt", "point cloud: x y z per line, extra columns ignored, # comments"),
    (
        "LAS/LAZ",
        ".las .laz",
        "point cloud, scale and offset in f64, recentred for f32 (the core's feature `laz`: on in the `kdsample` binary and the Python module)",
    ),
    (
        "pbrt",
        ".pbrt",
        "pbrt-v3/v4 scene: trianglemesh, plymesh, bilinearmesh, loopsubdiv (control mesh); includes, transforms, instances flattened",
    ),
    ("gzip", ".gz", "any of the above gzipped (also detected by content)"),
    ("builtin", "builtin:NAME[:SIZE]", "procedural scenes (`kdsample scenes`)"),
];

impl Format {
    /// The format's name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "OBJ",
            Format::Ply => "PLY",
            Format::Stl => "STL",
            Format::Off => "OFF",
            Format::Gltf => "glTF",
            Format::Xyz => "XYZ",
            Format::Las => "LAS",
            Format::Pbrt => "pbrt",
        }
    }
}

/// Detects the format and compression from the file name.
pub fn detect_format(path: &Path) -> Option<(Format, bool)> {
    let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
    let (stem, gz) = match name.strip_suffix(".gz") {
        Some(s) => (s.to_string(), true),
        None => (name, false),
    };
    let (_, ext) = stem.rsplit_once('.')?;
    let format = match ext {
        "obj" => Format::Obj,
        "ply" => Format::Ply,
        "stl" => Format::Stl,
        "off" => Format::Off,
        "gltf" | "glb" => Format::Gltf,
        "xyz" | "pts" | "txt" => Format::Xyz,
        "las" | "laz" => Format::Las,
        "pbrt" => Format::Pbrt,
        _ => return None,
    };
    Some((format, gz))
}

/// The format the first bytes of a (decompressed) file announce, if they are distinctive.
pub fn sniff(head: &[u8]) -> Option<Format> {
    let head = head.strip_prefix(b"\xef\xbb\xbf").unwrap_or(head);
    let word_is = |w: &[u8]| head.starts_with(w) && head.get(w.len()).is_none_or(|c| c.is_ascii_whitespace());
    if word_is(b"ply") {
        Some(Format::Ply)
    } else if head.starts_with(b"glTF") {
        Some(Format::Gltf)
    } else if head.starts_with(b"LASF") {
        Some(Format::Las)
    } else if word_is(b"solid") {
        Some(Format::Stl)
    } else if off::is_off_keyword(head.split(|c| c.is_ascii_whitespace()).next().unwrap_or_default()) {
        Some(Format::Off)
    } else if head.trim_ascii_start().starts_with(b"{") && head.windows(7).any(|w| w == b"\"asset\"") {
        Some(Format::Gltf)
    } else {
        None
    }
}

/// Whether `head` starts with the gzip magic number.
fn is_gzip(head: &[u8]) -> bool {
    head.starts_with(&[0x1f, 0x8b])
}

/// Opens `path` for buffered reading, decompressing gzip when `gz`.
pub fn open_reader(path: &Path, gz: bool) -> Result<Box<dyn BufRead>, SceneError> {
    let file = File::open(path).map_err(|err| SceneError::Io { path: path.to_path_buf(), err })?;
    let raw: Box<dyn Read> = if gz { Box::new(flate2::read::MultiGzDecoder::new(file)) } else { Box::new(file) };
    Ok(Box::new(BufReader::with_capacity(1 << 20, raw)))
}

/// Opens `path` and decides its format: gzip by its magic number whatever the name says; the format by
/// the extension, or by content where the extension is missing, unknown or contradicted by a magic
/// number (`ply`, `glTF`, `LASF`). A UTF-8 byte-order mark is skipped; UTF-16 text is an error.
pub fn open_scene(path: &Path) -> Result<(Format, Box<dyn BufRead>), SceneError> {
    let io = |err| SceneError::Io { path: path.to_path_buf(), err };
    let mut file = BufReader::new(File::open(path).map_err(io)?);
    let gz = is_gzip(file.fill_buf().map_err(io)?);
    let raw: Box<dyn Read> = if gz { Box::new(flate2::read::MultiGzDecoder::new(file)) } else { Box::new(file) };
    let mut reader: Box<dyn BufRead> = Box::new(BufReader::with_capacity(1 << 20, raw));
    let head = match reader.fill_buf() {
        Ok(h) => h,
        // A corrupt gzip stream: let the loader report it where it happens.
        Err(_) => &[],
    };
    let by_name = detect_format(path).map(|(f, _)| f);
    let by_content = sniff(head);
    let format = match (by_name, by_content) {
        (Some(n), Some(c)) if n != c && matches!(c, Format::Ply | Format::Las) => c,
        (Some(Format::Gltf), _) | (Some(_), Some(Format::Gltf)) if head.starts_with(b"glTF") => Format::Gltf,
        (Some(n), _) => n,
        (None, Some(c)) => c,
        (None, None) => return Err(SceneError::UnknownFormat { path: path.to_path_buf() }),
    };
    if head.starts_with(&[0xff, 0xfe]) || head.starts_with(&[0xfe, 0xff]) || looks_utf16(head) {
        let msg = "the file is UTF-16 text; save it as UTF-8 or ASCII".to_string();
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
    }
    if head.starts_with(b"\xef\xbb\xbf") {
        reader.consume(3);
    }
    Ok((format, reader))
}

/// UTF-16 without a byte-order mark: ASCII letters alternating with zero bytes.
fn looks_utf16(head: &[u8]) -> bool {
    head.len() >= 8 && {
        let even = || head.iter().step_by(2).take(4);
        let odd = || head.iter().skip(1).step_by(2).take(4);
        let ascii = |b: &u8| b.is_ascii_graphic() || b.is_ascii_whitespace();
        (even().all(ascii) && odd().all(|&b| b == 0)) || (even().all(|&b| b == 0) && odd().all(ascii))
    }
}

thread_local! {
    static WARNINGS: std::cell::RefCell<Vec<String>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Reports a problem the loader worked around: printed to stderr and kept for [`take_warnings`].
pub fn warn(path: &Path, msg: &str) {
    let line = format!("{}: {msg}", path.display());
    eprintln!("kdsample: warning: {line}");
    WARNINGS.with(|w| w.borrow_mut().push(line));
}

/// The warnings given on this thread since the last call (for tests and callers that show them).
pub fn take_warnings() -> Vec<String> {
    WARNINGS.with(|w| std::mem::take(&mut *w.borrow_mut()))
}

/// A short, printable quote of user text for messages: at most 40 characters, no control characters
/// or braces (so a message never looks like a library's `Debug` output).
pub fn quote(text: &str) -> String {
    quote_at(text, 40)
}

/// [`quote`] for our own or a parser's message about the file (a JSON path, a field name), which must
/// stay whole: cut only past 200 characters.
pub fn quote_whole(text: &str) -> String {
    quote_at(text, 200)
}

fn quote_at(text: &str, max: usize) -> String {
    let mut out: String =
        text.trim().chars().take(max).map(|c| if c.is_control() || c == '{' || c == '}' { '?' } else { c }).collect();
    if text.trim().chars().count() > max {
        out.push_str("...");
    }
    out
}

/// Reads the mesh (or point cloud) in file `path`, whatever its format.
pub fn load_mesh(path: &Path) -> Result<Mesh, SceneError> {
    load_mesh_with_notes(path).map(|(mesh, _)| mesh)
}

/// As [`load_mesh`], with what the loader wants the user told (a pbrt scene's skipped shapes and
/// flattened instances).
pub fn load_mesh_with_notes(path: &Path) -> Result<(Mesh, Vec<String>), SceneError> {
    load_mesh_with_camera(path).map(|(mesh, notes, _)| (mesh, notes))
}

/// As [`load_mesh_with_notes`], with the file's own camera if it defines one (pbrt, glTF).
pub fn load_mesh_with_camera(path: &Path) -> Result<(Mesh, Vec<String>, Option<Camera>), SceneError> {
    if path.is_dir() {
        return Err(SceneError::Folder { path: path.into(), inside: scene_files_in(path) });
    }
    let (format, reader) = open_scene(path)?;
    if format == Format::Pbrt {
        // The pbrt parser opens the file itself, and every file it includes.
        let mut magic = [0u8; 2];
        let gz = File::open(path).and_then(|mut f| f.read_exact(&mut magic)).is_ok() && is_gzip(&magic);
        drop(reader);
        let (mesh, summary) = pbrt::load(path, gz)?;
        return Ok((mesh, summary.notes(), summary.camera));
    }
    if format == Format::Gltf {
        let (mesh, camera) = gltf::load_with_camera(path, reader)?;
        return Ok((mesh, Vec::new(), camera));
    }
    let mesh = match format {
        Format::Obj => obj::load(path, reader),
        Format::Ply => ply::load(path, reader),
        Format::Stl => stl::load(path, reader),
        Format::Off => off::load(path, reader),
        Format::Xyz => points::load(path, reader),
        #[cfg(feature = "laz")]
        Format::Las => las::load(path, reader),
        #[cfg(not(feature = "laz"))]
        Format::Las => Err(SceneError::Parse {
            path: path.into(),
            loc: Location::None,
            msg: "LAS/LAZ support is not built in: build the kdsample crate with its `laz` feature".into(),
        }),
        Format::Pbrt | Format::Gltf => unreachable!("handled above"),
    }?;
    Ok((mesh, Vec::new(), None))
}

/// Caller positions as vectors, every coordinate finite (the error names the first bad vertex).
fn checked_positions(positions: &[[f32; 3]]) -> crate::Result<Vec<Vec3>> {
    if let Some(i) = positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(crate::Error::Input(format!("vertex {i} has a non-finite coordinate {:?}", positions[i])));
    }
    Ok(positions.iter().map(|&p| Vec3::from_array(p)).collect())
}

impl Scene {
    /// Loads a scene of triangles from a file path or a `builtin:NAME[:SIZE]` spec.
    pub fn load(spec: &str) -> Result<Scene, SceneError> {
        Scene::load_as(spec, PrimKind::Triangles)
    }

    /// Loads a scene to build trees over `kind`: any kind but triangles also accepts a point cloud (a
    /// scene with positions and no triangles).
    pub fn load_as(spec: &str, kind: PrimKind) -> Result<Scene, SceneError> {
        if let Some(rest) = spec.strip_prefix("builtin:") {
            let (name, size) = match rest.split_once(':') {
                Some((n, s)) => (n, Some(s)),
                None => (rest, None),
            };
            let mesh = builtin::generate(name, size)?;
            return Scene::from_mesh(spec, mesh, Path::new(spec));
        }
        let path = Path::new(spec);
        let (mesh, notes, camera) = load_mesh_with_camera(path)?;
        let mut scene = Scene::from_mesh_as(spec, mesh, path, kind)?;
        scene.notes = notes;
        scene.camera = camera;
        Ok(scene)
    }

    /// Whether this scene is a point cloud: positions without triangles.
    pub fn is_point_cloud(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Like [`Scene::from_mesh`], but for kinds other than triangles a mesh without triangles is a point
    /// cloud over all its positions.
    pub fn from_mesh_as(name: &str, mesh: Mesh, path: &Path, kind: PrimKind) -> Result<Scene, SceneError> {
        if !mesh.triangles.is_empty() || mesh.positions.is_empty() {
            return Scene::from_mesh(name, mesh, path);
        }
        if kind == PrimKind::Triangles {
            return Err(SceneError::PointCloud { path: path.into() });
        }
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(SceneError::NonFinite { path: path.into(), loc: Location::Element("vertex".into(), i) });
        }
        let bounds = Aabb::from_points(mesh.positions.iter());
        Ok(Scene {
            name: name.to_string(),
            positions: mesh.positions,
            triangles: Vec::new(),
            degenerate_skipped: 0,
            face_ids: Vec::new(),
            bounds,
            notes: Vec::new(),
            camera: None,
        })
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
            if !mesh.positions.is_empty() {
                return Err(SceneError::PointCloud { path: path.into() });
            }
            return Err(SceneError::NoFaces { path: path.into() });
        }
        let total = mesh.triangles.len();
        let p = &mesh.positions;
        let (face_ids, triangles): (Vec<u32>, Vec<[u32; 3]>) = (0u32..)
            .zip(mesh.triangles)
            .filter(|(_, t)| !is_degenerate(p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]))
            .unzip();
        if triangles.is_empty() {
            return Err(SceneError::AllDegenerate { path: path.into() });
        }
        let bounds = Aabb::from_points(triangles.iter().flat_map(|t| t.iter().map(|&i| &p[i as usize])));
        Ok(Scene {
            name: name.to_string(),
            degenerate_skipped: total - triangles.len(),
            positions: mesh.positions,
            triangles,
            face_ids,
            bounds,
            notes: Vec::new(),
            camera: None,
        })
    }

    /// A scene from caller arrays: `positions` and faces of 3 or more vertex indices each (triangles,
    /// quads, polygons; polygons are fan-triangulated). Hits report the face's index in `faces`
    /// ([`Scene::face_ids`]) even though zero-area triangles are dropped.
    ///
    /// ```
    /// use kdsample::Scene;
    /// let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
    /// let scene = Scene::from_indexed(&positions, &[[0u32, 1, 2, 3]]).unwrap(); // one quad
    /// assert_eq!(scene.triangles.len(), 2);
    /// assert_eq!(scene.face_ids, [0, 0]);
    /// assert!(Scene::from_indexed(&positions, &[[0u32, 1, 9]]).is_err()); // index past the vertices
    /// ```
    pub fn from_indexed<F: AsRef<[u32]>>(positions: &[[f32; 3]], faces: &[F]) -> crate::Result<Scene> {
        let positions = checked_positions(positions)?;
        let n = positions.len();
        let mut mesh_tris = Vec::with_capacity(faces.len());
        let mut polygon = Vec::with_capacity(faces.len());
        for (f, face) in faces.iter().enumerate() {
            let face = face.as_ref();
            if face.len() < 3 {
                return Err(crate::Error::Input(format!("face {f} has {} vertices (at least 3)", face.len())));
            }
            if let Some(&bad) = face.iter().find(|&&i| i as usize >= n) {
                return Err(crate::Error::Input(format!("face {f}: vertex index {bad} out of range ({n} vertices)")));
            }
            let f = u32::try_from(f).map_err(|_| crate::Error::Input("more than 2^32 faces".into()))?;
            for k in 1..face.len() - 1 {
                mesh_tris.push([face[0], face[k], face[k + 1]]);
                polygon.push(f);
            }
        }
        let mut scene = Scene::from_mesh("arrays", Mesh { positions, triangles: mesh_tris }, Path::new("arrays"))
            .map_err(|e| match e {
                SceneError::AllDegenerate { .. } => crate::Error::Input("every face is degenerate (zero area)".into()),
                SceneError::PointCloud { .. } | SceneError::NoFaces { .. } => crate::Error::Input("no faces".into()),
                e => e.into(),
            })?;
        for id in scene.face_ids.iter_mut() {
            *id = polygon[*id as usize];
        }
        Ok(scene)
    }

    /// One scene of several meshes (each its positions and faces, as [`Scene::from_indexed`] takes
    /// them), so that many objects share one tree. The scene's face ids number all meshes' faces in
    /// order; [`Geometries::locate`] turns one back into (mesh, face within it). Errors name the mesh.
    ///
    /// ```
    /// use kdsample::Scene;
    /// let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    /// let (scene, geometries) = Scene::from_meshes(&[(&tri[..], &[[0u32, 1, 2]][..]), (&tri[..], &[[0, 2, 1]][..])]).unwrap();
    /// assert_eq!(scene.face_ids, [0, 1]);
    /// assert_eq!(geometries.locate(1), (1, 0));
    /// ```
    pub fn from_meshes<F: AsRef<[u32]>>(meshes: &[(&[[f32; 3]], &[F])]) -> crate::Result<(Scene, Geometries)> {
        let (mut positions, mut faces, mut starts) = (Vec::new(), Vec::<Vec<u32>>::new(), Vec::new());
        for (g, (pos, fs)) in meshes.iter().enumerate() {
            let base =
                u32::try_from(positions.len()).map_err(|_| crate::Error::Input("more than 2^32 vertices".into()))?;
            for (f, face) in fs.iter().enumerate() {
                if let Some(&bad) = face.as_ref().iter().find(|&&i| i as usize >= pos.len()) {
                    return Err(crate::Error::Input(format!(
                        "mesh {g}: face {f}: vertex index {bad} out of range ({} vertices)",
                        pos.len()
                    )));
                }
            }
            starts.push(u32::try_from(faces.len()).map_err(|_| crate::Error::Input("more than 2^32 faces".into()))?);
            positions.extend_from_slice(pos);
            faces.extend(fs.iter().map(|face| face.as_ref().iter().map(|&i| i + base).collect::<Vec<u32>>()));
        }
        let scene = Scene::from_indexed(&positions, &faces)?;
        Ok((Scene { name: format!("{} meshes", meshes.len()), ..scene }, Geometries { starts }))
    }

    /// A point cloud from caller positions (every coordinate finite, at least one point), for trees
    /// over points ([`PrimKind::Points`] or [`PrimKind::Corners`]).
    pub fn from_points(positions: &[[f32; 3]]) -> crate::Result<Scene> {
        let positions = checked_positions(positions)?;
        if positions.is_empty() {
            return Err(crate::Error::Input("no points".into()));
        }
        let bounds = Aabb::from_points(positions.iter());
        Ok(Scene {
            name: "points".into(),
            positions,
            triangles: Vec::new(),
            degenerate_skipped: 0,
            face_ids: Vec::new(),
            bounds,
            notes: Vec::new(),
            camera: None,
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

    /// Every triangle's three corners in triangle order, duplicates kept (the `corners` kind); for a
    /// point cloud, all its points.
    pub fn corners(&self) -> Vec<Vec3> {
        if self.is_point_cloud() {
            return self.positions.clone();
        }
        self.triangles.iter().flat_map(|t| t.map(|i| self.positions[i as usize])).collect()
    }

    /// The distinct vertices used by some triangle (bitwise-equal positions merged), in first-use order;
    /// for a point cloud, its distinct points.
    pub fn unique_points(&self) -> Vec<Vec3> {
        let mut seen = std::collections::HashSet::with_capacity(self.positions.len());
        let mut out = Vec::with_capacity(self.positions.len());
        let used: Box<dyn Iterator<Item = u32> + '_> = if self.is_point_cloud() {
            Box::new(0..self.positions.len() as u32)
        } else {
            Box::new(self.triangles.iter().flatten().copied())
        };
        {
            for i in used {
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
