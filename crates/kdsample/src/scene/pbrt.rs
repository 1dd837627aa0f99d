//! pbrt-v3 and pbrt-v4 scene files (`.pbrt`, optionally gzipped): the geometry only, in world space.
//!
//! Reads `trianglemesh`, `plymesh` (`.ply` / `.ply.gz` via [`super::ply`]), `loopsubdiv` (its control
//! mesh, not subdivided, with a warning) and `bilinearmesh` (two triangles per quad); other shapes are
//! skipped and counted. A `Camera "perspective"` becomes the scene's [`Camera`] (other camera types are
//! noted and give none); films, lights, materials, textures and media are read past. Object instances are flattened
//! into world space (each instance copies its object's triangles). Includes resolve relative to the file
//! that names them, then to the main file's directory (pbrt's search directory).

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, DVec4, Vec3};
use rayon::prelude::*;

use super::{Camera, Location, Mesh, SceneError, open_reader};

/// Deepest Include/Import nesting accepted (a guard beside the cycle check).
const MAX_INCLUDE_DEPTH: usize = 64;

/// Most placed shapes after flattening instances: objects that instance objects can double the count per
/// line of input, and the guard turns that into an error instead of an out-of-memory abort.
const MAX_PIECES: usize = 1 << 20;

/// What the parser found besides the triangles, for the user's information.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PbrtSummary {
    /// Shapes turned into triangles (an instanced shape counts once per instance).
    pub shapes: usize,
    /// Distinct PLY files read.
    pub ply_files: usize,
    /// `ObjectInstance` directives flattened into world space.
    pub instances: usize,
    /// Files read through Include / Import.
    pub includes: usize,
    /// Shapes that are not triangle meshes, by name, skipped.
    pub skipped: BTreeMap<String, usize>,
    /// `loopsubdiv` shapes read as their control mesh (not subdivided).
    pub loopsubdiv: usize,
    /// The last `Camera "perspective"`: its camera-to-world transform is the inverse of the transform
    /// current at the directive (pbrt's `LookAt` and friends), its `"float fov"` 90 unless given.
    pub camera: Option<Camera>,
    /// Why the file's last `Camera` gave no camera (another type, a bad fov, a degenerate transform).
    pub camera_note: Option<String>,
}

impl PbrtSummary {
    /// The one warning about skipped shapes, if any were skipped.
    pub fn skipped_warning(&self) -> Option<String> {
        if self.skipped.is_empty() {
            return None;
        }
        let n: usize = self.skipped.values().sum();
        let names: Vec<String> = self.skipped.iter().map(|(k, v)| format!("{k} x{v}")).collect();
        Some(format!("skipped {n} non-mesh shape(s): {}", names.join(", ")))
    }

    /// The warning that `loopsubdiv` shapes are used unsubdivided, if there were any.
    pub fn loopsubdiv_warning(&self) -> Option<String> {
        (self.loopsubdiv > 0).then(|| {
            format!(
                "{} loopsubdiv shape(s) used as their control mesh, not subdivided (pbrt renders the smooth limit surface)",
                self.loopsubdiv
            )
        })
    }

    /// Everything the user is told about the file: skipped shapes, `loopsubdiv`, the camera not used,
    /// flattened instances.
    pub fn notes(&self) -> Vec<String> {
        let camera = self.camera_note.clone();
        [self.skipped_warning(), self.loopsubdiv_warning(), camera, self.instance_note()]
            .into_iter()
            .flatten()
            .collect()
    }

    /// One line on the flattened instances and included files, if there were any.
    pub fn instance_note(&self) -> Option<String> {
        // Only the parts that happened: "0 object instance(s)" on every plain scene says nothing.
        let parts: Vec<String> = [
            (self.instances > 0).then(|| format!("{} object instance(s) flattened into world space", self.instances)),
            (self.includes > 0).then(|| format!("{} included file(s) read", self.includes)),
        ]
        .into_iter()
        .flatten()
        .collect();
        (!parts.is_empty()).then(|| parts.join(", "))
    }
}

/// Loads a pbrt scene file and everything it includes into one world-space mesh.
pub fn load(path: &Path, gz: bool) -> Result<(Mesh, PbrtSummary), SceneError> {
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut p = Parser {
        main: path.to_path_buf(),
        base,
        state: State { ctm: DMat4::IDENTITY, active: Active::All },
        stack: Vec::new(),
        named: HashMap::new(),
        sources: Vec::new(),
        ply_ids: HashMap::new(),
        pieces: Vec::new(),
        objects: HashMap::new(),
        object: None,
        include_stack: Vec::new(),
        summary: PbrtSummary::default(),
    };
    p.parse_file(path, gz, None)?;
    p.finish()
}

// ---------------------------------------------------------------------------------------------
// Tokenizer

/// A token's kind: a quoted string (contents, escapes resolved), a bracket, or a bare word / number.
#[derive(Clone, Debug, PartialEq)]
enum Tok<'a> {
    Str(String),
    Open,
    Close,
    Bare(&'a str),
}

