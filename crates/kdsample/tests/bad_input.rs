//! Scene loading on bad and unusual input: every error names the file and where, and nothing panics.
//!
//! Fixtures are written at run time into a fresh directory under the system temp dir.

mod common;

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use kdsample::scene::{Scene, SceneError};

// ---------------------------------------------------------------------------------------------
// Helpers

/// A scratch directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("kdsample-bad-input-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    /// Writes `bytes` to `name` in the directory and returns its path as a string.
    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> String {
        let path = self.0.join(name);
        std::fs::write(&path, bytes).expect("write fixture");
        path.to_str().expect("utf-8 temp path").to_string()
    }

    /// Writes `bytes` (gzipped when `name` ends in .gz) and loads it.
    fn load(&self, name: &str, bytes: impl AsRef<[u8]>) -> Result<Scene, SceneError> {
        let bytes = bytes.as_ref();
        let path = if name.to_ascii_lowercase().ends_with(".gz") {
            self.write(name, gzip(bytes))
        } else {
            self.write(name, bytes)
        };
        Scene::load(&path)
    }

    /// Like `load` but expects an error and returns its message.
    fn load_err(&self, name: &str, bytes: impl AsRef<[u8]>) -> String {
        match self.load(name, bytes) {
            Ok(s) => panic!("{name}: expected an error, got {} triangles", s.triangles.len()),
            Err(e) => e.to_string(),
        }
    }

    fn load_ok(&self, name: &str, bytes: impl AsRef<[u8]>) -> Scene {
        self.load(name, bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(bytes).expect("gzip");
    enc.finish().expect("gzip")
}

fn assert_contains(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "error message {msg:?} does not contain {p:?}");
    }
}

/// Deterministic pseudo-random numbers (splitmix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
    /// Text made of tokens that the parsers care about, to get past their first checks.
    fn tokens(&mut self, n: usize, alphabet: &[&str]) -> String {
        (0..n).map(|_| alphabet[self.below(alphabet.len())]).collect()
    }
}

/// Triangle corners of a scene, for comparing meshes independent of vertex order.
fn soup(s: &Scene) -> Vec<[[f32; 3]; 3]> {
    s.triangle_soup().iter().map(|t| t.map(|p| p.to_array())).collect()
}

// ---------------------------------------------------------------------------------------------
// Fixtures

/// A square pyramid: a quad base and four triangles (6 triangles after fan triangulation).
const PYRAMID_V: [[f64; 3]; 5] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 1.0]];

fn pyramid_faces() -> Vec<Vec<i64>> {
    vec![vec![0, 3, 2, 1], vec![0, 1, 4], vec![1, 2, 4], vec![2, 3, 4], vec![3, 0, 4]]
}

const PYRAMID_OBJ: &str = "# pyramid
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0.5 0.5 1
f 1 4 3 2
f 1 2 5
f 2 3 5
f 3 4 5
f 4 1 5
";

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Enc {
    Ascii,
    Le,
    Be,
}

const ENCODINGS: [Enc; 3] = [Enc::Ascii, Enc::Le, Enc::Be];

impl Enc {
    fn header_name(self) -> &'static str {
        match self {
            Enc::Ascii => "ascii",
            Enc::Le => "binary_little_endian",
            Enc::Be => "binary_big_endian",
        }
    }
}

/// A PLY file to write: vertex coordinates and face lists with chosen property types.
#[derive(Clone)]
struct Ply {
    enc: Enc,
    coord: &'static str,
    count_ty: &'static str,
    index_ty: &'static str,
    index_name: &'static str,
    verts: Vec<[f64; 3]>,
    faces: Vec<Vec<i64>>,
}

impl Ply {
    fn pyramid(enc: Enc) -> Ply {
        Ply {
            enc,
            coord: "float",
            count_ty: "uchar",
            index_ty: "int",
            index_name: "vertex_indices",
            verts: PYRAMID_V.to_vec(),
            faces: pyramid_faces(),
        }
    }

    fn header(&self) -> String {
        let c = self.coord;
        format!(
            "ply\nformat {} 1.0\ncomment written by tests/bad_input.rs\nelement vertex {}\n\
             property {c} x\nproperty {c} y\nproperty {c} z\nelement face {}\n\
             property list {} {} {}\nend_header\n",
            self.enc.header_name(),
            self.verts.len(),
            self.faces.len(),
            self.count_ty,
            self.index_ty,
            self.index_name
        )
    }

    fn bytes(&self) -> Vec<u8> {
        let mut out = self.header().into_bytes();
        for v in &self.verts {
            for &c in v {
                put(&mut out, self.enc, self.coord, c);
            }
            if self.enc == Enc::Ascii {
                out.push(b'\n');
            }
        }
        for f in &self.faces {
            put(&mut out, self.enc, self.count_ty, f.len() as f64);
            for &i in f {
                put(&mut out, self.enc, self.index_ty, i as f64);
            }
            if self.enc == Enc::Ascii {
                out.push(b'\n');
            }
        }
        out
    }
}

