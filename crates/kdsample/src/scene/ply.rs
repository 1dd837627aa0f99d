//! PLY (ASCII, binary little and big endian) via ply-rs-bw, read one element at a time into small
//! typed structs (3-5x faster than ply-rs's hash-map elements) so that every error can name its element.
//! The header is rewritten before ply-rs sees it, to accept what other readers accept: free-text lines
//! (old exporters' `Created by ...`) become comments, CR line ends and a byte-order mark are dropped.
//! A file without faces is a point cloud.
use std::io::{BufRead, Cursor, Read};
use std::path::Path;

use glam::Vec3;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{BeginList, ElementDef, Encoding, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType};

use super::{Location, Mesh, SceneError, quote, warn};

/// A header line that is not PLY grammar: its number and text.
type FreeLine = (usize, String);

/// Header lines ply-rs understands, by first word.
const GRAMMAR: [&str; 7] = ["ply", "format", "comment", "obj_info", "element", "property", "end_header"];

/// Longest header we read before giving up (real headers are a few hundred bytes).
const MAX_HEADER: usize = 1 << 20;

/// Reads the header up to `end_header` and rewrites it for ply-rs: one line per original line (so line
/// numbers stay right), `\n` ends, free text turned into comments (counted, with a warning). Also
/// returns the first free-text line (number and text), which a header error may be about.
fn filter_header(path: &Path, reader: &mut dyn BufRead) -> Result<(Vec<u8>, Option<FreeLine>), SceneError> {
    let mut first_free = None;
    let parse = |line: usize, msg: String| SceneError::Parse { path: path.into(), loc: Location::Line(line), msg };
    let mut out = Vec::new();
    let mut raw = Vec::new();
    let (mut free_text, mut crlf) = (0usize, false);
    for lineno in 1.. {
        raw.clear();
        let n = reader
            .take((MAX_HEADER + 1 - out.len().min(MAX_HEADER)) as u64)
            .read_until(b'\n', &mut raw)
            .map_err(|err| SceneError::Io { path: path.into(), err })?;
        if n == 0 {
            return Err(parse(lineno, "PLY header ends without 'end_header'".into()));
        }
        if out.len() + n > MAX_HEADER {
            return Err(parse(lineno, "PLY header longer than 1 MB without 'end_header'".into()));
        }
        let mut line = raw.as_slice();
        line = line.strip_suffix(b"\n").unwrap_or(line);
        if let Some(l) = line.strip_suffix(b"\r") {
            line = l;
            crlf = true;
        }
        if lineno == 1 {
            line = line.strip_prefix(b"\xef\xbb\xbf").unwrap_or(line);
        }
        let Ok(text) = std::str::from_utf8(line) else {
            if lineno == 1 {
                return Err(parse(1, "not a PLY file (it does not start with 'ply')".into()));
            }
            // Non-UTF-8 free text (a Latin-1 comment, say) is as harmless as any other.
            free_text += 1;
            out.extend_from_slice(b"comment\n");
            continue;
        };
        let first = text.split_ascii_whitespace().next().unwrap_or("");
        if lineno == 1 {
            if first != "ply" || text.trim() != "ply" {
                return Err(parse(1, format!("not a PLY file (first line '{}', expected 'ply')", quote(text))));
            }
        } else if !GRAMMAR.contains(&first) {
            // Blank or free text: keep the line (for numbering) as a comment.
            if !text.trim().is_empty() {
                free_text += 1;
                first_free.get_or_insert((lineno, text.to_string()));
            }
            out.extend_from_slice(b"comment\n");
            continue;
        }
        out.extend_from_slice(text.trim_end().as_bytes());
        out.push(b'\n');
        if first == "end_header" {
            break;
        }
    }
    let mut notes = Vec::new();
    if free_text > 0 {
        notes.push(format!("{free_text} header line(s) that are neither comment nor PLY grammar read as comments"));
    }
    if crlf {
        notes.push("CR LF line ends".to_string());
    }
    if !notes.is_empty() {
        warn(path, &format!("lenient PLY header: {}", notes.join("; ")));
    }
    Ok((out, first_free))
}

/// Names under which the face's vertex index list may appear.
const INDEX_NAMES: [&str; 2] = ["vertex_indices", "vertex_index"];

/// Longest ply-rs message we pass on (they quote the offending line, which may be garbage).
const MAX_MSG: usize = 300;