/// Splits pbrt text into tokens, tracking the line; `#` comments run to the end of the line.
struct Lexer<'a> {
    src: &'a [u8],
    pos: usize,
    line: usize,
    peeked: Option<(Tok<'a>, usize)>,
}

impl<'a> Lexer<'a> {
    fn new(src: &'a [u8]) -> Self {
        Lexer { src, pos: 0, line: 1, peeked: None }
    }

    /// The next token and its line, `None` at the end; errors are (line, message).
    fn next(&mut self) -> Result<Option<(Tok<'a>, usize)>, (usize, String)> {
        if let Some(t) = self.peeked.take() {
            return Ok(Some(t));
        }
        self.lex()
    }

    fn peek(&mut self) -> Result<Option<&(Tok<'a>, usize)>, (usize, String)> {
        if self.peeked.is_none() {
            self.peeked = self.lex()?;
        }
        Ok(self.peeked.as_ref())
    }

    fn lex(&mut self) -> Result<Option<(Tok<'a>, usize)>, (usize, String)> {
        let s = self.src;
        loop {
            match s.get(self.pos) {
                None => return Ok(None),
                Some(b'\n') => {
                    self.line += 1;
                    self.pos += 1;
                }
                Some(b' ' | b'\t' | b'\r' | 0x0c | 0x0b) => self.pos += 1,
                Some(b'#') => {
                    while self.pos < s.len() && s[self.pos] != b'\n' {
                        self.pos += 1;
                    }
                }
                Some(_) => break,
            }
        }
        let line = self.line;
        let c = s[self.pos];
        match c {
            b'[' => {
                self.pos += 1;
                Ok(Some((Tok::Open, line)))
            }
            b']' => {
                self.pos += 1;
                Ok(Some((Tok::Close, line)))
            }
            b'"' => {
                self.pos += 1;
                let mut out = Vec::new();
                loop {
                    match s.get(self.pos) {
                        None | Some(b'\n') => return Err((line, "unterminated string".into())),
                        Some(b'"') => {
                            self.pos += 1;
                            break;
                        }
                        Some(b'\\') => {
                            let e = *s.get(self.pos + 1).ok_or((line, "unterminated string".to_string()))?;
                            out.push(match e {
                                b'n' => b'\n',
                                b't' => b'\t',
                                b'b' => 8,
                                b'f' => 12,
                                b'r' => b'\r',
                                other => other,
                            });
                            self.pos += 2;
                        }
                        Some(&b) => {
                            out.push(b);
                            self.pos += 1;
                        }
                    }
                }
                let text = String::from_utf8(out).map_err(|_| (line, "invalid UTF-8 in a string".to_string()))?;
                Ok(Some((Tok::Str(text), line)))
            }
            _ => {
                let start = self.pos;
                while self.pos < s.len()
                    && !matches!(s[self.pos], b' ' | b'\t' | b'\r' | b'\n' | b'[' | b']' | b'"' | b'#')
                {
                    self.pos += 1;
                }
                let word = std::str::from_utf8(&s[start..self.pos]).map_err(|_| (line, "invalid UTF-8".to_string()))?;
                Ok(Some((Tok::Bare(word), line)))
            }
        }
    }
}

/// A token as the user wrote it, for error messages (long ones cut).
fn shown(t: &Tok) -> String {
    let s = match t {
        Tok::Str(s) => format!("\"{s}\""),
        Tok::Open => "[".into(),
        Tok::Close => "]".into(),
        Tok::Bare(w) => (*w).to_string(),
    };
    if s.chars().count() > 40 { format!("{}...", s.chars().take(40).collect::<String>()) } else { s }
}

// ---------------------------------------------------------------------------------------------
// Parameters

/// The values of one parameter: numbers, strings or booleans.
#[derive(Clone, Debug)]
enum Values {
    Nums(Vec<f64>),
    Strs(Vec<String>),
    /// Booleans: no parameter we read is one, so only their presence is kept.
    Bools,
}

/// One `"type name" value` parameter, with the line it was declared on.
#[derive(Debug)]
struct Param {
    ty: String,
    name: String,
    values: Values,
    line: usize,
}

// ---------------------------------------------------------------------------------------------
// Parser

/// Which of pbrt's two transforms (shutter open, shutter close) directives change; we keep the first.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Active {
    All,
    Start,
    End,
}

/// The graphics state we track: the current transform and which times it applies to.
#[derive(Clone, Copy, Debug)]
struct State {
    ctm: DMat4,
    active: Active,
}

/// What an `AttributeBegin`, `TransformBegin` or `ObjectBegin` saved, to check its End.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Block {
    Attribute,
    Transform,
    Object,
}

/// A mesh as written (object space): inline, or a PLY file to read later (in parallel).
enum Source {
    Inline(Mesh),
    Ply { path: PathBuf, gz: bool, file: PathBuf, line: usize, token: String },
}