/// Appends one value of PLY type `ty` in encoding `enc`.
fn put(out: &mut Vec<u8>, enc: Enc, ty: &str, v: f64) {
    macro_rules! bin {
        ($t:ty) => {{
            let x = v as $t;
            out.extend_from_slice(&if enc == Enc::Be { x.to_be_bytes() } else { x.to_le_bytes() });
        }};
    }
    if enc == Enc::Ascii {
        out.extend_from_slice(format!("{v} ").as_bytes());
        return;
    }
    match ty {
        "char" | "int8" => bin!(i8),
        "uchar" | "uint8" => bin!(u8),
        "short" | "int16" => bin!(i16),
        "ushort" | "uint16" => bin!(u16),
        "int" | "int32" => bin!(i32),
        "uint" | "uint32" => bin!(u32),
        "float" | "float32" => bin!(f32),
        "double" | "float64" => bin!(f64),
        _ => panic!("unknown PLY type {ty}"),
    }
}

/// The byte offset where the PLY payload starts (just after `end_header\n`).
fn payload_start(bytes: &[u8]) -> usize {
    let marker = b"end_header\n";
    bytes.windows(marker.len()).position(|w| w == marker).expect("end_header") + marker.len()
}

// ---------------------------------------------------------------------------------------------
// Missing files and unknown formats

#[test]
fn missing_file_error_names_the_path_for_every_format() {
    let dir = TempDir::new();
    for name in ["absent.obj", "absent.ply", "absent.obj.gz", "absent.ply.gz", "ABSENT.PLY"] {
        let path = dir.0.join(name);
        let err = Scene::load(path.to_str().unwrap()).unwrap_err();
        assert!(matches!(err, SceneError::Io { .. }), "{name}: {err:?}");
        assert_contains(&err.to_string(), &[path.to_str().unwrap(), "cannot read"]);
    }
}

#[test]
fn unknown_extension_is_rejected_naming_the_file() {
    let dir = TempDir::new();
    for name in ["mesh.gz", "mesh.obj.zip", "mesh", "mesh.objx", "obj", "ply.gz"] {
        let path = dir.write(name, PYRAMID_OBJ);
        let err = Scene::load(&path).unwrap_err();
        assert!(matches!(err, SceneError::UnknownFormat { .. }), "{name}: {err:?}");
        assert_contains(&err.to_string(), &[&path, "unknown scene format"]);
    }
}

#[test]
fn extension_detection_ignores_case() {
    let dir = TempDir::new();
    assert_eq!(dir.load_ok("UPPER.OBJ", PYRAMID_OBJ).triangles.len(), 6);
    assert_eq!(dir.load_ok("UPPER.PLY.GZ", Ply::pyramid(Enc::Le).bytes()).triangles.len(), 6);
}

// ---------------------------------------------------------------------------------------------
// OBJ: errors

#[test]
fn obj_malformed_number_names_file_and_line() {
    let dir = TempDir::new();
    for name in ["bad.obj", "bad.obj.gz"] {
        let msg = dir.load_err(name, "v 0 0 0\nv 1 0 0\nv 0 1x 0\nf 1 2 3\n");
        assert_contains(&msg, &[name, &format!("{name}:3:"), "malformed vertex coordinate '1x'"]);

        let msg = dir.load_err(name, "v 0 0 0\nv 1 0 0\nv 0 1 0\n\n# comment\nf 1 2 three\n");
        assert_contains(&msg, &[&format!("{name}:6:"), "malformed face index 'three'"]);
    }
}

#[test]
fn obj_malformed_lines_name_their_line() {
    let dir = TempDir::new();
    let base = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let cases = [
        ("v 1 2\n", "vertex has 2 numbers"),
        ("v 1 2 3 4 5\n", "vertex has 5 numbers"),
        ("v 1 2 3 0\n", "weight w is zero"),
        ("v 1 2 3 w\n", "malformed vertex weight"),
        ("vt 0.5\n", "texture coordinate needs 2 numbers"),
        ("vn 0 0 q\n", "malformed normal 'q'"),
        ("f\n", "face with no vertices"),
        ("f 1/2/3/4 2 3\n", "malformed face vertex '1/2/3/4'"),
        ("f /1 2 3\n", "malformed face vertex '/1'"),
        ("f 1 2 99999999999999999999\n", "malformed face index"),
    ];
    for (line, what) in cases {
        let msg = dir.load_err("bad.obj", format!("{base}{line}f 1 2 3\n"));
        assert_contains(&msg, &["bad.obj:4:", what]);
    }
}

#[test]
fn obj_face_index_out_of_range_names_line_and_index() {
    let dir = TempDir::new();
    let base = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    for name in ["range.obj", "range.obj.gz"] {
        for (face, index) in [("f 1 2 4", "4"), ("f 0 1 2", "0"), ("f -1 -2 -4", "-4"), ("f 1 2 -9", "-9")] {
            let msg = dir.load_err(name, format!("{base}{face}\n"));
            assert_contains(&msg, &[&format!("{name}:5:"), &format!("face index {index} out of range (3 vertices)")]);
        }
    }
}