/// Reads a PLY mesh: `vertex` x, y, z of any numeric type, `face` index lists of any integer type.
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let parse = |loc: Location, msg: String| SceneError::Parse { path: path.into(), loc, msg };
    let (header_text, first_free) = filter_header(path, &mut reader)?;
    let lines: Vec<&str> = std::str::from_utf8(&header_text).unwrap_or_default().lines().collect();
    let chained: Box<dyn BufRead> = Box::new(Cursor::new(header_text.clone()).chain(reader));
    let mut reader = Reader::new(chained);
    let header = Parser::<Skip>::new().read_header(&mut reader).map_err(|e| match e.line() {
        Some(n) => {
            let line = lines.get(n.saturating_sub(1)).copied().unwrap_or("");
            parse(Location::Line(n), format!("malformed PLY header line '{}'", quote(line)))
        }
        // A required line missing: perhaps it was misspelt into free text.
        None => match &first_free {
            Some((n, line)) => parse(
                Location::Line(*n),
                format!(
                    "malformed PLY header ({}); this line is not PLY grammar: '{}'",
                    tidy(&e.to_string()),
                    quote(line)
                ),
            ),
            None => parse(Location::None, format!("malformed PLY header: {}", tidy(&e.to_string()))),
        },
    })?;

    let vertex_def =
        header.elements.get("vertex").ok_or_else(|| parse(Location::None, "no 'vertex' element".into()))?;
    for axis in ["x", "y", "z"] {
        match vertex_def.properties.get(axis).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(_)) => {}
            Some(PropertyType::List(..)) => {
                return Err(parse(Location::None, format!("vertex property '{axis}' is a list, expected a number")));
            }
            None => return Err(parse(Location::None, format!("vertex element has no '{axis}' property"))),
        }
    }
    // Without faces the file is a point cloud (the caller decides whether that will do).
    if let Some(face_def) = header.elements.get("face").filter(|f| f.count > 0) {
        match INDEX_NAMES.iter().find_map(|n| face_def.properties.get(*n)).map(|p| &p.data_type) {
            Some(PropertyType::List(_, ScalarType::Float | ScalarType::Double)) | Some(PropertyType::Scalar(_)) => {
                return Err(parse(Location::None, "face vertex indices must be a list of integers".into()));
            }
            Some(PropertyType::List(..)) => {}
            None => return Err(parse(Location::None, "face element has no 'vertex_indices' list".into())),
        }
    }
    let vertex_count = vertex_def.count;
    if u32::try_from(vertex_count).is_err() {
        return Err(parse(Location::None, format!("too many vertices ({vertex_count})")));
    }

    let mut payload = Payload { encoding: header.encoding, next_line: reader.line(), path };
    let mut mesh = Mesh::default();
    for (name, def) in &header.elements {
        match name.as_str() {
            "vertex" if header.encoding != Encoding::Ascii && fixed_layout(def).is_some() => {
                let big = header.encoding == Encoding::BinaryBigEndian;
                fast::vertices(path, reader.get_mut(), def, big, &mut mesh.positions)?;
            }
            "face" if header.encoding != Encoding::Ascii && fast::index_list(def).is_some() => {
                let big = header.encoding == Encoding::BinaryBigEndian;
                fast::faces(path, reader.get_mut(), def, big, vertex_count, &mut mesh.triangles)?;
            }
            "vertex" => {
                mesh.positions.reserve(def.count.min(1 << 20));
                payload.read::<Vertex>(&mut reader, def, |i, v| {
                    let p = Vec3::from_array(v.0);
                    if !p.is_finite() {
                        return Err(SceneError::NonFinite { path: path.into(), loc: element("vertex", i) });
                    }
                    mesh.positions.push(p);
                    Ok(())
                })?;
            }
            "face" => {
                mesh.triangles.reserve(def.count.min(1 << 20));
                payload
                    .read::<Face>(&mut reader, def, |i, f| f.triangulate(path, i, vertex_count, &mut mesh.triangles))?;
            }
            // Binary elements without properties occupy no bytes; skipping them avoids looping over a huge count.
            _ if def.properties.is_empty() && header.encoding != Encoding::Ascii => {}
            _ => payload.read::<Skip>(&mut reader, def, |_, _| Ok(()))?,
        }
    }
    if mesh.triangles.is_empty() && mesh.positions.is_empty() {
        return Err(SceneError::NoFaces { path: path.into() });
    }
    Ok(mesh)
}

fn element(name: &str, i: usize) -> Location {
    Location::Element(name.into(), i)
}