/// A source placed in the world by a transform.
#[derive(Clone, Copy)]
struct Piece {
    source: usize,
    xf: DMat4,
}

/// The parse in progress: graphics state, named transforms, meshes read so far and where they go.
struct Parser {
    /// The main file, and its directory (pbrt's search directory).
    main: PathBuf,
    base: PathBuf,
    state: State,
    /// Open blocks: kind, the state to restore, the line of the Begin.
    stack: Vec<(Block, State, usize)>,
    /// `CoordinateSystem` names (and pbrt's own "camera" and "world").
    named: HashMap<String, DMat4>,
    /// Every mesh once, in object space; PLY files are deduplicated through `ply_ids`.
    sources: Vec<Source>,
    ply_ids: HashMap<PathBuf, usize>,
    /// The world's shapes in file order.
    pieces: Vec<Piece>,
    objects: HashMap<String, Vec<Piece>>,
    /// The object being defined: its name and its pieces.
    object: Option<(String, Vec<Piece>)>,
    /// Files being read, outermost first, for the cycle check.
    include_stack: Vec<PathBuf>,
    summary: PbrtSummary,
}

/// Directives that take no geometry and whose arguments are read past.
const IGNORED: [&str; 22] = [
    "Accelerator",
    "AreaLightSource",
    "Attribute",
    "ColorSpace",
    "Film",
    "Integrator",
    "LightSource",
    "MakeNamedMaterial",
    "MakeNamedMedium",
    "Material",
    "MediumInterface",
    "NamedMaterial",
    "Option",
    "PixelFilter",
    "ReverseOrientation",
    "Sampler",
    "SurfaceIntegrator",
    "Texture",
    "TransformTimes",
    "VolumeIntegrator",
    "Renderer",
    "WorldEnd",
];

/// Shapes that are triangle meshes here; everything else is skipped and counted.
const MESH_SHAPES: [&str; 4] = ["trianglemesh", "plymesh", "loopsubdiv", "bilinearmesh"];

impl Parser {
    /// Reads one file (the main one or an include); `from` is the including file and line, for errors.
    fn parse_file(&mut self, path: &Path, gz: bool, from: Option<(&Path, usize, &str)>) -> Result<(), SceneError> {
        let canon = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if let Some((f, line, tok)) = from {
            let err = |msg: String| SceneError::Parse { path: f.into(), loc: Location::Line(line), msg };
            if self.include_stack.contains(&canon) {
                let chain: Vec<String> =
                    self.include_stack.iter().chain([&canon]).map(|p| p.display().to_string()).collect();
                return Err(err(format!("{tok}: include cycle: {}", chain.join(" -> "))));
            }
            if self.include_stack.len() >= MAX_INCLUDE_DEPTH {
                return Err(err(format!("{tok}: includes nested more than {MAX_INCLUDE_DEPTH} deep")));
            }
        }
        let mut bytes = Vec::new();
        let read = open_reader(path, gz).and_then(|mut r| {
            r.read_to_end(&mut bytes).map(|_| ()).map_err(|err| SceneError::Io { path: path.into(), err })
        });
        if let Err(e) = read {
            return Err(match from {
                Some((f, line, tok)) => {
                    SceneError::Parse { path: f.into(), loc: Location::Line(line), msg: format!("{tok}: {e}") }
                }
                None => e,
            });
        }
        self.include_stack.push(canon);
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let r = self.parse_text(path, &dir, &bytes);
        self.include_stack.pop();
        r
    }