#[test]
fn obj_face_may_not_refer_to_a_later_vertex() {
    let dir = TempDir::new();
    let msg = dir.load_err("forward.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n");
    assert_contains(&msg, &["forward.obj:3:", "face index 3 out of range (2 vertices)"]);
}

#[test]
fn obj_non_finite_coordinate_names_line() {
    let dir = TempDir::new();
    for name in ["nan.obj", "nan.obj.gz"] {
        for v in ["v nan 0 0", "v 0 inf 0", "v 0 0 -infinity", "v 1e39 0 0", "v 1 1 1 1e-45", "v 1 1 1 NaN"] {
            let msg = dir.load_err(name, format!("v 0 0 0\nv 1 0 0\n{v}\nf 1 2 3\n"));
            assert_contains(&msg, &[&format!("{name}:3:"), "non-finite vertex coordinate"]);
        }
    }
}

#[test]
fn obj_without_faces_is_no_faces_or_a_point_cloud() {
    let dir = TempDir::new();
    for name in ["empty.obj", "empty.obj.gz"] {
        for text in ["", "\n\n", "# only a comment\n"] {
            let err = dir.load(name, text).unwrap_err();
            assert!(matches!(err, SceneError::NoFaces { .. }), "{text:?}: {err:?}");
            assert_contains(&err.to_string(), &[name, "no faces"]);
        }
        // Vertices without faces (points and lines are not faces): a point cloud, as a PLY's would be.
        for text in ["v 0 0 0\nv 1 0 0\nv 0 1 0 2\n", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1\nf 1 2\nl 1 2\np 1\n"] {
            let err = dir.load(name, text).unwrap_err();
            assert!(matches!(err, SceneError::PointCloud { .. }), "{text:?}: {err:?}");
            assert_contains(&err.to_string(), &[name, "has no faces: it is a point cloud; use --kind points"]);
            let path =
                if name.ends_with(".gz") { dir.write(name, gzip(text.as_bytes())) } else { dir.write(name, text) };
            let cloud = Scene::load_as(&path, kdsample::PrimKind::Points).unwrap();
            assert_eq!(cloud.unique_points().len(), 3, "{text:?}");
        }
    }
}

#[test]
fn obj_usemtl_without_a_name_is_a_warning() {
    let dir = TempDir::new();
    let path = dir.write("mtl.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl\nf 1 2 3\nusemtl \nf 1 2 3\n");
    let scene = Scene::load(&path).unwrap();
    assert_eq!(scene.triangles.len(), 2);
    let warnings = kdsample::scene::take_warnings();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("mtl.obj") && w.contains("usemtl without a material name ignored (line 4, 6)")),
        "{warnings:?}"
    );
}

#[test]
fn obj_invalid_utf8_is_an_error_with_line() {
    let dir = TempDir::new();
    let mut bytes = b"v 0 0 0\nv 1 0 0\n# caf".to_vec();
    bytes.extend_from_slice(&[0xe9, b'\n']);
    bytes.extend_from_slice(b"v 0 1 0\nf 1 2 3\n");
    let msg = dir.load_err("latin1.obj", &bytes);
    assert_contains(&msg, &["latin1.obj:3:", "invalid UTF-8"]);
}

#[test]
fn obj_every_truncation_loads_or_errors() {
    let dir = TempDir::new();
    let text = format!("mtllib m.mtl\no a\n{PYRAMID_OBJ}g b\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf -1 -2 -3\n");
    let bytes = text.as_bytes();
    assert_eq!(dir.load_ok("full.obj", bytes).triangles.len(), 8);
    for cut in 0..bytes.len() {
        let _ = dir.load("cut.obj", &bytes[..cut]);
    }
    let gz = gzip(bytes);
    for cut in 0..gz.len() {
        let _ = Scene::load(&dir.write("cut.obj.gz", &gz[..cut]));
    }
}

#[test]
fn obj_random_garbage_never_panics() {
    let dir = TempDir::new();
    let mut rng = Rng(0x0b1);
    let alphabet = [
        "v",
        "vt",
        "vn",
        "f",
        "l",
        "o",
        "g",
        "usemtl",
        "mtllib",
        " ",
        " ",
        " ",
        "\n",
        "\n",
        "\r\n",
        "/",
        "//",
        "-",
        "1",
        "2",
        "3",
        "0",
        "7",
        ".",
        "e",
        "5",
        "nan",
        "inf",
        "#",
        "\t",
        "x",
        "9999999999999999999",
        "\u{e9}",
    ];
    for round in 0..300 {
        let n = rng.below(400);
        let raw = rng.bytes(n);
        let _ = dir.load("garbage.obj", &raw);
        let _ = dir.load("garbage.obj.gz", &raw);
        let _ = Scene::load(&dir.write("raw.obj.gz", &raw));
        let text = rng.tokens(n, &alphabet);
        let _ = dir.load("tokens.obj", &text);
        // A valid start followed by garbage.
        let mut tail = PYRAMID_OBJ.as_bytes().to_vec();
        if round % 2 == 0 {
            tail.extend_from_slice(&raw);
        } else {
            tail.extend_from_slice(text.as_bytes());
        }
        let _ = dir.load("tail.obj", &tail);
    }
}

