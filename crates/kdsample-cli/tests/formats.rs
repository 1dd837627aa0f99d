//! The file formats beyond OBJ and PLY (STL, OFF, glTF 2.0, point clouds), the lenient readings of messy
//! files, and detection by content: valid files give the same triangles (and tree) as the OBJ of the
//! same mesh; every truncation and random garbage loads or fails with one sentence, never a panic.
//!
//! Fixtures are written at run time into a fresh directory under the system temp dir.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use kdsample::kdtree::{BuildParams, Preset};
use kdsample::sample::PrimSet;
use kdsample::scene::{PrimKind, Scene, SceneError, take_warnings};

// ---------------------------------------------------------------------------------------------
// Helpers

/// A scratch directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("kdsample-formats-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    /// Writes `bytes` to `name` (gzipped when `name` ends in .gz) and returns its path.
    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> String {
        let bytes = bytes.as_ref();
        let path = self.0.join(name);
        let data = if name.to_ascii_lowercase().ends_with(".gz") { gzip(bytes) } else { bytes.to_vec() };
        std::fs::write(&path, data).expect("write fixture");
        path.to_str().expect("utf-8 temp path").to_string()
    }

    /// Writes and loads as triangles.
    fn load(&self, name: &str, bytes: impl AsRef<[u8]>) -> Result<Scene, SceneError> {
        Scene::load(&self.write(name, bytes))
    }

    fn load_ok(&self, name: &str, bytes: impl AsRef<[u8]>) -> Scene {
        self.load(name, bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    fn load_err(&self, name: &str, bytes: impl AsRef<[u8]>) -> String {
        match self.load(name, bytes) {
            Ok(s) => panic!("{name}: expected an error, got {} triangles", s.triangles.len()),
            Err(e) => checked(e.to_string()),
        }
    }

    /// Writes and loads as points.
    fn points(&self, name: &str, bytes: impl AsRef<[u8]>) -> Scene {
        let path = self.write(name, bytes);
        Scene::load_as(&path, PrimKind::Points).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    /// Writes raw bytes (no gzip) and loads them; an error must read as one sentence of ours.
    fn probe(&self, name: &str, bytes: &[u8]) {
        let path = self.0.join(name);
        std::fs::write(&path, bytes).expect("write fixture");
        for kind in [PrimKind::Triangles, PrimKind::Points] {
            if let Err(e) = Scene::load_as(path.to_str().unwrap(), kind) {
                checked(e.to_string());
            }
        }
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// An error message must be one line in our words: no library `Debug` output.
fn checked(msg: String) -> String {
    assert!(!msg.contains('{') && !msg.contains("ParseError") && !msg.contains('\n'), "not one sentence: {msg:?}");
    msg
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

fn kdsample(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("run kdsample")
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
    fn tokens(&mut self, n: usize, alphabet: &[&str]) -> String {
        (0..n).map(|_| alphabet[self.below(alphabet.len())]).collect()
    }
}

/// Every prefix of `bytes` (and of its gzip), random garbage, and garbage after a valid start: each
/// loads or fails with one sentence.
fn never_panics(name: &str, bytes: &[u8], alphabet: &[&str], seed: u64) {
    let dir = TempDir::new();
    for cut in 0..bytes.len() {
        dir.probe(name, &bytes[..cut]);
    }
    let gz = gzip(bytes);
    for cut in 0..gz.len() {
        dir.probe(&format!("{name}.gz"), &gz[..cut]);
    }
    let mut rng = Rng(seed);
    for round in 0..150 {
        let n = rng.below(500);
        let raw = rng.bytes(n);
        dir.probe(name, &raw);
        let text = rng.tokens(n, alphabet);
        dir.probe(name, text.as_bytes());
        let mut tail = bytes[..bytes.len() * (round % 4) / 4].to_vec();
        tail.extend_from_slice(if round % 2 == 0 { &raw } else { text.as_bytes() });
        dir.probe(name, &tail);
        // Single corrupted bytes of the valid file.
        let mut flip = bytes.to_vec();
        if !flip.is_empty() {
            let at = rng.below(flip.len());
            flip[at] = rng.next() as u8;
            dir.probe(name, &flip);
        }
    }
}

/// Triangle corners, for comparing meshes independent of vertex numbering.
fn soup(s: &Scene) -> Vec<[[f32; 3]; 3]> {
    s.triangle_soup().iter().map(|t| t.map(|p| p.to_array())).collect()
}

/// The statistics that identify a tree: nodes, leaves, references, depth, SAH cost.
fn tree_key(s: &Scene) -> (usize, usize, usize, u32, u64) {
    let tree = PrimSet::from_scene(s, PrimKind::Triangles).build_full(&BuildParams::preset(Preset::Pbrt));
    let st = tree.stats(s.triangles.len(), 0);
    (st.nodes, st.leaves, st.prim_refs, st.max_depth, st.sah_cost.to_bits())
}

/// Same triangles in the same order, hence the same tree.
fn assert_same_mesh(a: &Scene, b: &Scene) {
    assert_eq!(soup(a), soup(b));
    assert_eq!(tree_key(a), tree_key(b));
}

// ---------------------------------------------------------------------------------------------
// Fixtures: a square pyramid (quad base, 4 sides), 6 triangles once triangulated.

const PYRAMID_OBJ: &str =
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\nf 1 4 3 2\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n";

fn pyramid() -> Scene {
    TempDir::new().load_ok("pyramid.obj", PYRAMID_OBJ)
}

fn stl_ascii(tris: &[[[f32; 3]; 3]], solids: usize) -> String {
    let mut out = String::new();
    let per = tris.len().div_ceil(solids);
    for (k, chunk) in tris.chunks(per).enumerate() {
        out.push_str(&format!("solid part{k}\n"));
        for t in chunk {
            out.push_str("  facet normal 0 0 0\n    outer loop\n");
            for p in t {
                out.push_str(&format!("      vertex {} {} {}\n", p[0], p[1], p[2]));
            }
            out.push_str("    endloop\n  endfacet\n");
        }
        out.push_str(&format!("endsolid part{k}\n"));
    }
    out
}

fn stl_binary(tris: &[[[f32; 3]; 3]], header: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out[..header.len()].copy_from_slice(header);
    out.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        out.extend_from_slice(&[0u8; 12]);
        for p in t {
            for c in p {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}

const PYRAMID_OFF: &str = "OFF\n# a pyramid\n5 5 8\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n\
                           4 0 3 2 1\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n";

// ---------------------------------------------------------------------------------------------
// Lenient readers

#[test]
fn ply_header_free_text_line_is_a_comment_with_one_warning() {
    let dir = TempDir::new();
    let reference = pyramid();
    for enc in ["ascii", "binary_little_endian"] {
        let mut bytes = format!(
            "ply\nformat {enc} 1.0\nCreated by Blender3D 247 - www.blender.org, source file: ''\nobj_info made by hand\n\
             element vertex 5\nproperty float x\nproperty float y\nproperty float z\nelement face 5\n\
             property list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        let verts: [[f32; 3]; 5] =
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 1.0]];
        let faces: [&[i32]; 5] = [&[0, 3, 2, 1], &[0, 1, 4], &[1, 2, 4], &[2, 3, 4], &[3, 0, 4]];
        if enc == "ascii" {
            for v in verts {
                bytes.extend_from_slice(format!("{} {} {}\n", v[0], v[1], v[2]).as_bytes());
            }
            for f in faces {
                let list: Vec<String> = f.iter().map(|i| i.to_string()).collect();
                bytes.extend_from_slice(format!("{} {}\n", f.len(), list.join(" ")).as_bytes());
            }
        } else {
            for v in verts {
                v.iter().for_each(|c| bytes.extend_from_slice(&c.to_le_bytes()));
            }
            for f in faces {
                bytes.push(f.len() as u8);
                f.iter().for_each(|i| bytes.extend_from_slice(&i.to_le_bytes()));
            }
        }
        take_warnings();
        let s = dir.load_ok("blender.ply", &bytes);
        assert_same_mesh(&s, &reference);
        let w = take_warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert_contains(&w[0], &["1 header line(s)", "comments"]);
    }
}

#[test]
fn ply_crlf_bom_and_missing_final_newline_load_with_one_warning() {
    let dir = TempDir::new();
    let ascii = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n\
                 element face 5\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
                 0.5 0.5 1\n4 0 3 2 1\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n";
    let reference = pyramid();
    let crlf = ascii.replace('\n', "\r\n");
    let mut bom = b"\xef\xbb\xbf".to_vec();
    bom.extend_from_slice(ascii.as_bytes());
    for (name, bytes) in [
        ("crlf.ply", crlf.clone().into_bytes()),
        ("nonl.ply", ascii.trim_end().as_bytes().to_vec()),
        ("crlf-nonl.ply.gz", crlf.trim_end().as_bytes().to_vec()),
    ] {
        take_warnings();
        assert_same_mesh(&dir.load_ok(name, &bytes), &reference);
        assert!(!take_warnings().is_empty(), "{name}: expected a warning");
    }
    assert_same_mesh(&dir.load_ok("bom.ply", &bom), &reference);
}

#[test]
fn obj_faces_with_missing_texcoords_or_normals_keep_positions_with_one_warning() {
    let dir = TempDir::new();
    // The issue's example: vt/vn indices in a file without vt or vn lines.
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 2/1/1 4/2/2 3/3/3\nf 1//7 2//7 4//7\nf 1/1 2/1 3/1\n";
    take_warnings();
    let s = dir.load_ok("novt.obj", text);
    let plain = dir.load_ok("plain.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 2 4 3\nf 1 2 4\nf 1 2 3\n");
    assert_same_mesh(&s, &plain);
    let w = take_warnings();
    assert_eq!(w.len(), 1, "{w:?}");
    assert_contains(&w[0], &["9 face corner(s)", "positions are kept"]);
}

#[test]
fn utf8_bom_is_skipped_in_every_text_format() {
    let dir = TempDir::new();
    let reference = pyramid();
    let with_bom = |s: &str| [b"\xef\xbb\xbf".as_slice(), s.as_bytes()].concat();
    assert_same_mesh(&dir.load_ok("bom.obj", with_bom(PYRAMID_OBJ)), &reference);
    assert_same_mesh(&dir.load_ok("bom.off", with_bom(PYRAMID_OFF)), &reference);
    assert_same_mesh(&dir.load_ok("bom.stl", with_bom(&stl_ascii(&soup(&reference), 1))), &reference);
    assert_eq!(dir.points("bom.xyz", with_bom("1 2 3\n4 5 6\n")).positions.len(), 2);
}

#[test]
fn utf16_text_is_a_clear_error() {
    let dir = TempDir::new();
    for (name, text) in [("u16.obj", PYRAMID_OBJ), ("u16.ply", "ply\nformat ascii 1.0\n"), ("u16.off", PYRAMID_OFF)] {
        let le: Vec<u8> = text.encode_utf16().flat_map(|u| u.to_le_bytes()).collect();
        let be: Vec<u8> = text.encode_utf16().flat_map(|u| u.to_be_bytes()).collect();
        for bytes in [[&[0xff, 0xfe][..], &le].concat(), [&[0xfe, 0xff][..], &be].concat(), le.clone(), be.clone()] {
            let msg = dir.load_err(name, &bytes);
            assert_contains(&msg, &[name, "UTF-16", "UTF-8"]);
        }
    }
}

#[test]
fn ply_errors_are_one_sentence_without_parser_internals() {
    let dir = TempDir::new();
    let header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                  element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    let cases = [
        format!("{header}0 0 0\n1 0 0\n0 1 {{\n3 0 1 2\n"),
        format!("{header}0 0 0\n1 0 0\n0 1 0\n3 0 1 x\n"),
        header.replace("element vertex 3", "element vertex {3}"),
        header.replace("property float z", "property flaot z"),
        header.replace("format ascii 1.0", "format ascii {1.0}"),
        "ply\nformat ascii 1.0\nend_header\n".into(),
        "ply\n".into(),
    ];
    for text in cases {
        let msg = dir.load_err("bad.ply", &text);
        assert_contains(&msg, &["bad.ply"]);
    }
}

// ---------------------------------------------------------------------------------------------
// Point clouds

#[test]
fn vertex_only_ply_is_a_point_cloud_with_extra_properties_ignored() {
    let dir = TempDir::new();
    let text = "ply\nformat ascii 1.0\ncomment scanned\nelement vertex 4\nproperty float x\nproperty float y\n\
                property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
                property uchar green\nproperty uchar blue\nend_header\n0 0 0 0 0 1 255 0 0\n1 0 0 0 0 1 0 255 0\n\
                0 1 0 0 0 1 0 0 255\n1 1 1 0 0 1 9 9 9\n";
    for name in ["scan.ply", "scan.ply.gz"] {
        let s = dir.points(name, text);
        assert!(s.is_point_cloud());
        assert_eq!(s.unique_points().len(), 4);
        assert_eq!(s.positions[3].to_array(), [1.0, 1.0, 1.0]);
        assert_eq!(s.bounds.hi.to_array(), [1.0, 1.0, 1.0]);
        let msg = dir.load_err(name, text);
        assert_contains(&msg, &[name, "has no faces: it is a point cloud; use --kind points"]);
    }
}

#[test]
fn xyz_text_reads_three_columns_and_ignores_the_rest() {
    let dir = TempDir::new();
    let text = "# x y z intensity r g b\n0 0 0 12 255 0 0\n1.5,2.5,3.5\n\n  -1\t-2\t-3  # comment\n4 5 6 0.1\r\n";
    for name in ["cloud.xyz", "cloud.pts", "cloud.txt", "cloud.xyz.gz"] {
        let s = dir.points(name, text);
        let p: Vec<[f32; 3]> = s.positions.iter().map(|p| p.to_array()).collect();
        assert_eq!(p, vec![[0.0, 0.0, 0.0], [1.5, 2.5, 3.5], [-1.0, -2.0, -3.0], [4.0, 5.0, 6.0]], "{name}");
    }
    // A Leica .pts starts with the point count.
    assert_eq!(dir.points("leica.pts", "2\n1 2 3 -5 9 9 9\n4 5 6 -5 9 9 9\n").positions.len(), 2);
    let msg = dir.load_err("cloud.xyz", text);
    assert_contains(&msg, &["cloud.xyz has no faces: it is a point cloud; use --kind points"]);
}

#[test]
fn xyz_errors_name_the_line() {
    let dir = TempDir::new();
    for (text, what) in [
        ("1 2 3\n4 5\n", ":2: point has 2 numbers"),
        ("1 2 3\n4 five 6\n", ":2: malformed coordinate 'five'"),
        ("1 2 3\n4 nan 6\n", ":2: non-finite"),
        ("# nothing\n", "no points"),
    ] {
        let path = dir.write("bad.xyz", text);
        let msg = checked(Scene::load_as(&path, PrimKind::Points).unwrap_err().to_string());
        assert_contains(&msg, &["bad.xyz", what]);
    }
}

#[test]
fn point_cloud_commands_build_points_and_refuse_rays_clearly() {
    let dir = TempDir::new();
    let mut text = String::new();
    for i in 0..200 {
        let f = i as f32;
        text.push_str(&format!("{} {} {}\n", (f * 0.37).sin(), (f * 0.73).cos(), f * 0.01));
    }
    let path = dir.write("cloud.xyz", &text);
    let out = kdsample(&["build", &path, "--kind", "points", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("build --json");
    assert_eq!(json["primitives"], 200);
    let out = kdsample(&["verify", &path, "--kind", "points"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("verified 200 points, 0 mismatches"));
    let out = kdsample(&["build", &path, "--kind", "points", "--sample", "50"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let png = dir.0.join("x.png");
    for args in [vec!["build", &path], vec!["verify", &path]] {
        let out = kdsample(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_contains(&err, &["has no faces: it is a point cloud; use --kind points"]);
    }
    // render and bench trace rays at triangles: with or without --kind points, the hint leads to the
    // point tree's commands (which work, above) and to spheres, not back to --kind points.
    for args in [
        vec!["bench", &path, "--repeat", "1"],
        vec!["render", &path, "-o", png.to_str().unwrap(), "--size", "8x8"],
        vec!["bench", &path, "--kind", "points"],
        vec!["render", &path, "--kind", "points", "-o", "x.png"],
    ] {
        let out = kdsample(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let build = format!("`kdsample build {path} --kind points`");
        assert_contains(&err, &["traces rays at triangles", "is a point cloud", &build, "radius=R"]);
        assert!(!err.contains("use --kind points"), "{err}");
    }
}

#[test]
fn experiment_on_a_point_cloud_runs_points_and_names_the_problem_for_triangles() {
    let dir = TempDir::new();
    let text: String = (0..100).map(|i| format!("{} {} {}\n", i % 7, i % 11, i % 13)).collect();
    let path = dir.write("cloud.xyz", &text);
    let out_dir = dir.0.join("results");
    let out = kdsample(&[
        "experiment",
        &path,
        "--kind",
        "points",
        "--percents",
        "50,100",
        "--seeds",
        "1",
        "--quiet",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).expect("results.csv");
    assert!(csv.lines().count() > 1);
    let out = kdsample(&[
        "experiment",
        &path,
        "--percents",
        "50",
        "--seeds",
        "1",
        "--quiet",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert_contains(&String::from_utf8_lossy(&out.stderr), &["point cloud; use --kind points"]);
}

#[test]
fn point_formats_never_panic() {
    never_panics(
        "p.xyz",
        b"# cloud\n1 2 3\n4 5 6 7\n8,9,10\n",
        &["1", " ", "\n", "-", ".", "e", ",", "#", "nan", "x"],
        0x1,
    );
    let ply = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
               property uchar red\nend_header\n1 2 3 4\n5 6 7 8\n";
    never_panics("p.ply", ply.as_bytes(), &["1", " ", "\n", "-", "property", "element", "end_header"], 0x2);
}

// ---------------------------------------------------------------------------------------------
// STL

#[test]
fn stl_ascii_and_binary_match_the_obj_of_the_same_mesh() {
    let dir = TempDir::new();
    let reference = pyramid();
    let tris = soup(&reference);
    for (name, bytes) in [
        ("one.stl", stl_ascii(&tris, 1).into_bytes()),
        ("three-solids.stl", stl_ascii(&tris, 3).into_bytes()),
        ("three-solids.stl.gz", stl_ascii(&tris, 3).into_bytes()),
        ("crlf.stl", stl_ascii(&tris, 2).replace('\n', "\r\n").into_bytes()),
        ("bin.stl", stl_binary(&tris, b"binary pyramid")),
        // Some exporters start binary headers with "solid": the size tells.
        ("solid-header.stl", stl_binary(&tris, b"solid pyramid exported as binary")),
        ("bin.stl.gz", stl_binary(&tris, b"")),
    ] {
        let s = dir.load_ok(name, &bytes);
        assert_same_mesh(&s, &reference);
        // Welded: the pyramid's 5 corners, as in the OBJ.
        assert_eq!(s.positions.len(), 5, "{name}");
    }
    // "solid" without a name and "endsolid" without one.
    let bare = stl_ascii(&tris, 1).replace("solid part0", "solid").replace("endsolid part0", "endsolid");
    assert_same_mesh(&dir.load_ok("bare.stl", bare), &reference);
}

#[test]
fn stl_errors_name_file_and_facet() {
    let dir = TempDir::new();
    let tris = soup(&pyramid());
    let text = stl_ascii(&tris, 1);
    let cases = [
        (text.replacen("vertex 1 0 0", "vertex 1 zero 0", 1), "(facet 1): malformed facet"),
        (text.replacen("vertex 1 0 0", "vertex 1 inf 0", 1), "(facet 1): non-finite"),
        (text.replace("endsolid part0\n", ""), "'solid' without 'endsolid'"),
        (text.replacen("outer loop", "outer", 2), "(facet 0): malformed facet"),
        ("hello\n".into(), "not an STL file"),
    ];
    for (bad, what) in cases {
        assert_contains(&dir.load_err("bad.stl", &bad), &["bad.stl", what]);
    }
    let bin = stl_binary(&tris, b"");
    assert_contains(
        &dir.load_err("short.stl", &bin[..bin.len() - 10]),
        &["short.stl", "room for 5 of the 6 triangles"],
    );
    let mut nan = bin.clone();
    nan[84 + 12..84 + 16].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_contains(&dir.load_err("nan.stl", &nan), &["nan.stl (facet 0): non-finite"]);
}

#[test]
fn stl_never_panics() {
    let tris = soup(&pyramid());
    let alphabet = [
        "solid", "facet", "normal", "outer", "loop", "vertex", "endloop", "endfacet", "endsolid", " ", "\n", "1", "-",
        ".", "e",
    ];
    never_panics("t.stl", stl_ascii(&tris[..2], 2).as_bytes(), &alphabet, 0x57);
    never_panics("b.stl", &stl_binary(&tris[..2], b"solid"), &alphabet, 0x58);
}

// ---------------------------------------------------------------------------------------------
// OFF

#[test]
fn off_variants_match_the_obj_of_the_same_mesh() {
    let dir = TempDir::new();
    let reference = pyramid();
    let coff = "COFF\n5 5 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1 1 0 0 0 255 255\n0 1 0 9 9 9 255\n\
                0.5 0.5 1 1 1 1 255\n4 0 3 2 1 255 0 0\n3 0 1 4\n3 1 2 4 0.5 0.5 0.5\n3 2 3 4\n3 3 0 4\n";
    let noff = "NOFF 5 5 0 # counts on the keyword line\n0 0 0 0 0 -1\n1 0 0 0 0 -1\n1 1 0 0 0 -1\n0 1 0 0 0 -1\n\
                0.5 0.5 1 0 0 1\n4 0 3 2 1\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4";
    // Princeton's files sometimes omit the keyword line.
    let bare = PYRAMID_OFF.replacen("OFF\n", "", 1);
    for (name, text) in [
        ("p.off", PYRAMID_OFF.to_string()),
        ("p.off.gz", PYRAMID_OFF.to_string()),
        ("c.off", coff.to_string()),
        ("n.off", noff.to_string()),
        ("crlf.off", PYRAMID_OFF.replace('\n', "\r\n")),
        ("bare.off", bare),
    ] {
        assert_same_mesh(&dir.load_ok(name, &text), &reference);
    }
}

#[test]
fn off_errors_name_file_and_line() {
    let dir = TempDir::new();
    let cases = [
        (PYRAMID_OFF.replace("0.5 0.5 1", "0.5 half 1"), ":8: malformed vertex coordinate 'half'"),
        (PYRAMID_OFF.replace("3 1 2 4", "3 1 2 9"), ":11: face index 9 out of range (5 vertices)"),
        (PYRAMID_OFF.replace("3 1 2 4", "2 1 2"), ":11: face has 2 vertices"),
        (PYRAMID_OFF.replace("3 1 2 4", "3 1 2"), ":11: face lists fewer"),
        (PYRAMID_OFF.replace("5 5 8", "5 6 8"), "file ends early: 5 of 6 faces read"),
        (PYRAMID_OFF.replace("0.5 0.5 1", "0.5 0.5 1e39"), ":8: non-finite"),
        (PYRAMID_OFF.replace("OFF", "4OFF"), ":1: '4OFF': only 3-D OFF"),
        (PYRAMID_OFF.replace("OFF", "OFF BINARY"), "binary OFF"),
        ("hello\n".into(), "not an OFF file"),
    ];
    for (bad, what) in cases {
        assert_contains(&dir.load_err("bad.off", &bad), &["bad.off", what]);
    }
}

#[test]
fn off_never_panics() {
    never_panics(
        "t.off",
        PYRAMID_OFF.as_bytes(),
        &["OFF", "#", " ", "\n", "1", "3", "4", "0", "-", ".", "99999999999"],
        0x0ff,
    );
}

// ---------------------------------------------------------------------------------------------
// glTF 2.0

fn b64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let n = c.iter().enumerate().fold(0u32, |acc, (i, &b)| acc | (u32::from(b) << (16 - 8 * i)));
        for k in 0..=c.len() {
            out.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
        }
        for _ in c.len()..3 {
            out.push('=');
        }
    }
    out
}

/// A glTF document: one buffer (positions, then indices), accessors, meshes and nodes given as JSON.
struct Gltf {
    positions: Vec<[f32; 3]>,
    indices: Vec<u32>,
    /// Index component type: 5121 (u8), 5123 (u16) or 5125 (u32).
    index_type: u32,
    /// `"meshes"` JSON: primitives use accessor 0 (POSITION) and 1 (indices).
    meshes: String,
    nodes: String,
    scenes: String,
}

impl Gltf {
    fn triangle() -> Gltf {
        Gltf {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            indices: vec![0, 1, 2],
            index_type: 5125,
            meshes: r#"[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}]"#.into(),
            nodes: r#"[{"mesh":0}]"#.into(),
            scenes: r#"[{"nodes":[0]}]"#.into(),
        }
    }

    fn buffer(&self) -> (Vec<u8>, usize) {
        let mut bin: Vec<u8> = self.positions.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
        let pos_len = bin.len();
        for &i in &self.indices {
            match self.index_type {
                5121 => bin.push(i as u8),
                5123 => bin.extend_from_slice(&(i as u16).to_le_bytes()),
                _ => bin.extend_from_slice(&i.to_le_bytes()),
            }
        }
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        (bin, pos_len)
    }

    /// The JSON, with the buffer as `uri` (None: the GLB's BIN chunk).
    fn json(&self, uri: Option<&str>) -> String {
        let (bin, pos_len) = self.buffer();
        let idx_len = bin.len() - pos_len;
        let uri = uri.map_or(String::new(), |u| format!(r#","uri":"{u}""#));
        let (lo, hi) = self.positions.iter().fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
            ([lo[0].min(p[0]), lo[1].min(p[1]), lo[2].min(p[2])], [hi[0].max(p[0]), hi[1].max(p[1]), hi[2].max(p[2])])
        });
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":{},"nodes":{},"meshes":{},
            "buffers":[{{"byteLength":{}{uri}}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{idx_len}}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":{},"type":"VEC3","min":{lo:?},"max":{hi:?}}},
                         {{"bufferView":1,"componentType":{},"count":{},"type":"SCALAR"}}]}}"#,
            self.scenes,
            self.nodes,
            self.meshes,
            bin.len(),
            self.positions.len(),
            self.index_type,
            self.indices.len()
        )
    }

    fn embedded(&self) -> String {
        self.json(Some(&format!("data:application/octet-stream;base64,{}", b64(&self.buffer().0))))
    }

    fn glb(&self) -> Vec<u8> {
        let mut json = self.json(None).into_bytes();
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let bin = self.buffer().0;
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut out = b"glTF".to_vec();
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&json);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        out
    }
}

fn corners(s: &Scene) -> Vec<[[f32; 3]; 3]> {
    soup(s).into_iter().map(|t| t.map(|p| p.map(|c| (c * 1e4).round() / 1e4 + 0.0))).collect()
}

#[test]
fn gltf_embedded_glb_and_external_buffers_give_the_same_mesh_as_obj() {
    let dir = TempDir::new();
    let reference = pyramid();
    let pos: Vec<[f32; 3]> = reference.positions.iter().map(|p| p.to_array()).collect();
    let indices: Vec<u32> = reference.triangles.iter().flatten().copied().collect();
    for index_type in [5121, 5123, 5125] {
        let g = Gltf { positions: pos.clone(), indices: indices.clone(), index_type, ..Gltf::triangle() };
        assert_same_mesh(&dir.load_ok("p.gltf", g.embedded()), &reference);
        assert_same_mesh(&dir.load_ok("p.gltf.gz", g.embedded()), &reference);
        assert_same_mesh(&dir.load_ok("p.glb", g.glb()), &reference);
        dir.write("p data.bin", g.buffer().0);
        assert_same_mesh(&dir.load_ok("ext.gltf", g.json(Some("p%20data.bin"))), &reference);
    }
}

#[test]
fn gltf_nodes_place_meshes_by_world_transform() {
    let dir = TempDir::new();
    // Node 0: translate (10, 0, 0), child 1: rotate 90 degrees about z and scale 2 (TRS), child 2 of 1:
    // a matrix translating by (0, 0, 5). Node 3 (a second root): the mesh untransformed.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let g = Gltf {
        nodes: format!(
            r#"[{{"translation":[10,0,0],"children":[1]}},
                {{"rotation":[0,0,{h},{h}],"scale":[2,2,2],"mesh":0,"children":[2]}},
                {{"matrix":[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1],"mesh":0}},
                {{"mesh":0}}]"#
        ),
        scenes: r#"[{"nodes":[0,3]}]"#.into(),
        ..Gltf::triangle()
    };
    let s = dir.load_ok("nodes.gltf", g.embedded());
    // Node 1: p -> (10,0,0) + R90(2p): (1,0,0) -> (10,2,0), (0,1,0) -> (8,0,0).
    // Node 2: p -> node 1 applied to p + (0,0,5).
    assert_eq!(
        corners(&s),
        vec![
            [[10.0, 0.0, 0.0], [10.0, 2.0, 0.0], [8.0, 0.0, 0.0]],
            [[10.0, 0.0, 10.0], [10.0, 2.0, 10.0], [8.0, 0.0, 10.0]],
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        ]
    );
}

#[test]
fn gltf_strips_fans_unindexed_points_and_lines() {
    let dir = TempDir::new();
    let square = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]];
    let prim = |mode: u32, indexed: bool| {
        let idx = if indexed { r#","indices":1"# } else { "" };
        format!(r#"[{{"primitives":[{{"attributes":{{"POSITION":0}},"mode":{mode}{idx}}}]}}]"#)
    };
    let (o, x, y, xy) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]);
    // Strip 0 1 2 3: (0 1 2), (2 1 3).
    let strip =
        Gltf { positions: square.clone(), indices: vec![0, 1, 2, 3], meshes: prim(5, true), ..Gltf::triangle() };
    assert_eq!(soup(&dir.load_ok("strip.gltf", strip.embedded())), vec![[o, x, y], [y, x, xy]]);
    let strip = Gltf { meshes: prim(5, false), ..strip };
    assert_eq!(soup(&dir.load_ok("strip.gltf", strip.embedded())), vec![[o, x, y], [y, x, xy]]);
    // Fan 0 1 3 2: (0 1 3), (0 3 2).
    let fan = Gltf { positions: square.clone(), indices: vec![0, 1, 3, 2], meshes: prim(6, true), ..Gltf::triangle() };
    assert_eq!(soup(&dir.load_ok("fan.gltf", fan.embedded())), vec![[o, x, xy], [o, xy, y]]);
    let tris = Gltf { positions: square.clone(), meshes: prim(4, false), ..Gltf::triangle() };
    assert_eq!(soup(&dir.load_ok("tris.gltf", tris.embedded())), vec![[o, x, y]]);
    // POINTS: a point cloud.
    let points = Gltf { positions: square.clone(), meshes: prim(0, false), ..Gltf::triangle() };
    assert_eq!(dir.points("points.gltf", points.embedded()).positions.len(), 4);
    assert_contains(&dir.load_err("points.gltf", points.embedded()), &["point cloud; use --kind points"]);
    // Lines beside triangles: skipped with a count.
    let mixed = Gltf {
        positions: square,
        meshes: r#"[{"primitives":[{"attributes":{"POSITION":0},"mode":1},{"attributes":{"POSITION":0},"mode":3},
                   {"attributes":{"POSITION":0},"indices":1}]}]"#
            .into(),
        ..Gltf::triangle()
    };
    take_warnings();
    assert_eq!(dir.load_ok("lines.gltf", mixed.embedded()).triangles.len(), 1);
    let w = take_warnings();
    assert!(w.iter().any(|w| w.contains("2 line primitive(s) skipped")), "{w:?}");
}

#[test]
fn gltf_errors_are_clear() {
    let dir = TempDir::new();
    let g = Gltf::triangle();
    let recursive = Gltf { nodes: r#"[{"mesh":0,"children":[1]},{"children":[0]}]"#.into(), ..Gltf::triangle() };
    let self_child = Gltf { nodes: r#"[{"mesh":0,"children":[0]}]"#.into(), ..Gltf::triangle() };
    let shared = Gltf {
        nodes: r#"[{"children":[2]},{"children":[2]},{"mesh":0}]"#.into(),
        scenes: r#"[{"nodes":[0,1]}]"#.into(),
        ..Gltf::triangle()
    };
    let out_of_range = Gltf { indices: vec![0, 1, 7], ..Gltf::triangle() };
    let nan = Gltf { positions: vec![[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]], ..Gltf::triangle() };
    let cases = [
        (recursive.embedded(), "node"),
        (self_child.embedded(), "node 0"),
        (shared.embedded(), "node 2 is a child of nodes 0 and 1"),
        (out_of_range.embedded(), "(mesh 0 primitive 0 index 2): face index 7 out of range (3 vertices)"),
        (nan.embedded(), "(mesh 0 primitive 0 vertex 1): non-finite"),
        (g.json(Some("missing.bin")), "(buffer 0): cannot read"),
        (g.json(None), "(buffer 0): refers to the GLB's binary chunk, which is missing"),
        (g.json(Some("data:application/octet-stream;base64,AAAA")), "(buffer 0): has 3 bytes, fewer than the 48"),
        (g.embedded().replace(r#""type":"VEC3""#, r#""type":"VEC2""#), "POSITION must be float VEC3"),
        (g.embedded().replace("5125", "5126"), "indices must be unsigned integers"),
        (
            g.embedded().replace(r#""bufferView":1,"#, r#""bufferView":9,"#),
            "invalid glTF: accessors[1].bufferView refers to an index that does not exist",
        ),
        // Messages stay whole (no path cut after 40 characters) and in our words.
        (
            g.embedded().replace(r#"{"POSITION":0}"#, "{}"),
            r#"invalid glTF: meshes[0].primitives[0].attributes["POSITION"] is missing"#,
        ),
        (g.embedded().replace(r#""count":3"#, r#""count":300"#), "reaches past the end of its buffer"),
        (g.embedded().replace(r#""count":3"#, r#""count":4611686018427387904"#), "mesh 0 primitive"),
        (g.embedded().replace(r#""asset""#, r#""asst""#), "glTF JSON"),
        (g.embedded()[..40].to_string(), "glTF JSON ends early"),
        ("{\"asset\": [}".into(), "glTF JSON"),
        // An extension the file requires and we do not read (glTF 2.0 section 3.12: the loader refuses).
        (
            g.embedded().replace(r#""asset""#, r#""extensionsRequired":["KHR_draco_mesh_compression"],"asset""#),
            "requires extension KHR_draco_mesh_compression, which kdsample does not read",
        ),
    ];
    for (text, what) in cases {
        let msg = dir.load_err("bad.gltf", &text);
        assert_contains(&msg, &["bad.gltf", what]);
    }
    let glb = g.glb();
    assert_contains(&dir.load_err("bad.glb", &glb[..30]), &["bad.glb", "GLB"]);
    // A required extension that changes only looks leaves the geometry as it is.
    let looks = g.embedded().replace(r#""asset""#, r#""extensionsRequired":["KHR_materials_unlit"],"asset""#);
    assert_eq!(dir.load_ok("looks.gltf", &looks).triangles.len(), 1);
}

#[test]
fn gltf_never_panics() {
    let g = Gltf::triangle();
    let alphabet = [
        "{",
        "}",
        "[",
        "]",
        "\"",
        ":",
        ",",
        "0",
        "1",
        "5126",
        "\"asset\"",
        "\"nodes\"",
        "\"mesh\"",
        "\"children\"",
        " ",
    ];
    never_panics("t.gltf", g.embedded().as_bytes(), &alphabet, 0x91f);
    never_panics("t.glb", &g.glb(), &alphabet, 0x91b);
}

// ---------------------------------------------------------------------------------------------
// Detection by content

#[test]
fn format_is_detected_by_content_when_the_extension_is_missing_or_wrong() {
    let dir = TempDir::new();
    let reference = pyramid();
    let tris = soup(&reference);
    let ply = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n\
               element face 5\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
               0.5 0.5 1\n4 0 3 2 1\n3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n";
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("noext-ply", ply.as_bytes().to_vec()),
        ("noext-stl", stl_ascii(&tris, 1).into_bytes()),
        ("noext-off", PYRAMID_OFF.as_bytes().to_vec()),
        (
            "noext-glb",
            Gltf {
                positions: reference.positions.iter().map(|p| p.to_array()).collect(),
                indices: reference.triangles.iter().flatten().copied().collect(),
                ..Gltf::triangle()
            }
            .glb(),
        ),
        ("mesh.dat", ply.as_bytes().to_vec()),
        // A gzipped file without .gz, a .gz file that is not gzipped, a PLY called .obj.
        ("gz-no-suffix.ply", gzip(ply.as_bytes())),
        ("plain.ply.gz", ply.as_bytes().to_vec()),
        ("really-ply.obj", ply.as_bytes().to_vec()),
        ("gz-noext", gzip(PYRAMID_OFF.as_bytes())),
    ];
    for (name, bytes) in cases {
        let path = dir.0.join(name);
        std::fs::write(&path, &bytes).unwrap();
        let s = Scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_same_mesh(&s, &reference);
    }
}

#[test]
fn scenes_formats_lists_every_format() {
    let out = kdsample(&["scenes", "--formats"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for ext in [".obj", ".ply", ".stl", ".off", ".gltf", ".glb", ".xyz", ".pts", ".txt", ".gz", "builtin:"] {
        assert!(text.contains(ext), "{ext} missing from: {text}");
    }
}

// ---------------------------------------------------------------------------------------------
// A real mesh

#[test]
fn small_dragon_as_stl_off_glb_and_obj_gives_the_same_triangles_and_tree() {
    let Some(spec) = common::shared_scene("dragon_vrip_res4.ply.gz") else { return };
    let dir = TempDir::new();
    let ply = Scene::load(&spec).expect("dragon");
    // The mesh as loaded (degenerate triangles already dropped), written in each format.
    let tris = soup(&ply);
    let mut obj = String::new();
    let mut off = format!("OFF\n{} {} 0\n", ply.positions.len(), ply.triangles.len());
    for p in &ply.positions {
        obj.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
        off.push_str(&format!("{} {} {}\n", p.x, p.y, p.z));
    }
    for t in &ply.triangles {
        obj.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
        off.push_str(&format!("3 {} {} {}\n", t[0], t[1], t[2]));
    }
    let glb = Gltf {
        positions: ply.positions.iter().map(|p| p.to_array()).collect(),
        indices: ply.triangles.iter().flatten().copied().collect(),
        ..Gltf::triangle()
    }
    .glb();
    let reference = dir.load_ok("dragon.obj", &obj);
    assert_same_mesh(&reference, &ply);
    for (name, bytes) in [
        ("dragon.off", off.into_bytes()),
        ("dragon.stl", stl_binary(&tris, b"dragon")),
        ("dragon.stl.gz", stl_ascii(&tris, 4).into_bytes()),
        ("dragon.glb", glb),
    ] {
        assert_same_mesh(&dir.load_ok(name, &bytes), &reference);
    }
}

// ---------------------------------------------------------------------------------------------
// LAS / LAZ (feature `laz`)

#[cfg(feature = "laz")]
mod las_files {
    use super::*;

    /// A LAS 1.4 file (point format 0; LAZ when `compressed`) with millimetre scale and a survey offset.
    fn las_bytes(points: &[[f64; 3]], compressed: bool) -> Vec<u8> {
        let mut b = las::Builder::from((1, 4));
        b.point_format = las::point::Format::new(0).unwrap();
        b.point_format.is_compressed = compressed;
        let t = |offset| las::Transform { scale: 0.001, offset };
        b.transforms = las::Vector { x: t(500_000.0), y: t(4_000_000.0), z: t(0.0) };
        let header = b.into_header().unwrap();
        let mut w = las::Writer::new(std::io::Cursor::new(Vec::new()), header).unwrap();
        for p in points {
            w.write_point(las::Point { x: p[0], y: p[1], z: p[2], ..Default::default() }).unwrap();
        }
        w.into_inner().unwrap().into_inner()
    }

    const UTM: [[f64; 3]; 3] =
        [[500_100.001, 4_000_200.002, 10.5], [500_101.002, 4_000_201.004, 11.25], [500_102.003, 4_000_202.006, 12.0]];

    #[test]
    fn las_and_laz_points_are_recentred_in_f64_keeping_millimetres() {
        let dir = TempDir::new();
        for (name, compressed) in [("survey.las", false), ("survey.laz", true), ("survey.las.gz", false)] {
            take_warnings();
            let s = dir.points(name, las_bytes(&UTM, compressed));
            assert_eq!(s.positions.len(), 3, "{name}");
            // Recentred on the bounds' centre (500101.002, 4000201.004, 11.25): exact to the millimetre.
            let expect = [[-1.001, -1.002, -0.75], [0.0, 0.0, 0.0], [1.001, 1.002, 0.75]];
            for (p, e) in s.positions.iter().zip(expect) {
                for k in 0..3 {
                    assert!((p[k] as f64 - e[k]).abs() < 1e-4, "{name}: {p:?} vs {e:?}");
                }
            }
            let w = take_warnings();
            assert!(w.iter().any(|w| w.contains("recentred")), "{w:?}");
            assert_contains(&dir.load_err(name, las_bytes(&UTM, compressed)), &["point cloud; use --kind points"]);
        }
    }

    #[test]
    fn the_default_binary_builds_a_las_point_cloud() {
        let dir = TempDir::new();
        for (name, compressed) in [("cloud.las", false), ("cloud.laz", true)] {
            let path = dir.0.join(name);
            std::fs::write(&path, las_bytes(&UTM, compressed)).unwrap();
            let o = std::process::Command::new(env!("CARGO_BIN_EXE_kdsample"))
                .args(["build", path.to_str().unwrap(), "--kind", "points", "--json", "--quiet"])
                .output()
                .expect("run kdsample");
            assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
            let stats: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
            assert_eq!(stats["primitives"], 3, "{name}");
        }
    }

    #[test]
    fn las_never_panics() {
        never_panics("t.las", &las_bytes(&UTM, false), &["LASF", "\0", "1", " "], 0x1a5);
        never_panics("t.laz", &las_bytes(&UTM, true), &["LASF", "\0", "1", " "], 0x1a2);
    }
}

#[cfg(not(feature = "laz"))]
#[test]
fn las_without_the_feature_says_how_to_get_it() {
    let dir = TempDir::new();
    let msg = dir.load_err("survey.las", b"LASF\0\0\0\0");
    assert_contains(&msg, &["survey.las", "its `laz` feature"]);
}