    fn parse_text(&mut self, file: &Path, dir: &Path, bytes: &[u8]) -> Result<(), SceneError> {
        let mut lx = Lexer::new(bytes);
        let err = |line: usize, msg: String| SceneError::Parse { path: file.into(), loc: Location::Line(line), msg };
        let lex = |r: Result<_, (usize, String)>| r.map_err(|(l, m)| err(l, m));
        while let Some((tok, line)) = lex(lx.next())? {
            let Tok::Bare(word) = tok else {
                return Err(err(line, format!("expected a directive, got {}", shown(&tok))));
            };
            let mut c = Cursor { lx: &mut lx, file, line, directive: word };
            match word {
                "AttributeBegin" => self.push(Block::Attribute, line),
                "TransformBegin" => self.push(Block::Transform, line),
                "AttributeEnd" => self.pop(Block::Attribute, &c)?,
                "TransformEnd" => self.pop(Block::Transform, &c)?,
                "ObjectBegin" => {
                    let name = c.string()?;
                    if self.object.is_some() {
                        return Err(c.err(format!("ObjectBegin \"{name}\" inside another ObjectBegin")));
                    }
                    self.push(Block::Object, line);
                    self.object = Some((name, Vec::new()));
                }
                "ObjectEnd" => {
                    let Some((name, pieces)) = self.object.take() else {
                        return Err(c.err("ObjectEnd without ObjectBegin".into()));
                    };
                    self.pop(Block::Object, &c)?;
                    self.objects.insert(name, pieces);
                }
                "ObjectInstance" => {
                    let name = c.string()?;
                    let Some(obj) = self.objects.get(&name) else {
                        return Err(c.err(format!("ObjectInstance \"{name}\": no such object")));
                    };
                    let have = self.object.as_ref().map_or(self.pieces.len(), |o| o.1.len());
                    if have + obj.len() > MAX_PIECES {
                        return Err(c.err(format!(
                            "ObjectInstance \"{name}\": more than {MAX_PIECES} shapes after flattening instances"
                        )));
                    }
                    let placed: Vec<Piece> =
                        obj.iter().map(|p| Piece { source: p.source, xf: self.state.ctm * p.xf }).collect();
                    self.summary.instances += 1;
                    match &mut self.object {
                        Some((_, v)) => v.extend(placed),
                        None => {
                            self.summary.shapes += placed.len();
                            self.pieces.extend(placed);
                        }
                    }
                }
                "Identity" => self.apply(|_| DMat4::IDENTITY),
                "Translate" => {
                    let v = c.numbers(3)?;
                    self.apply(|m| m * DMat4::from_translation(DVec3::new(v[0], v[1], v[2])));
                }
                "Scale" => {
                    let v = c.numbers(3)?;
                    self.apply(|m| m * DMat4::from_scale(DVec3::new(v[0], v[1], v[2])));
                }
                "Rotate" => {
                    let v = c.numbers(4)?;
                    let axis = DVec3::new(v[1], v[2], v[3]);
                    if axis.length_squared() == 0.0 || !axis.is_finite() {
                        return Err(c.err("Rotate: the axis must be a non-zero vector".into()));
                    }
                    let r = DMat4::from_axis_angle(axis.normalize(), v[0].to_radians());
                    self.apply(|m| m * r);
                }
                "LookAt" => {
                    let v = c.numbers(9)?;
                    let r = look_at(&v).ok_or_else(|| c.err("LookAt: degenerate eye, target or up".into()))?;
                    self.apply(|m| m * r);
                }
                "Transform" | "ConcatTransform" => {
                    let v = c.matrix()?;
                    let t = DMat4::from_cols_array(&v);
                    if word == "Transform" {
                        self.apply(|_| t);
                    } else {
                        self.apply(|m| m * t);
                    }
                }
                "CoordinateSystem" => {
                    let name = c.string()?;
                    self.named.insert(name, self.state.ctm);
                }
                "CoordSysTransform" => {
                    let name = c.string()?;
                    match self.named.get(&name) {
                        Some(&m) => self.apply(|_| m),
                        None => return Err(c.err(format!("CoordSysTransform: no coordinate system \"{name}\""))),
                    }
                }
                "ActiveTransform" => {
                    let w = c.bare()?;
                    self.state.active = match w {
                        "All" => Active::All,
                        "StartTime" => Active::Start,
                        "EndTime" => Active::End,
                        _ => return Err(c.err(format!("ActiveTransform: expected All, StartTime or EndTime, got {w}"))),
                    };
                }
                "Camera" => {
                    let name = c.string()?;
                    let params = c.params()?;
                    // pbrt names the camera's space; shapes never see this transform (WorldBegin resets it).
                    let inv = self.state.ctm.inverse();
                    if inv.is_finite() {
                        self.named.insert("camera".into(), inv);
                    }
                    self.camera(&name, &params, &inv, file, line);
                }
                "WorldBegin" => {
                    self.state.ctm = DMat4::IDENTITY;
                    self.named.insert("world".into(), DMat4::IDENTITY);
                }
                "Include" | "Import" => {
                    let name = c.string()?;
                    let tok = format!("{word} \"{name}\"");
                    let p = resolve(dir, &self.base, &name);
                    let gz = name.to_ascii_lowercase().ends_with(".gz");
                    self.summary.includes += 1;
                    self.parse_file(&p, gz, Some((file, line, &tok)))?;
                }
                "Shape" => {
                    let name = c.string()?;
                    let params = c.params()?;
                    self.shape(&name, params, &c, dir)?;
                }
                _ if IGNORED.contains(&word) => c.skip()?,
                _ => return Err(err(line, format!("unknown directive {}", shown(&Tok::Bare(word))))),
            }
        }
        Ok(())
    }

    fn push(&mut self, b: Block, line: usize) {
        self.stack.push((b, self.state, line));
    }

    /// Closes the innermost block, which must be of kind `b`.
    fn pop(&mut self, b: Block, c: &Cursor) -> Result<(), SceneError> {
        match self.stack.last() {
            Some(&(top, st, _)) if top == b || (b != Block::Object && top != Block::Object) => {
                // pbrt lets AttributeEnd close a TransformBegin and vice versa (with a warning); so do we.
                self.stack.pop();
                match b {
                    Block::Transform => self.state.ctm = st.ctm,
                    _ => self.state = st,
                }
                Ok(())
            }
            Some(&(top, _, l)) => Err(c.err(format!("{} does not match {top:?}Begin at line {l}", c.directive))),
            None => Err(c.err(format!("{} without a matching Begin", c.directive))),
        }
    }