// ---------------------------------------------------------------------------------------------
// OBJ: valid input

#[test]
fn obj_quad_gives_two_triangles() {
    let dir = TempDir::new();
    let s = dir.load_ok("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
    assert_eq!(s.triangles.len(), 2);
    assert_eq!(
        soup(&s),
        vec![[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]]
    );
}

#[test]
fn obj_polygon_is_fan_triangulated() {
    let dir = TempDir::new();
    let s = dir.load_ok("hex.obj", "v 0 0 0\nv 2 0 0\nv 3 1 0\nv 2 2 0\nv 0 2 0\nv -1 1 0\nf 1 2 3 4 5 6\n");
    let p = |i: usize| {
        [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 1.0, 0.0], [2.0, 2.0, 0.0], [0.0, 2.0, 0.0], [-1.0, 1.0, 0.0]][i]
    };
    assert_eq!(soup(&s), (1..5).map(|k| [p(0), p(k), p(k + 1)]).collect::<Vec<_>>());
}

#[test]
fn obj_groups_and_objects_are_merged_with_correct_indices() {
    let dir = TempDir::new();
    let text = "v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
o first
f 1 2 3
g second
v 5 5 5
f 4 1 2
f 5 2 1
o third
usemtl steel
f -1 -2 -4
g
f 3/1 4/1 5/1
vt 0 0
";
    // The last face refers to a texture coordinate defined after it: its positions are kept.
    let early = dir.load_ok("groups.obj", text);

    let text = text.replace("f 3/1 4/1 5/1\nvt 0 0\n", "vt 0 0\nf 3/1 4/1 5/1\n");
    let s = dir.load_ok("groups.obj", text);
    let (o, x, y, z, w) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [5.0, 5.0, 5.0]);
    assert_eq!(soup(&s), vec![[o, x, y], [z, o, x], [w, x, o], [w, z, x], [y, z, w]]);
    assert_eq!(soup(&early), soup(&s));
}

#[test]
fn obj_with_missing_mtl_loads() {
    let dir = TempDir::new();
    let text = format!("mtllib does-not-exist.mtl\nusemtl shiny\n{PYRAMID_OBJ}usemtl dull\nf 1 2 3\n");
    assert_eq!(dir.load_ok("mtl.obj", text).triangles.len(), 7);
}

#[test]
fn obj_with_texcoords_normals_crlf_and_weights_loads() {
    let dir = TempDir::new();
    let text = "v 0 0 0 1\r\nv 2 0 0 2\r\nv 0 1 0 1\r\nv 0 0 1 1\r\nvt 0 0\r\nvn 0 0 1\r\n\
                f 1/1/1 2/1/1 3/1/1\r\nf 1//1 2//1 4//1\r\nf -4/-1 -2/-1 -1/-1\r\n";
    let s = dir.load_ok("attrs.obj", text);
    assert_eq!(s.triangles.len(), 3);
    let (o, x, y, z) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    assert_eq!(soup(&s), vec![[o, x, y], [o, x, z], [o, y, z]]);
}

#[test]
fn obj_vertex_colours_on_all_vertices_load_and_on_some_name_the_line() {
    let dir = TempDir::new();
    let text = "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n";
    assert_eq!(dir.load_ok("rgb.obj", text).triangles.len(), 1);
    let msg = dir.load_err("rgb.obj", text.replace("v 1 0 0 0 1 0", "v 1 0 0"));
    assert_contains(&msg, &["rgb.obj:2:", "colours"]);
    let msg = dir.load_err("rgb.obj", text.replace("v 0 1 0 0 0 1", "v 0 1 0 0 0 blue"));
    assert_contains(&msg, &["rgb.obj:3:", "malformed vertex colour 'blue'"]);
}

#[test]
fn obj_gzipped_gives_identical_mesh() {
    let dir = TempDir::new();
    let plain = dir.load_ok("p.obj", PYRAMID_OBJ);
    let gz = dir.load_ok("p.obj.gz", PYRAMID_OBJ);
    assert_eq!(plain.positions, gz.positions);
    assert_eq!(plain.triangles, gz.triangles);
    assert_eq!(plain.triangles.len(), 6);
}

// ---------------------------------------------------------------------------------------------
// PLY: errors

#[test]
fn ply_ascii_malformed_number_names_file_and_element() {
    let dir = TempDir::new();
    for name in ["bad.ply", "bad.ply.gz"] {
        let good = String::from_utf8(Ply::pyramid(Enc::Ascii).bytes()).unwrap();
        let bad = good.replacen("1 1 0 \n", "1 1x 0 \n", 1);
        assert_ne!(good, bad);
        let msg = dir.load_err(name, &bad);
        // The header has 10 lines: vertex 2 is on line 13.
        assert_contains(&msg, &[&format!("{name} (vertex 2):"), "line 13"]);

        let bad = good.replacen("3 0 1 4 \n", "3 0 1 four \n", 1);
        assert_ne!(good, bad);
        assert_contains(&dir.load_err(name, &bad), &[&format!("{name} (face 1):"), "line 17"]);

        let bad = good.replacen("3 0 1 4 \n", "3 0 1 \n", 1);
        assert_contains(
            &dir.load_err(name, &bad),
            &[&format!("{name} (face 1):"), "a list holds fewer values than its length says"],
        );
    }
}