/// One-line, bounded version of a (multi-line, possibly huge) ply-rs message, in our words: its first
/// sentence, the offending value if it names one, and none of the `Debug` dumps it appends.
fn tidy(msg: &str) -> String {
    let first = msg.split("\n\t").next().unwrap_or("").trim();
    let first = first.split_once(": ").filter(|(l, _)| l.starts_with("Line ")).map_or(first, |(_, m)| m);
    let first = match first {
        "Couldn't parse element line." => "malformed element",
        "Parse error." => "malformed number",
        // ply-rs's words for a value that is not there or not of the header's type (`List(UChar, UInt)`).
        m if m.starts_with("Expected element of type") && m.ends_with("found nothing") => {
            "too few values for the header's properties (the file may be cut short)"
        }
        m if m.starts_with("Expected element of type") => "a value does not have the header's type",
        m if m.starts_with("Expected ") && m.contains(" list elements, but found only") => {
            "a list holds fewer values than its length says"
        }
        m if m.contains('{') || m.contains("Error") => "malformed element",
        m => m,
    };
    let value = msg.split("\n\tValue: '").nth(1).and_then(|v| v.split('\'').next());
    let msg = match value {
        Some(v) => format!("{} '{}'", first.trim_end_matches('.'), quote(v)),
        None => first.to_string(),
    };
    let mut out = msg.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ");
    if out.len() > MAX_MSG {
        let mut cut = MAX_MSG;
        while !out.is_char_boundary(cut) {
            cut -= 1;
        }
        out.truncate(cut);
        out.push_str("...");
    }
    out
}

/// Where the payload starts and how it is encoded; reads elements one at a time.
struct Payload<'a> {
    encoding: Encoding,
    /// Line number of the next ASCII payload line (for messages).
    next_line: usize,
    path: &'a Path,
}

impl Payload<'_> {
    /// Reads all `def.count` elements of one kind, handing each to `each` with its index.
    fn read<E: PropertyAccess>(
        &mut self,
        reader: &mut Reader<Box<dyn BufRead>>,
        def: &ElementDef,
        mut each: impl FnMut(usize, E) -> Result<(), SceneError>,
    ) -> Result<(), SceneError> {
        let parser = Parser::<E>::new();
        let (name, path) = (def.name.as_str(), self.path);
        let err = |i: usize, msg: String| SceneError::Parse { path: path.into(), loc: element(name, i), msg };
        let eof = |i: usize| err(i, format!("file ends early: {} of {} '{name}' elements read", i, def.count));
        let mut line = String::new();
        for i in 0..def.count {
            let e = match self.encoding {
                Encoding::Ascii => {
                    line.clear();
                    let lineno = self.next_line;
                    match reader.get_mut().read_line(&mut line) {
                        Ok(0) => return Err(eof(i)),
                        Ok(_) => {}
                        Err(e) => return Err(err(i, format!("line {lineno}: {e}"))),
                    }
                    self.next_line += 1;
                    if !line.ends_with('\n') {
                        warn(path, "lenient PLY: the last line has no line end");
                    }
                    match parser.read_ascii_element(&line, def) {
                        Ok(e) => Ok(e),
                        Err(e) => return Err(err(i, format!("line {lineno}: {}", tidy(&e.to_string())))),
                    }
                }
                Encoding::BinaryLittleEndian => parser.read_little_endian_element(reader.get_mut(), def),
                Encoding::BinaryBigEndian => parser.read_big_endian_element(reader.get_mut(), def),
            };
            let e = match e {
                Ok(e) => e,
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Err(eof(i)),
                Err(e) => return Err(err(i, tidy(&e.to_string()))),
            };
            each(i, e)?;
        }
        Ok(())
    }
}

/// An element whose contents we do not need.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

/// A vertex: its position, from properties x, y, z of any numeric type.
struct Vertex([f32; 3]);

impl Vertex {
    fn set(&mut self, name: &str, value: f32) -> PropertyAccessResult {
        let axis = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.0[axis] = value;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Vertex([0.0; 3])
    }
    fn set_char(&mut self, name: &str, v: i8) -> PropertyAccessResult {
        self.set(name, v.into())
    }
    fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
        self.set(name, v.into())
    }
    fn set_short(&mut self, name: &str, v: i16) -> PropertyAccessResult {
        self.set(name, v.into())
    }
    fn set_ushort(&mut self, name: &str, v: u16) -> PropertyAccessResult {
        self.set(name, v.into())
    }
    fn set_int(&mut self, name: &str, v: i32) -> PropertyAccessResult {
        self.set(name, v as f32)
    }
    fn set_uint(&mut self, name: &str, v: u32) -> PropertyAccessResult {
        self.set(name, v as f32)
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        self.set(name, v)
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        // Doubles beyond f32 range become infinite and are rejected as non-finite.
        self.set(name, v as f32)
    }
}