    /// Changes the current transform, unless only the shutter-close transform is active.
    fn apply(&mut self, f: impl FnOnce(DMat4) -> DMat4) {
        if self.state.active != Active::End {
            self.state.ctm = f(self.state.ctm);
        }
    }

    fn add(&mut self, source: usize) {
        let piece = Piece { source, xf: self.state.ctm };
        match &mut self.object {
            Some((_, v)) => v.push(piece),
            None => {
                self.summary.shapes += 1;
                self.pieces.push(piece);
            }
        }
    }

    /// Records the camera of a `Camera` directive with camera-to-world transform `to_world` (the last
    /// one counts), or why there is none.
    fn camera(&mut self, name: &str, params: &[Param], to_world: &DMat4, file: &Path, line: usize) {
        let at = format!("{} line {line}", file.file_name().unwrap_or(file.as_os_str()).to_string_lossy());
        let tok = format!("Camera \"{}\"", super::quote(name));
        let none = |why: &str| format!("{tok} ({at}) {why}: the standard view is used instead");
        self.summary.camera = None;
        self.summary.camera_note = None;
        if name != "perspective" {
            self.summary.camera_note = Some(none("is not a perspective camera"));
            return;
        }
        // pbrt-v3 also reads "float halffov" (half the angle), which wins when positive.
        let number = |key: &str| -> Result<Option<f64>, ()> {
            match params.iter().rev().find(|p| p.name == key) {
                None => Ok(None),
                Some(Param { ty, values: Values::Nums(v), .. }) if ty == "float" && v.len() == 1 => Ok(Some(v[0])),
                Some(_) => Err(()),
            }
        };
        let fov = match (number("fov"), number("halffov")) {
            (_, Ok(Some(h))) if h > 0.0 => Ok(2.0 * h),
            (Ok(f), Ok(_)) => Ok(f.unwrap_or(90.0)),
            _ => Err(()),
        };
        let Ok(fov) = fov.map(|f| f as f32).and_then(|f| if f > 0.0 && f < 180.0 { Ok(f) } else { Err(()) }) else {
            self.summary.camera_note = Some(none("has a \"float fov\" that is not one number in (0, 180)"));
            return;
        };
        let source = format!("pbrt {tok} ({at})");
        match Camera::from_transform(to_world, 1.0, fov, source) {
            Some(cam) => self.summary.camera = Some(cam),
            None => self.summary.camera_note = Some(none("has a degenerate transform")),
        }
    }