#[test]
fn ply_header_errors_name_file_and_line() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        for name in ["hdr.ply", "hdr.ply.gz"] {
            let good = Ply::pyramid(enc).bytes();
            let start = payload_start(&good);
            let header = String::from_utf8(good[..start].to_vec()).unwrap();
            let cases = [
                (header.replace("element vertex 5", "element vertex 5x"), ":4:"),
                (header.replace("property float y", "property flot y"), ":6:"),
                (header.replace("format", "formt"), ":2:"),
                (header.replace("ply\n", "PLY\n"), ":1:"),
            ];
            for (bad_header, line) in cases {
                let mut bytes = bad_header.into_bytes();
                bytes.extend_from_slice(&good[start..]);
                let msg = dir.load_err(name, &bytes);
                assert_contains(&msg, &[&format!("{name}{line}")]);
            }
        }
    }
}

#[test]
fn ply_missing_coordinate_property_is_a_parse_error() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let good = Ply::pyramid(enc).bytes();
        let start = payload_start(&good);
        let header = String::from_utf8(good[..start].to_vec()).unwrap().replace("property float y\n", "");
        let msg = dir.load_err("noy.ply", [header.as_bytes(), &good[start..]].concat());
        assert_contains(&msg, &["noy.ply: ", "no 'y' property"]);

        let header = String::from_utf8(good[..start].to_vec()).unwrap().replace("vertex_indices", "corners");
        let msg = dir.load_err("noidx.ply", [header.as_bytes(), &good[start..]].concat());
        assert_contains(&msg, &["noidx.ply: ", "no 'vertex_indices' list"]);

        let header = String::from_utf8(good[..start].to_vec()).unwrap().replace("element vertex", "element point");
        let msg = dir.load_err("novert.ply", [header.as_bytes(), &good[start..]].concat());
        assert_contains(&msg, &["novert.ply: ", "no 'vertex' element"]);
    }
}

#[test]
fn ply_float_index_list_is_a_parse_error() {
    let dir = TempDir::new();
    let ply = Ply { index_ty: "float", ..Ply::pyramid(Enc::Le) };
    assert_contains(&dir.load_err("f.ply", ply.bytes()), &["f.ply: ", "list of integers"]);
}

#[test]
fn ply_face_index_out_of_range_names_face() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        for name in ["range.ply", "range.ply.gz"] {
            for (bad, index_ty) in [(5, "int"), (-1, "int"), (4_294_967_295, "uint"), (-128, "char"), (70_000, "int")] {
                let mut ply = Ply { index_ty, ..Ply::pyramid(enc) };
                ply.faces[2][1] = bad;
                let msg = dir.load_err(name, ply.bytes());
                assert_contains(&msg, &[&format!("{name} (face 2): face index {bad} out of range (5 vertices)")]);
            }
        }
    }
}

#[test]
fn ply_face_with_fewer_than_three_vertices_names_face() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        for corners in [vec![], vec![0], vec![0, 1]] {
            let mut ply = Ply::pyramid(enc);
            ply.faces[3] = corners.clone();
            let msg = dir.load_err("small.ply", ply.bytes());
            assert_contains(&msg, &[&format!("small.ply (face 3): face has {} vertices", corners.len())]);
        }
    }
}

#[test]
fn ply_non_finite_coordinate_names_vertex() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        for name in ["nan.ply", "nan.ply.gz"] {
            // 1e39 overflows f32 (also when written as ASCII text or as a double).
            let mut values = vec![("float", 1e39), ("double", 1e300), ("double", -1e39)];
            if enc != Enc::Ascii {
                values.extend([("float", f64::NAN), ("float", f64::INFINITY), ("double", f64::NEG_INFINITY)]);
            }
            for (coord, v) in values {
                let mut ply = Ply { coord, ..Ply::pyramid(enc) };
                ply.verts[3][1] = v;
                let msg = dir.load_err(name, ply.bytes());
                assert_contains(&msg, &[&format!("{name} (vertex 3): non-finite vertex coordinate")]);
            }
        }
    }
}

#[test]
fn ply_without_faces_is_a_point_cloud_or_no_faces() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        for name in ["nofaces.ply", "nofaces.ply.gz"] {
            let ply = Ply { faces: vec![], ..Ply::pyramid(enc) };
            let err = dir.load(name, ply.bytes()).unwrap_err();
            assert!(matches!(err, SceneError::PointCloud { .. }), "{err:?}");
            assert_contains(&err.to_string(), &[name, "has no faces: it is a point cloud; use --kind points"]);

            // No face element at all.
            let header = format!(
                "ply\nformat {} 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
                enc.header_name()
            );
            let err = dir.load(name, header).unwrap_err();
            assert!(matches!(err, SceneError::NoFaces { .. }), "{err:?}");
        }
    }
}