/// A face's vertex index list, stored in the file's own integer type (filled in place, no conversion).
#[derive(Default)]
enum Face {
    #[default]
    Missing,
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
}

/// Implements `begin_list_*` for one integer type: fill our list if it is the index list, else ignore.
macro_rules! begin_index_list {
    ($fn:ident, $variant:ident, $ty:ty) => {
        fn $fn(&mut self, name: &str, _len: usize) -> BeginList<'_, $ty> {
            if !INDEX_NAMES.contains(&name) {
                return BeginList::UseSetter;
            }
            *self = Face::$variant(Vec::new());
            match self {
                Face::$variant(list) => BeginList::Fill(list),
                _ => BeginList::UnsupportedType,
            }
        }
    };
}

impl PropertyAccess for Face {
    fn new() -> Self {
        Face::Missing
    }
    begin_index_list!(begin_list_char, I8, i8);
    begin_index_list!(begin_list_uchar, U8, u8);
    begin_index_list!(begin_list_short, I16, i16);
    begin_index_list!(begin_list_ushort, U16, u16);
    begin_index_list!(begin_list_int, I32, i32);
    begin_index_list!(begin_list_uint, U32, u32);
}

impl Face {
    /// Appends the face's fan triangulation, checking its size and indices.
    fn triangulate(&self, path: &Path, face: usize, n: usize, out: &mut Vec<[u32; 3]>) -> Result<(), SceneError> {
        match self {
            Face::Missing => fan::<u8>(&[], path, face, n, out),
            Face::I8(l) => fan(l, path, face, n, out),
            Face::U8(l) => fan(l, path, face, n, out),
            Face::I16(l) => fan(l, path, face, n, out),
            Face::U16(l) => fan(l, path, face, n, out),
            Face::I32(l) => fan(l, path, face, n, out),
            Face::U32(l) => fan(l, path, face, n, out),
        }
    }
}

/// Fan-triangulates polygon `list` (face number `face`) over `n` vertices into `out`.
fn fan<T: Copy + Into<i64>>(
    list: &[T],
    path: &Path,
    face: usize,
    n: usize,
    out: &mut Vec<[u32; 3]>,
) -> Result<(), SceneError> {
    if list.len() < 3 {
        let msg = format!("face has {} vertices (need at least 3)", list.len());
        return Err(SceneError::Parse { path: path.into(), loc: element("face", face), msg });
    }
    let index = |k: usize| {
        let i: i64 = list[k].into();
        // `n` fits in u32 (checked against the header), so any in-range index does too.
        match u32::try_from(i) {
            Ok(v) if (v as usize) < n => Ok(v),
            _ => Err(SceneError::IndexOutOfRange { path: path.into(), loc: element("face", face), index: i, count: n }),
        }
    };
    let first = index(0)?;
    let mut prev = index(1)?;
    for k in 2..list.len() {
        let next = index(k)?;
        out.push([first, prev, next]);
        prev = next;
    }
    Ok(())
}