    fn shape(&mut self, name: &str, params: Vec<Param>, c: &Cursor, dir: &Path) -> Result<(), SceneError> {
        if !MESH_SHAPES.contains(&name) {
            *self.summary.skipped.entry(name.to_string()).or_default() += 1;
            return Ok(());
        }
        if name == "loopsubdiv" {
            self.summary.loopsubdiv += 1;
        }
        let tok = format!("Shape \"{name}\"");
        if name == "plymesh" {
            let file = find(&params, "filename", &["string"], c, &tok)?
                .ok_or_else(|| c.err(format!("{tok}: no \"string filename\"")))?;
            let Values::Strs(s) = &file.values else { unreachable!("checked type") };
            let [fname] = &s[..] else {
                return Err(c.at(file.line, format!("{tok}: \"string filename\" must have one value")));
            };
            let path = resolve(dir, &self.base, fname);
            let lower = fname.to_ascii_lowercase();
            let gz = lower.ends_with(".gz");
            if !(lower.ends_with(".ply") || lower.ends_with(".ply.gz")) {
                return Err(c.at(file.line, format!("{tok} \"{fname}\": expected a .ply or .ply.gz file")));
            }
            let key = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
            let id = match self.ply_ids.get(&key) {
                Some(&id) => id,
                None => {
                    let id = self.sources.len();
                    self.sources.push(Source::Ply {
                        path,
                        gz,
                        file: c.file.into(),
                        line: file.line,
                        token: format!("{tok} \"{fname}\""),
                    });
                    self.ply_ids.insert(key, id);
                    id
                }
            };
            self.add(id);
            return Ok(());
        }
        let p = find(&params, "P", &["point", "point3"], c, &tok)?
            .ok_or_else(|| c.err(format!("{tok}: no \"point3 P\"")))?;
        let Values::Nums(xyz) = &p.values else { unreachable!("checked type") };
        if xyz.len() % 3 != 0 {
            return Err(c.at(p.line, format!("{tok}: P has {} numbers, not a multiple of 3", xyz.len())));
        }
        let positions: Vec<Vec3> =
            xyz.chunks_exact(3).map(|v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)).collect();
        if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
            return Err(c.at(p.line, format!("{tok}: P point {i} is not finite in single precision")));
        }
        let n = positions.len();
        let per = if name == "bilinearmesh" { 4 } else { 3 };
        let idx: Vec<u32> = match find(&params, "indices", &["integer"], c, &tok)? {
            Some(ip) => {
                let Values::Nums(v) = &ip.values else { unreachable!("checked type") };
                if v.len() % per != 0 {
                    return Err(c.at(ip.line, format!("{tok}: {} indices, not a multiple of {per}", v.len())));
                }
                let mut out = Vec::with_capacity(v.len());
                for &x in v {
                    if x.fract() != 0.0 || x < 0.0 || x >= n as f64 {
                        return Err(c.at(ip.line, format!("{tok}: index {x} out of range ({n} points)")));
                    }
                    out.push(x as u32);
                }
                out
            }
            None if n == per => (0..per as u32).collect(),
            None => return Err(c.err(format!("{tok}: no \"integer indices\" (needed unless P has {per} points)"))),
        };
        let triangles: Vec<[u32; 3]> = if per == 4 {
            // A bilinear patch's corners are p00, p10, p01, p11: the quad is p00 p10 p11 p01.
            idx.chunks_exact(4).flat_map(|q| [[q[0], q[1], q[3]], [q[0], q[3], q[2]]]).collect()
        } else {
            idx.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect()
        };
        self.sources.push(Source::Inline(Mesh { positions, triangles }));
        self.add(self.sources.len() - 1);
        Ok(())
    }

    /// Reads the PLY files (in parallel) and places every piece in world space, in file order.
    fn finish(mut self) -> Result<(Mesh, PbrtSummary), SceneError> {
        if let Some((name, _)) = &self.object {
            return Err(SceneError::Parse {
                path: self.main.clone(),
                loc: Location::None,
                msg: format!("ObjectBegin \"{name}\" is never closed (truncated file?)"),
            });
        }
        let loaded: Vec<Result<Option<Mesh>, SceneError>> = self
            .sources
            .par_iter()
            .map(|s| match s {
                Source::Inline(_) => Ok(None),
                Source::Ply { path, gz, file, line, token } => {
                    let r = open_reader(path, *gz).and_then(|rd| super::ply::load(path, rd));
                    match r {
                        Ok(m) => Ok(Some(m)),
                        Err(e @ SceneError::Io { .. }) => Err(SceneError::Parse {
                            path: file.clone(),
                            loc: Location::Line(*line),
                            msg: format!("{token}: {e}"),
                        }),
                        Err(e) => Err(e),
                    }
                }
            })
            .collect();
        let mut meshes: Vec<Option<Mesh>> = Vec::with_capacity(loaded.len());
        for r in loaded {
            meshes.push(r?);
        }
        self.summary.ply_files = meshes.iter().filter(|m| m.is_some()).count();
        let mesh_of = |i: usize| -> &Mesh {
            match (&self.sources[i], &meshes[i]) {
                (Source::Inline(m), _) => m,
                (_, Some(m)) => m,
                (Source::Ply { .. }, None) => unreachable!("every PLY source was loaded"),
            }
        };
        let mut out = Mesh::default();
        let (nv, nt) = self.pieces.iter().fold((0, 0), |(v, t), p| {
            let m = mesh_of(p.source);
            (v + m.positions.len(), t + m.triangles.len())
        });
        if u32::try_from(nv).is_err() {
            return Err(SceneError::Parse {
                path: self.main.clone(),
                loc: Location::None,
                msg: format!("too many vertices after flattening instances ({nv})"),
            });
        }
        out.positions.reserve(nv);
        out.triangles.reserve(nt);
        for p in &self.pieces {
            let m = mesh_of(p.source);
            let off = out.positions.len() as u32;
            if p.xf == DMat4::IDENTITY {
                out.positions.extend_from_slice(&m.positions);
            } else {
                out.positions.extend(m.positions.iter().map(|&v| transform_point(&p.xf, v)));
            }
            out.triangles.extend(m.triangles.iter().map(|t| t.map(|i| i + off)));
        }
        Ok((out, self.summary))
    }
}

/// pbrt's point transform: homogeneous, divided by w unless w is 1.
fn transform_point(m: &DMat4, v: Vec3) -> Vec3 {
    let r = *m * DVec4::new(v.x as f64, v.y as f64, v.z as f64, 1.0);
    let p = if r.w == 1.0 { r.truncate() } else { r.truncate() / r.w };
    p.as_vec3()
}

/// pbrt's `LookAt(eye, look, up)`: the world-to-camera transform of a left-handed camera.
fn look_at(v: &[f64]) -> Option<DMat4> {
    let eye = DVec3::new(v[0], v[1], v[2]);
    let dir = (DVec3::new(v[3], v[4], v[5]) - eye).try_normalize()?;
    let up = DVec3::new(v[6], v[7], v[8]).try_normalize()?;
    let right = up.cross(dir).try_normalize()?;
    let new_up = dir.cross(right);
    let cam_to_world = DMat4::from_cols(right.extend(0.0), new_up.extend(0.0), dir.extend(0.0), eye.extend(1.0));
    Some(cam_to_world.inverse())
}