#[test]
fn ply_empty_or_headerless_file_is_a_parse_error() {
    let dir = TempDir::new();
    for name in ["empty.ply", "empty.ply.gz"] {
        for text in ["", "\n", "ply\n", "ply\nformat ascii 1.0\n", "solid cube\n", "ply\nend_header\n"] {
            let err = dir.load(name, text).unwrap_err();
            assert!(matches!(err, SceneError::Parse { .. }), "{text:?}: {err:?}");
            assert_contains(&err.to_string(), &[name]);
        }
    }
}

#[test]
fn ply_truncated_payload_names_element() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let bytes = Ply::pyramid(enc).bytes();
        // Cut inside face 1 (the second face): ASCII face lines 1-4 are "3 a b c \n", binary faces 13 bytes.
        let cut = bytes.len() - if enc == Enc::Ascii { 3 * 9 + 3 } else { 3 * 13 + 2 };
        let msg = dir.load_err("short.ply", &bytes[..cut]);
        assert_contains(&msg, &["short.ply (face 1):"]);
        // Cut inside vertex 1 (ASCII vertex lines are "a b c \n", binary vertices 12 bytes).
        let cut = payload_start(&bytes) + if enc == Enc::Ascii { 10 } else { 20 };
        let msg = dir.load_err("short.ply", &bytes[..cut]);
        assert_contains(&msg, &["short.ply (vertex 1):"]);
        // Cut after vertex 1.
        let cut = payload_start(&bytes) + if enc == Enc::Ascii { 14 } else { 24 };
        let msg = dir.load_err("short.ply", &bytes[..cut]);
        assert_contains(&msg, &["short.ply (vertex 2):", "file ends early: 2 of 5 'vertex' elements read"]);
    }
}

#[test]
fn ply_every_truncation_loads_or_errors() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let bytes = Ply::pyramid(enc).bytes();
        assert_eq!(dir.load_ok("full.ply", &bytes).triangles.len(), 6);
        for cut in 0..bytes.len() {
            let result = dir.load("cut.ply", &bytes[..cut]);
            // Binary payloads have no slack: every proper prefix is incomplete.
            if enc != Enc::Ascii {
                assert!(result.is_err(), "{enc:?} prefix of {cut} bytes loaded");
            }
        }
        let gz = gzip(&bytes);
        for cut in 0..gz.len() {
            let _ = Scene::load(&dir.write("cut.ply.gz", &gz[..cut]));
        }
    }
}