/// Size in bytes of a binary scalar.
fn scalar_size(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// For an element of scalar properties only: its size in bytes and the offset and type of x, y, z.
fn fixed_layout(def: &ElementDef) -> Option<(usize, [(usize, ScalarType); 3])> {
    let mut offset = 0;
    let mut axes: [Option<(usize, ScalarType)>; 3] = [None, None, None];
    for p in def.properties.values() {
        let PropertyType::Scalar(t) = &p.data_type else { return None };
        if let Some(k) = ["x", "y", "z"].iter().position(|a| *a == p.name) {
            axes[k] = Some((offset, t.clone()));
        }
        offset += scalar_size(t);
    }
    let [Some(x), Some(y), Some(z)] = axes else { return None };
    Some((offset, [x, y, z]))
}

/// Binary payloads of the common layouts read in bulk, without ply-rs's per-property calls: vertices of
/// scalar properties only (a fixed stride) and faces whose only property is the index list. Messages
/// are those of the general path.
mod fast {
    use super::*;

    /// Elements per bulk read.
    const CHUNK: usize = 1 << 16;

    fn eof(path: &Path, def: &ElementDef, i: usize) -> SceneError {
        let msg = format!("file ends early: {i} of {} '{}' elements read", def.count, def.name);
        SceneError::Parse { path: path.into(), loc: element(&def.name, i), msg }
    }

    /// Reads one scalar of type `t` at the start of `b` as f64 (x, y, z) or i64 (counts and indices).
    fn get(b: &[u8], t: &ScalarType, big: bool) -> f64 {
        macro_rules! num {
            ($ty:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if big { <$ty>::from_be_bytes(a) } else { <$ty>::from_le_bytes(a) }) as f64
            }};
        }
        match t {
            ScalarType::Char => num!(i8, 1),
            ScalarType::UChar => num!(u8, 1),
            ScalarType::Short => num!(i16, 2),
            ScalarType::UShort => num!(u16, 2),
            ScalarType::Int => num!(i32, 4),
            ScalarType::UInt => num!(u32, 4),
            ScalarType::Float => num!(f32, 4),
            ScalarType::Double => num!(f64, 8),
        }
    }

    /// Reads up to `want` bytes (fewer only at the end of the file).
    fn fill(path: &Path, reader: &mut dyn BufRead, buf: &mut Vec<u8>, want: usize) -> Result<(), SceneError> {
        buf.clear();
        reader.take(want as u64).read_to_end(buf).map_err(|err| SceneError::Io { path: path.into(), err })?;
        Ok(())
    }

    pub(super) fn vertices(
        path: &Path,
        reader: &mut dyn BufRead,
        def: &ElementDef,
        big: bool,
        out: &mut Vec<Vec3>,
    ) -> Result<(), SceneError> {
        let Some((stride, axes)) = fixed_layout(def) else { return Ok(()) };
        out.reserve(def.count.min(1 << 20));
        let mut buf = Vec::new();
        let mut i = 0;
        while i < def.count {
            let n = (def.count - i).min(CHUNK);
            fill(path, reader, &mut buf, n * stride)?;
            for e in buf.chunks_exact(stride.max(1)) {
                let p = Vec3::from_array(axes.clone().map(|(o, t)| get(&e[o..], &t, big) as f32));
                if !p.is_finite() {
                    return Err(SceneError::NonFinite { path: path.into(), loc: element("vertex", i) });
                }
                out.push(p);
                i += 1;
            }
            if buf.len() < n * stride {
                return Err(eof(path, def, i));
            }
        }
        Ok(())
    }

    /// The count and index types if the element's only property is the index list.
    pub(super) fn index_list(def: &ElementDef) -> Option<(ScalarType, ScalarType)> {
        let mut props = def.properties.values();
        let (Some(p), None) = (props.next(), props.next()) else { return None };
        match &p.data_type {
            PropertyType::List(c, i) if INDEX_NAMES.contains(&p.name.as_str()) => Some((c.clone(), i.clone())),
            _ => None,
        }
    }

    pub(super) fn faces(
        path: &Path,
        reader: &mut dyn BufRead,
        def: &ElementDef,
        big: bool,
        n: usize,
        out: &mut Vec<[u32; 3]>,
    ) -> Result<(), SceneError> {
        let Some((count_ty, index_ty)) = index_list(def) else { return Ok(()) };
        let (cs, is) = (scalar_size(&count_ty), scalar_size(&index_ty));
        out.reserve(def.count.min(1 << 20));
        let mut list: Vec<i64> = Vec::new();
        let mut head = [0u8; 8];
        let mut body = Vec::new();
        let read = |reader: &mut dyn BufRead, buf: &mut [u8]| match reader.read_exact(buf) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
            Err(err) => Err(SceneError::Io { path: path.into(), err }),
        };
        for f in 0..def.count {
            if !read(reader, &mut head[..cs])? {
                return Err(eof(path, def, f));
            }
            let len = get(&head, &count_ty, big);
            if !(0.0..=(1 << 20) as f64).contains(&len) {
                let msg = format!("face lists {len} vertices");
                return Err(SceneError::Parse { path: path.into(), loc: element("face", f), msg });
            }
            let len = len as usize;
            body.resize(len * is, 0);
            if !read(reader, &mut body)? {
                let msg = format!("Expected {len} list elements, but the file ends early");
                return Err(SceneError::Parse { path: path.into(), loc: element("face", f), msg });
            }
            list.clear();
            list.extend(body.chunks_exact(is).map(|b| get(b, &index_ty, big) as i64));
            super::fan(&list, path, f, n, out)?;
        }
        Ok(())
    }
}