/// A file named in `dir`'s file: relative to it, else relative to the main file's directory.
fn resolve(dir: &Path, base: &Path, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    let local = dir.join(p);
    if local.exists() {
        return local;
    }
    let global = base.join(p);
    if global.exists() { global } else { local }
}

/// The parameter `name`, checked to have one of the types `types`; `None` if absent.
fn find<'p>(
    params: &'p [Param],
    name: &str,
    types: &[&str],
    c: &Cursor,
    tok: &str,
) -> Result<Option<&'p Param>, SceneError> {
    let Some(p) = params.iter().rev().find(|p| p.name == name) else { return Ok(None) };
    if !types.contains(&p.ty.as_str()) {
        return Err(c.at(
            p.line,
            format!("{tok}: parameter \"{} {name}\" has the wrong type (expected {})", p.ty, types.join(" or ")),
        ));
    }
    let ok = match (&p.values, p.ty.as_str()) {
        (Values::Strs(_), "string") => true,
        (Values::Nums(_), "point" | "point3" | "integer") => true,
        (Values::Nums(v), _) if v.is_empty() => true,
        _ => false,
    };
    if !ok {
        return Err(c.at(p.line, format!("{tok}: parameter \"{} {name}\" has values of the wrong type", p.ty)));
    }
    Ok(Some(p))
}

/// The lexer positioned after a directive, with what error messages need.
struct Cursor<'c, 'a> {
    lx: &'c mut Lexer<'a>,
    file: &'c Path,
    line: usize,
    directive: &'a str,
}

impl<'a> Cursor<'_, 'a> {
    fn err(&self, msg: String) -> SceneError {
        self.at(self.line, msg)
    }

    fn at(&self, line: usize, msg: String) -> SceneError {
        SceneError::Parse { path: self.file.into(), loc: Location::Line(line), msg }
    }

    fn lex_err(&self, (line, msg): (usize, String)) -> SceneError {
        self.at(line, msg)
    }

    /// The next token without taking it (cloned: a peeked string is rare and short).
    fn peek(&mut self) -> Result<Option<Tok<'a>>, SceneError> {
        let file = self.file;
        match self.lx.peek() {
            Ok(t) => Ok(t.map(|(t, _)| t.clone())),
            Err((line, msg)) => Err(SceneError::Parse { path: file.into(), loc: Location::Line(line), msg }),
        }
    }

    /// The next token, or an error naming what the directive expected.
    fn token(&mut self, what: &str) -> Result<(Tok<'a>, usize), SceneError> {
        match self.lx.next() {
            Ok(Some(t)) => Ok(t),
            Ok(None) => Err(self.err(format!("{}: unexpected end of file, expected {what}", self.directive))),
            Err(e) => Err(self.lex_err(e)),
        }
    }

    fn string(&mut self) -> Result<String, SceneError> {
        let d = self.directive;
        match self.token("a quoted string")? {
            (Tok::Str(s), _) => Ok(s),
            (t, l) => {
                let msg = format!("{d}: expected a quoted string, got {}", shown(&t));
                Err(self.at(l, msg))
            }
        }
    }

    fn bare(&mut self) -> Result<&'a str, SceneError> {
        let d = self.directive;
        match self.lx.next().map_err(|e| self.lex_err(e))? {
            Some((Tok::Bare(w), _)) => Ok(w),
            Some((t, l)) => Err(self.at(l, format!("{d}: expected a word, got {}", shown(&t)))),
            None => Err(self.err(format!("{d}: unexpected end of file"))),
        }
    }

    fn number(&mut self) -> Result<f64, SceneError> {
        let d = self.directive;
        match self.token("a number")? {
            (Tok::Bare(w), l) => parse_number(w).ok_or_else(|| self.at(l, format!("{d}: expected a number, got {w}"))),
            (t, l) => {
                let msg = format!("{d}: expected a number, got {}", shown(&t));
                Err(self.at(l, msg))
            }
        }
    }

    fn numbers(&mut self, n: usize) -> Result<Vec<f64>, SceneError> {
        (0..n).map(|_| self.number()).collect()
    }

    /// 16 numbers, bracketed or not (pbrt-v3 accepts both).
    fn matrix(&mut self) -> Result<[f64; 16], SceneError> {
        let bracket = matches!(self.peek()?, Some(Tok::Open));
        if bracket {
            self.lx.next().map_err(|e| self.lex_err(e))?;
        }
        let mut m = [0.0; 16];
        for x in &mut m {
            *x = self.number()?;
        }
        if bracket {
            let d = self.directive;
            match self.token("]")? {
                (Tok::Close, _) => {}
                (t, l) => {
                    let msg = format!("{d}: expected ] after 16 numbers, got {}", shown(&t));
                    return Err(self.at(l, msg));
                }
            }
        }
        Ok(m)
    }

    /// Reads `"type name" value` pairs while the next token is a quoted string.
    fn params(&mut self) -> Result<Vec<Param>, SceneError> {
        let mut out = Vec::new();
        loop {
            let Some(Tok::Str(_)) = self.peek()? else { return Ok(out) };
            let Some((Tok::Str(decl), line)) = self.lx.next().map_err(|e| self.lex_err(e))? else {
                unreachable!("peeked a string")
            };
            let words: Vec<&str> = decl.split_whitespace().collect();
            let [ty, name] = words[..] else {
                return Err(self.at(
                    line,
                    format!("{}: bad parameter declaration \"{decl}\" (expected \"type name\")", self.directive),
                ));
            };
            let (ty, name) = (ty.to_string(), name.to_string());
            let values = self.values(&decl)?;
            out.push(Param { ty, name, values, line });
        }
    }

    /// A parameter's value: one token or a bracketed list, all numbers, all strings or all booleans.
    fn values(&mut self, decl: &str) -> Result<Values, SceneError> {
        let d = self.directive;
        let (first, line) = self.token("a parameter value")?;
        let mut nums = Vec::new();
        let mut strs = Vec::new();
        let mut bools = 0usize;
        let mut push = |t: Tok, l: usize| -> Result<(), (usize, String)> {
            match t {
                Tok::Str(s) => strs.push(s),
                Tok::Bare("true" | "false") => bools += 1,
                Tok::Bare(w) => match parse_number(w) {
                    Some(x) => nums.push(x),
                    None => return Err((l, format!("{d}: \"{decl}\": expected a value, got {w}"))),
                },
                t => return Err((l, format!("{d}: \"{decl}\": unexpected {}", shown(&t)))),
            }
            Ok(())
        };
        match first {
            Tok::Open => loop {
                let (t, l) = self.token("] to close the parameter list")?;
                if t == Tok::Close {
                    break;
                }
                push(t, l).map_err(|e| self.lex_err(e))?;
            },
            Tok::Close => return Err(self.at(line, format!("{d}: \"{decl}\": unexpected ]"))),
            t => push(t, line).map_err(|e| self.lex_err(e))?,
        }
        match (nums.is_empty(), strs.is_empty(), bools == 0) {
            (_, true, true) => Ok(Values::Nums(nums)),
            (true, false, true) => Ok(Values::Strs(strs)),
            (true, true, false) => Ok(Values::Bools),
            _ => Err(self.at(line, format!("{d}: \"{decl}\": values mix numbers, strings and booleans"))),
        }
    }

    /// Reads past an ignored directive's arguments: everything up to the next directive word.
    fn skip(&mut self) -> Result<(), SceneError> {
        loop {
            match self.peek()? {
                None => return Ok(()),
                Some(Tok::Bare(w)) if starts_directive(w) => return Ok(()),
                Some(_) => {
                    self.lx.next().map_err(|e| self.lex_err(e))?;
                }
            }
        }
    }
}