#[test]
fn ply_huge_counts_in_header_fail_without_huge_allocation() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let e = enc.header_name();
        let vertex = "property float x\nproperty float y\nproperty float z\n";
        let cases = [
            format!(
                "ply\nformat {e} 1.0\nelement vertex 4000000000\n{vertex}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            ),
            format!(
                "ply\nformat {e} 1.0\nelement vertex 3\n{vertex}element face 4000000000\nproperty list uint int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
            ),
            format!(
                "ply\nformat {e} 1.0\nelement vertex 3\n{vertex}element face 1\nproperty list uint int vertex_indices\nend_header\n"
            ),
            format!(
                "ply\nformat {e} 1.0\nelement vertex 99999999999999999999999\n{vertex}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            ),
            format!(
                "ply\nformat {e} 1.0\nelement vertex 18446744073709551615\n{vertex}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            ),
            format!(
                "ply\nformat {e} 1.0\nelement junk 18446744073709551615\nelement vertex 3\n{vertex}element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            ),
        ];
        for (k, header) in cases.iter().enumerate() {
            let _ = dir.load_err("huge.ply", header);
            // A face whose list claims four billion entries.
            if k == 2 {
                let mut bytes = header.clone().into_bytes();
                if enc == Enc::Ascii {
                    bytes.extend_from_slice(b"0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n");
                } else {
                    for _ in 0..9 {
                        put(&mut bytes, enc, "float", 0.5);
                    }
                    put(&mut bytes, enc, "uint", 4e9);
                    for i in 0..3 {
                        put(&mut bytes, enc, "int", i as f64);
                    }
                }
                assert_contains(&dir.load_err("huge.ply", &bytes), &["huge.ply (face 0):"]);
            }
        }
    }
}

#[test]
fn ply_random_garbage_never_panics() {
    let dir = TempDir::new();
    let mut rng = Rng(0x91e);
    let alphabet = ["0", "1", "3", "-", "4", ".", "5", "e", " ", " ", "\n", "\t", "x", "4294967295", "nan"];
    let headers: Vec<Vec<u8>> = ENCODINGS
        .iter()
        .flat_map(|&enc| {
            let bytes = Ply::pyramid(enc).bytes();
            let wide = Ply { count_ty: "uint", index_ty: "uint", coord: "double", ..Ply::pyramid(enc) }.bytes();
            [bytes[..payload_start(&bytes)].to_vec(), wide[..payload_start(&wide)].to_vec()]
        })
        .collect();
    for round in 0..300 {
        let n = rng.below(600);
        let raw = rng.bytes(n);
        let _ = dir.load("garbage.ply", &raw);
        let _ = dir.load("garbage.ply.gz", &raw);
        let _ = Scene::load(&dir.write("raw.ply.gz", &raw));
        let mut with_magic = b"ply\n".to_vec();
        with_magic.extend_from_slice(&raw);
        let _ = dir.load("magic.ply", &with_magic);
        // Valid header, garbage payload: random bytes or number-like text.
        let header = &headers[round % headers.len()];
        let payload = if round % 3 == 0 { rng.tokens(n, &alphabet).into_bytes() } else { raw };
        let _ = dir.load("payload.ply", [header.as_slice(), &payload].concat());
        let _ = dir.load("payload.ply.gz", [header.as_slice(), &payload].concat());
    }
}

#[test]
fn ply_corrupted_bytes_never_panic() {
    // Flip single bytes of valid files in every position, including the header.
    let dir = TempDir::new();
    let mut rng = Rng(0xf1);
    for enc in ENCODINGS {
        let bytes = Ply::pyramid(enc).bytes();
        for pos in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[pos] = rng.next() as u8;
            let _ = dir.load("flip.ply", &bad);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// PLY: valid input

#[test]
fn ply_double_coordinates_and_uchar_int_lists_load() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let ply = Ply { coord: "double", count_ty: "uchar", index_ty: "int", ..Ply::pyramid(enc) };
        let s = dir.load_ok("double.ply", ply.bytes());
        assert_eq!(s.triangles.len(), 6);
        assert_eq!(s.positions[4].to_array(), [0.5, 0.5, 1.0]);
    }
}

#[test]
fn ply_any_numeric_coordinate_and_integer_list_type_loads() {
    let dir = TempDir::new();
    let numeric = ["char", "uchar", "short", "ushort", "int", "uint", "float", "double", "int8", "uint16", "float32"];
    let integer = ["char", "uchar", "short", "ushort", "int", "uint", "int32", "uint8"];
    let reference = dir.load_ok("ref.ply", Ply::pyramid(Enc::Ascii).bytes());
    for enc in ENCODINGS {
        for coord in numeric {
            // Integer coordinate types cannot hold 0.5: use a pyramid of integer coordinates.
            let mut ply = Ply { coord, ..Ply::pyramid(enc) };
            ply.verts[4] = [1.0, 1.0, 2.0];
            let s = dir.load_ok("coord.ply", ply.bytes());
            assert_eq!(s.positions[4].to_array(), [1.0, 1.0, 2.0], "{enc:?} {coord}");
        }
        for count_ty in integer {
            for index_ty in integer {
                for index_name in ["vertex_indices", "vertex_index"] {
                    let ply = Ply { count_ty, index_ty, index_name, ..Ply::pyramid(enc) };
                    let s = dir.load_ok("list.ply", ply.bytes());
                    assert_eq!(s.triangles, reference.triangles, "{enc:?} {count_ty} {index_ty}");
                }
            }
        }
    }
}

#[test]
fn ply_quad_and_pentagon_are_fan_triangulated() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let ply = Ply {
            verts: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 1.0, 0.0]],
            faces: vec![vec![0, 1, 2, 3], vec![0, 1, 2, 3, 4]],
            ..Ply::pyramid(enc)
        };
        let s = dir.load_ok("poly.ply", ply.bytes());
        assert_eq!(s.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }
}

#[test]
fn ply_all_encodings_and_gzip_give_identical_mesh() {
    let dir = TempDir::new();
    let reference = dir.load_ok("ref.ply", Ply::pyramid(Enc::Ascii).bytes());
    assert_eq!(reference.triangles.len(), 6);
    assert_eq!(reference.positions.iter().map(|p| p.to_array().map(f64::from)).collect::<Vec<_>>(), PYRAMID_V);
    for enc in ENCODINGS {
        for name in ["same.ply", "same.ply.gz"] {
            let s = dir.load_ok(name, Ply::pyramid(enc).bytes());
            assert_eq!(s.positions, reference.positions, "{enc:?} {name}");
            assert_eq!(s.triangles, reference.triangles, "{enc:?} {name}");
        }
    }
    // And the OBJ of the same pyramid has the same triangles.
    assert_eq!(soup(&dir.load_ok("same.obj", PYRAMID_OBJ)), soup(&reference));
}