/// Whether a bare word begins a directive (a letter, and not a boolean value).
fn starts_directive(w: &str) -> bool {
    w.as_bytes().first().is_some_and(u8::is_ascii_alphabetic) && w != "true" && w != "false"
}

/// A number as pbrt writes them (no `inf`/`nan` words: those are not numbers in a scene file).
fn parse_number(w: &str) -> Option<f64> {
    let b = w.as_bytes().first()?;
    if !(b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.')) {
        return None;
    }
    w.parse::<f64>().ok().filter(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Vec<Tok<'_>> {
        let mut lx = Lexer::new(s.as_bytes());
        let mut v = Vec::new();
        while let Some((t, _)) = lx.next().unwrap() {
            v.push(t);
        }
        v
    }

    #[test]
    fn lexer_splits_brackets_strings_and_comments() {
        let t = toks("Shape \"a b\"[1 -2.5e1]# c\n\"x\\\"y\"");
        assert_eq!(
            t,
            vec![
                Tok::Bare("Shape"),
                Tok::Str("a b".into()),
                Tok::Open,
                Tok::Bare("1"),
                Tok::Bare("-2.5e1"),
                Tok::Close,
                Tok::Str("x\"y".into())
            ]
        );
    }

    #[test]
    fn lexer_counts_lines_and_reports_unterminated_string() {
        let mut lx = Lexer::new(b"a\n\n\"open");
        assert_eq!(lx.next().unwrap(), Some((Tok::Bare("a"), 1)));
        assert_eq!(lx.next().unwrap_err(), (3, "unterminated string".to_string()));
    }

    #[test]
    fn look_at_maps_eye_to_origin_and_target_to_plus_z() {
        let m = look_at(&[1.0, 2.0, 3.0, 1.0, 2.0, 5.0, 0.0, 1.0, 0.0]).unwrap();
        assert!(m.transform_point3(DVec3::new(1.0, 2.0, 3.0)).length() < 1e-12);
        assert!((m.transform_point3(DVec3::new(1.0, 2.0, 5.0)) - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-12);
    }
}