#[test]
fn ply_extra_properties_and_elements_are_ignored() {
    let dir = TempDir::new();
    for enc in ENCODINGS {
        let mut bytes = format!(
            "ply\nformat {} 1.0\nobj_info extra\nelement material 2\nproperty uchar red\nproperty list uchar float \
             weights\nelement vertex 3\nproperty float nx\nproperty float x\nproperty double y\nproperty float z\n\
             property uchar red\nelement empty 3\nelement face 1\nproperty uchar flags\n\
             property list uchar float texcoord\nproperty list ushort uint vertex_indices\nproperty int tag\n\
             element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n",
            enc.header_name()
        )
        .into_bytes();
        let nl = |out: &mut Vec<u8>| {
            if enc == Enc::Ascii {
                out.push(b'\n');
            }
        };
        for _ in 0..2 {
            put(&mut bytes, enc, "uchar", 7.0);
            put(&mut bytes, enc, "uchar", 2.0);
            put(&mut bytes, enc, "float", 0.25);
            put(&mut bytes, enc, "float", 0.75);
            nl(&mut bytes);
        }
        for v in [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            put(&mut bytes, enc, "float", 9.0);
            put(&mut bytes, enc, "float", v[0]);
            put(&mut bytes, enc, "double", v[1]);
            put(&mut bytes, enc, "float", v[2]);
            put(&mut bytes, enc, "uchar", 200.0);
            nl(&mut bytes);
        }
        for _ in 0..3 {
            nl(&mut bytes);
        }
        put(&mut bytes, enc, "uchar", 1.0);
        put(&mut bytes, enc, "uchar", 2.0);
        put(&mut bytes, enc, "float", 0.5);
        put(&mut bytes, enc, "float", 0.5);
        put(&mut bytes, enc, "ushort", 3.0);
        for i in [2.0, 1.0, 0.0] {
            put(&mut bytes, enc, "uint", i);
        }
        put(&mut bytes, enc, "int", -5.0);
        nl(&mut bytes);
        put(&mut bytes, enc, "int", 0.0);
        put(&mut bytes, enc, "int", 1.0);
        nl(&mut bytes);
        let s = dir.load_ok("extra.ply", &bytes);
        assert_eq!(s.triangles, vec![[2, 1, 0]], "{enc:?}");
        assert_eq!(s.positions[1].to_array(), [1.0, 0.0, 0.0]);
    }
}

#[test]
fn ply_ascii_with_crlf_loads() {
    let dir = TempDir::new();
    let text = String::from_utf8(Ply::pyramid(Enc::Ascii).bytes()).unwrap().replace('\n', "\r\n");
    assert_eq!(dir.load_ok("crlf.ply", text).triangles.len(), 6);
}

// ---------------------------------------------------------------------------------------------
// The real shared scenes

/// Where the shared scenes live, or `None` (after saying so) when they are absent.
fn scenes_dir() -> Option<PathBuf> {
    let dir = common::scenes_dir();
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: no scenes at {}", dir.display());
        None
    }
}

#[test]
fn shared_scenes_load_with_expected_triangle_counts() {
    let Some(dir) = scenes_dir() else { return };
    let suzanne = dir.join("suzanne.obj");
    // Suzanne mixes quads and triangles: an n-gon gives n - 2 triangles.
    let suzanne_expected = std::fs::read_to_string(&suzanne).ok().map(|text| {
        let faces: Vec<usize> =
            text.lines().filter(|l| l.starts_with("f ")).map(|l| l.split_whitespace().count() - 1).collect();
        assert_eq!(faces.len(), 500, "suzanne.obj face lines");
        assert!(faces.contains(&3) && faces.contains(&4), "suzanne.obj should mix triangles and quads");
        faces.iter().map(|n| n - 2).sum::<usize>()
    });
    let expected = [
        ("cow.obj", Some(5804)),
        ("suzanne.obj", suzanne_expected),
        ("stanford-bunny.obj", Some(69451)),
        ("dragon_vrip_res4.ply.gz", Some(11102)),
        ("nexuiz_aneurysm.ply.gz", Some(43659)),
    ];
    for (name, count) in expected {
        let path = dir.join(name);
        if !path.exists() {
            eprintln!("skipped: no {}", path.display());
            continue;
        }
        let s = Scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.positions.iter().all(|p| p.is_finite()));
        assert_eq!(Some(s.triangles.len() + s.degenerate_skipped), count, "{name}");
    }
}

#[test]
fn a_folder_given_as_a_scene_names_the_scene_files_inside() {
    let dir = TempDir::new();
    let empty = dir.0.join("empty");
    std::fs::create_dir(&empty).unwrap();
    let err = Scene::load(empty.to_str().unwrap()).unwrap_err().to_string();
    assert_contains(&err, &["empty: a folder, not a scene file", "holds no scene file", ".gltf"]);
    let model = dir.0.join("model");
    std::fs::create_dir(&model).unwrap();
    std::fs::write(model.join("scene.gltf"), "{}").unwrap();
    std::fs::write(model.join("scene.bin"), [0u8; 4]).unwrap();
    let err = Scene::load(model.to_str().unwrap()).unwrap_err();
    assert!(matches!(err, SceneError::Folder { .. }), "{err:?}");
    let gltf = model.join("scene.gltf");
    assert_contains(&err.to_string(), &["give the scene file it holds: ", gltf.to_str().unwrap()]);
    assert!(!err.to_string().contains("scene.bin"), "{err}");
}
