//! pbrt scene input: transforms checked against hand-computed corners, includes, instances, nested
//! attributes, PLY meshes beside the file, errors that name file, line and token, no panics on
//! truncated or garbage files; and the `corners` kind built from it.

#[path = "../../kdsample/tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

use kdsample::kdtree::{BuildParams, KdTree, Points};
use kdsample::sample::{PrimSet, SampleSpec};
use kdsample::scene::{PrimKind, Scene, SceneError, pbrt};
use kdsample::verify::verify_points;

/// A scratch directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("kdsample-pbrt-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    /// Writes `bytes` to `name` (subdirectories made) and returns the path as a string.
    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> String {
        let path = self.0.join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, bytes).expect("write fixture");
        path.to_str().expect("utf-8 temp path").to_string()
    }

    fn load(&self, name: &str, text: &str) -> Result<Scene, SceneError> {
        Scene::load(&self.write(name, text))
    }

    fn load_ok(&self, name: &str, text: &str) -> Scene {
        self.load(name, text).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    fn load_err(&self, name: &str, text: &str) -> String {
        match self.load(name, text) {
            Ok(s) => panic!("{name}: expected an error, got {} triangles", s.triangles.len()),
            Err(e) => e.to_string(),
        }
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn assert_contains(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "error message {msg:?} does not contain {p:?}");
    }
}

/// The scene's triangles as corner arrays, in file order.
fn soup(s: &Scene) -> Vec<[[f32; 3]; 3]> {
    s.triangle_soup().iter().map(|t| t.map(|p| p.to_array())).collect()
}

fn assert_near(got: &[[[f32; 3]; 3]], want: &[[[f32; 3]; 3]]) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for (g, w) in got.iter().zip(want) {
        for (a, b) in g.iter().flatten().zip(w.iter().flatten()) {
            assert!((a - b).abs() < 1e-5, "{got:?} vs {want:?}");
        }
    }
}

/// One triangle (0,0,0) (1,0,0) (0,1,0), without indices.
const TRI: &str = "Shape \"trianglemesh\" \"point3 P\" [0 0 0  1 0 0  0 1 0]\n";
const UNIT: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

fn map(f: impl Fn([f32; 3]) -> [f32; 3]) -> [[f32; 3]; 3] {
    UNIT.map(f)
}

fn ascii_ply(offset: f32) -> String {
    format!(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         element face 1\nproperty list uchar int vertex_indices\nend_header\n\
         {o} 0 0\n{p} 0 0\n{p} 1 0\n{o} 1 0\n4 0 1 2 3\n",
        o = offset,
        p = offset + 1.0
    )
}

#[test]
fn translate_scale_rotate_move_corners_as_computed_by_hand() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nAttributeBegin\nTranslate 1 2 3\n{TRI}AttributeEnd\n\
         AttributeBegin\nScale 2 3 4\n{TRI}AttributeEnd\n\
         AttributeBegin\nRotate 90 0 0 1\n{TRI}AttributeEnd\n\
         AttributeBegin\nTranslate 10 0 0\nScale 2 2 2\n{TRI}AttributeEnd\n"
    );
    let s = dir.load_ok("t.pbrt", &text);
    assert_near(
        &soup(&s),
        &[
            map(|p| [p[0] + 1.0, p[1] + 2.0, p[2] + 3.0]),
            map(|p| [2.0 * p[0], 3.0 * p[1], 4.0 * p[2]]),
            // 90 degrees about +z: x -> y, y -> -x.
            map(|p| [-p[1], p[0], p[2]]),
            // Translate then Scale: the scale applies first to the points.
            map(|p| [2.0 * p[0] + 10.0, 2.0 * p[1], 2.0 * p[2]]),
        ],
    );
}

#[test]
fn transform_and_concat_transform_read_16_numbers_column_major() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nTransformBegin\nTransform [1 0 0 0  0 1 0 0  0 0 1 0  5 6 7 1]\n{TRI}TransformEnd\n\
         TransformBegin\nScale 2 2 2\nConcatTransform 1 0 0 0  0 1 0 0  0 0 1 0  1 0 0 1\n{TRI}TransformEnd\n\
         TransformBegin\nTranslate 9 9 9\nIdentity\n{TRI}TransformEnd\n"
    );
    let s = dir.load_ok("t.pbrt", &text);
    assert_near(
        &soup(&s),
        &[map(|p| [p[0] + 5.0, p[1] + 6.0, p[2] + 7.0]), map(|p| [2.0 * p[0] + 2.0, 2.0 * p[1], 2.0 * p[2]]), UNIT],
    );
}

#[test]
fn nested_attributes_restore_the_transform_of_their_begin() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nTranslate 1 0 0\nAttributeBegin\nTranslate 0 1 0\nAttributeBegin\nTranslate 0 0 1\n{TRI}\
         AttributeEnd\n{TRI}AttributeEnd\n{TRI}"
    );
    let s = dir.load_ok("t.pbrt", &text);
    assert_near(
        &soup(&s),
        &[
            map(|p| [p[0] + 1.0, p[1] + 1.0, p[2] + 1.0]),
            map(|p| [p[0] + 1.0, p[1] + 1.0, p[2]]),
            map(|p| [p[0] + 1.0, p[1], p[2]]),
        ],
    );
}

#[test]
fn camera_transform_before_world_begin_does_not_move_shapes() {
    let dir = TempDir::new();
    let text = format!(
        "LookAt 3 4 5  0 0 0  0 1 0\nScale -1 1 1\nCamera \"perspective\" \"float fov\" [45]\n\
         Film \"rgb\" \"string filename\" \"x.exr\" \"integer xresolution\" 10\nSampler \"halton\"\n\
         WorldBegin\nLightSource \"infinite\" \"rgb L\" [1 1 1]\nMaterial \"diffuse\"\n{TRI}"
    );
    assert_near(&soup(&dir.load_ok("t.pbrt", &text)), &[UNIT]);
}

#[test]
fn coordinate_system_is_named_and_recalled() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nTranslate 0 0 4\nCoordinateSystem \"lifted\"\nIdentity\nCoordSysTransform \"lifted\"\n{TRI}\
         CoordSysTransform \"world\"\n{TRI}"
    );
    assert_near(&soup(&dir.load_ok("t.pbrt", &text)), &[map(|p| [p[0], p[1], p[2] + 4.0]), UNIT]);
}

#[test]
fn includes_resolve_relative_to_the_including_file_and_nest() {
    let dir = TempDir::new();
    dir.write("sub/inner.pbrt", format!("Translate 0 0 1\n{TRI}"));
    dir.write("sub/outer.pbrt", "AttributeBegin\nInclude \"inner.pbrt\"\nAttributeEnd\n");
    let main = dir.write("main.pbrt", format!("WorldBegin\nImport \"sub/outer.pbrt\"\n{TRI}"));
    let s = Scene::load(&main).unwrap();
    assert_near(&soup(&s), &[map(|p| [p[0], p[1], p[2] + 1.0]), UNIT]);
    let (_, summary) = pbrt::load(Path::new(&main), false).unwrap();
    assert_eq!(summary.includes, 2);
}

#[test]
fn include_cycle_is_an_error_naming_the_chain() {
    let dir = TempDir::new();
    dir.write("a.pbrt", "Include \"b.pbrt\"\n");
    dir.write("b.pbrt", format!("{TRI}Include \"a.pbrt\"\n"));
    let msg = Scene::load(&dir.write("main.pbrt", "WorldBegin\nInclude \"a.pbrt\"\n")).unwrap_err().to_string();
    assert_contains(&msg, &["b.pbrt:2:", "Include \"a.pbrt\"", "include cycle", "a.pbrt -> "]);
    let msg = dir.load_err("self.pbrt", "WorldBegin\n\nInclude \"self.pbrt\"\n");
    assert_contains(&msg, &["self.pbrt:3:", "include cycle"]);
}

#[test]
fn object_instances_are_flattened_into_world_space_and_counted() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nObjectBegin \"tri\"\nTranslate 1 0 0\n{TRI}ObjectEnd\n\
         ObjectInstance \"tri\"\nAttributeBegin\nTranslate 0 5 0\nObjectInstance \"tri\"\nAttributeEnd\n\
         {TRI}"
    );
    let path = dir.write("inst.pbrt", &text);
    let s = Scene::load(&path).unwrap();
    // The object's own transform, then the instance's; the definition itself draws nothing.
    assert_near(&soup(&s), &[map(|p| [p[0] + 1.0, p[1], p[2]]), map(|p| [p[0] + 1.0, p[1] + 5.0, p[2]]), UNIT]);
    let (_, summary) = pbrt::load(Path::new(&path), false).unwrap();
    assert_eq!((summary.instances, summary.shapes), (2, 3));
    assert!(s.notes.iter().any(|n| n.contains("2 object instance(s) flattened")), "{:?}", s.notes);
    let msg = dir.load_err("noobj.pbrt", "WorldBegin\nObjectInstance \"nope\"\n");
    assert_contains(&msg, &["noobj.pbrt:2:", "\"nope\"", "no such object"]);
}

#[test]
fn plymesh_beside_the_file_loads_plain_and_gzipped_with_the_transform() {
    let dir = TempDir::new();
    dir.write("geometry/quad.ply", ascii_ply(0.0));
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(ascii_ply(3.0).as_bytes()).unwrap();
    dir.write("geometry/quad3.ply.gz", gz.finish().unwrap());
    let text = "WorldBegin\nAttributeBegin\nTranslate 0 0 2\nShape \"plymesh\" \"string filename\" \
                \"geometry/quad.ply\"\nAttributeEnd\nShape \"plymesh\" \"string filename\" [\"geometry/quad3.ply.gz\"]\n";
    let s = dir.load_ok("scene.pbrt", text);
    assert_near(
        &soup(&s),
        &[
            [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [1.0, 1.0, 2.0]],
            [[0.0, 0.0, 2.0], [1.0, 1.0, 2.0], [0.0, 1.0, 2.0]],
            [[3.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 1.0, 0.0]],
            [[3.0, 0.0, 0.0], [4.0, 1.0, 0.0], [3.0, 1.0, 0.0]],
        ],
    );
}

#[test]
fn missing_mesh_file_names_the_scene_file_line_and_token() {
    let dir = TempDir::new();
    let msg = dir.load_err("scene.pbrt", "WorldBegin\n\nShape \"plymesh\" \"string filename\" \"gone.ply\"\n");
    assert_contains(&msg, &["scene.pbrt:3:", "Shape \"plymesh\" \"gone.ply\"", "gone.ply", "cannot read"]);
    let msg = dir.load_err("inc.pbrt", "WorldBegin\nInclude \"missing.pbrt\"\n");
    assert_contains(&msg, &["inc.pbrt:2:", "Include \"missing.pbrt\"", "cannot read"]);
}

#[test]
fn other_shapes_are_skipped_and_named_in_one_warning() {
    let dir = TempDir::new();
    let text = format!(
        "WorldBegin\nShape \"sphere\" \"float radius\" 2\nShape \"disk\"\nShape \"sphere\"\n{TRI}\
         Shape \"curve\" \"point3 P\" [0 0 0 1 1 1 2 2 2 3 3 3] \"string type\" \"flat\" \"bool x\" true\n"
    );
    let s = dir.load_ok("t.pbrt", &text);
    assert_eq!(s.triangles.len(), 1);
    let warnings: Vec<&String> = s.notes.iter().filter(|n| n.contains("skipped")).collect();
    assert_eq!(warnings.len(), 1, "{:?}", s.notes);
    assert_contains(warnings[0], &["skipped 4", "curve x1", "disk x1", "sphere x2"]);
}

#[test]
fn trianglemesh_bilinearmesh_and_loopsubdiv_give_their_triangles() {
    let dir = TempDir::new();
    let text = "WorldBegin\n\
        Shape \"trianglemesh\" \"point P\" [0 0 0 1 0 0 1 1 0 0 1 0] \"integer indices\" [0 1 2 0 2 3] \
        \"normal N\" [0 0 1 0 0 1 0 0 1 0 0 1]\n\
        Shape \"bilinearmesh\" \"point3 P\" [0 0 1 1 0 1 0 1 1 1 1 1]\n\
        Shape \"loopsubdiv\" \"integer levels\" 3 \"point3 P\" [0 0 2 1 0 2 0 1 2] \"integer indices\" [0 1 2]\n";
    let s = dir.load_ok("t.pbrt", text);
    assert_near(
        &soup(&s),
        &[
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]],
            [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            // p00 p10 p01 p11: the quad p00 p10 p11 p01.
            [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]],
            [[0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]],
            // The control mesh, not subdivided.
            [[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]],
        ],
    );
}

#[test]
fn bad_input_errors_name_file_line_and_token() {
    let dir = TempDir::new();
    let cases: [(&str, &[&str]); 10] = [
        ("WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0\n", &[":2:", "Shape", "]"]),
        ("WorldBegin\n\nShape \"trianglemesh\n", &[":3:", "unterminated string"]),
        ("WorldBegin\nFrobnicate 1 2\n", &[":2:", "unknown directive Frobnicate"]),
        (
            "WorldBegin\n\n\nShape \"trianglemesh\" \"float P\" [0 0 0 1 0 0 0 1 0]\n",
            &[":4:", "\"float P\"", "wrong type"],
        ),
        (
            "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 7]\n",
            &[":2:", "index 7 out of range"],
        ),
        (
            "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 1.5]\n",
            &[":2:", "1.5"],
        ),
        ("WorldBegin\nTranslate 1 x 3\n", &[":2:", "Translate", "expected a number, got x"]),
        ("WorldBegin\nAttributeEnd\n", &[":2:", "AttributeEnd without a matching Begin"]),
        ("WorldBegin\nShape \"plymesh\" \"string filename\" \"a.obj\"\n", &[":2:", "a.obj", ".ply"]),
        (
            "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"point3 Q\" [1 \"a\"]\n",
            &[":2:", "mix"],
        ),
    ];
    for (text, parts) in cases {
        let msg = dir.load_err("bad.pbrt", text);
        assert_contains(&msg, &["bad.pbrt"]);
        assert_contains(&msg, parts);
    }
}

#[test]
fn every_truncation_loads_or_errors() {
    let dir = TempDir::new();
    dir.write("geometry/quad.ply", ascii_ply(0.0));
    let text = format!(
        "LookAt 0 0 5 0 0 0 0 1 0\nCamera \"perspective\"\nWorldBegin\nAttributeBegin # a comment\n\
         Translate 1 2 3\nRotate 30 1 1 0\n{TRI}AttributeEnd\nObjectBegin \"o\"\n{TRI}ObjectEnd\n\
         ObjectInstance \"o\"\nShape \"plymesh\" \"string filename\" \"geometry/quad.ply\"\n\
         Transform [1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1]\nShape \"sphere\"\n"
    );
    assert_eq!(dir.load_ok("full.pbrt", &text).triangles.len(), 4);
    let bytes = text.as_bytes();
    for cut in 0..bytes.len() {
        let _ = Scene::load(&dir.write("cut.pbrt", &bytes[..cut]));
    }
}

#[test]
fn random_garbage_never_panics() {
    let dir = TempDir::new();
    let alphabet = [
        "Shape",
        "\"trianglemesh\"",
        "\"plymesh\"",
        "\"point3 P\"",
        "\"integer indices\"",
        "\"string filename\"",
        "[",
        "]",
        " ",
        "\n",
        "0",
        "1",
        "-2.5",
        "1e40",
        "nan",
        "\"",
        "#",
        "AttributeBegin",
        "AttributeEnd",
        "ObjectBegin",
        "ObjectEnd",
        "ObjectInstance",
        "\"o\"",
        "Include",
        "\"x.pbrt\"",
        "Translate",
        "Transform",
        "WorldBegin",
        "true",
        "\u{e9}",
        "\\",
    ];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..400 {
        let n = (next() % 200) as usize;
        let text: String = (0..n).map(|_| alphabet[(next() % alphabet.len() as u64) as usize]).collect();
        let _ = dir.load("tokens.pbrt", &text);
        let raw: Vec<u8> = (0..n).map(|_| next() as u8).collect();
        let _ = Scene::load(&dir.write("raw.pbrt", &raw));
        let _ = Scene::load(&dir.write("raw.pbrt.gz", &raw));
    }
}

#[test]
fn corners_are_three_per_triangle_in_order_with_duplicates_kept() {
    let dir = TempDir::new();
    let s = dir.load_ok(
        "q.pbrt",
        "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 1 1 0 0 1 0] \"integer indices\" [0 1 2 0 2 3]\n",
    );
    let c = s.corners();
    assert_eq!(c.len(), 3 * s.triangles.len());
    let want: Vec<[f32; 3]> = soup(&s).into_iter().flatten().collect();
    assert_eq!(c.iter().map(|p| p.to_array()).collect::<Vec<_>>(), want);
    assert_eq!(s.unique_points().len(), 4);
    assert_eq!(PrimSet::from_scene(&s, PrimKind::Corners).len(), 6);
}

#[test]
fn corners_sampled_trees_hold_every_corner_and_locate_it() {
    let scene = Scene::load("builtin:mountain:6").unwrap();
    let set = PrimSet::from_scene(&scene, PrimKind::Corners);
    let PrimSet::Points(pts) = &set else { panic!("corners are points") };
    assert_eq!(pts.len(), 3 * scene.triangles.len());
    for p in [100.0, 30.0, 5.0] {
        let b = set.sampled(&BuildParams::thesis(), &SampleSpec::new(p, 2), 0).unwrap();
        assert_eq!(b.stats.primitives, pts.len());
        assert!(b.tree.prim_indices().len() >= pts.len());
        assert!(verify_points(&b.tree, pts).is_empty(), "{p}%");
    }
}

#[test]
fn exact_duplicate_points_stop_at_the_depth_and_leaf_rules() {
    // 5,000 copies of one point and 5,000 of another: no plane separates copies, so leaves are big.
    let mut pts = vec![glam::Vec3::new(0.25, 0.5, 0.75); 5000];
    pts.extend(std::iter::repeat_n(glam::Vec3::new(1.0, 2.0, 3.0), 5000));
    for params in
        [BuildParams::thesis(), BuildParams::pbrt(), BuildParams { empty_bonus: 0.0, ..BuildParams::thesis() }]
    {
        let tree = KdTree::build(&Points(&pts), &params);
        let stats = tree.stats(pts.len(), 0);
        assert!(stats.max_depth <= tree.max_depth_limit(), "{params:?}");
        assert_eq!(stats.prim_refs, pts.len(), "{params:?}");
        assert!(verify_points(&tree, &pts).is_empty());
    }
}

#[test]
fn build_cli_accepts_pbrt_and_corners() {
    let dir = TempDir::new();
    let path = dir.write("q.pbrt", format!("WorldBegin\n{TRI}Translate 0 0 1\n{TRI}Shape \"disk\"\n"));
    let out = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(["build", &path, "--kind", "corners", "--preset", "thesis", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((v["kind"].as_str(), v["primitives"].as_u64()), (Some("corners"), Some(6)));
    assert!(String::from_utf8_lossy(&out.stderr).contains("disk x1"));
    let out =
        Command::new(env!("CARGO_BIN_EXE_kdsample")).args(["verify", &path, "--kind", "corners"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn bmw_loads_with_its_792746_triangles_when_shared_scenes_are_present() {
    let Some(spec) = common::shared_scene("bmw-m6/bmw-m6.pbrt") else { return };
    let s = Scene::load(&spec).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.triangles.len() + s.degenerate_skipped, 792_746);
    assert_eq!(s.corners().len(), 3 * s.triangles.len());
    assert!(s.notes.is_empty(), "{:?}", s.notes);
}

#[test]
fn instances_doubling_per_line_end_in_an_error_not_out_of_memory() {
    let dir = TempDir::new();
    let mut text = format!("WorldBegin\nObjectBegin \"o0\"\n{TRI}ObjectEnd\n");
    for i in 1..40 {
        let p = i - 1;
        text += &format!("ObjectBegin \"o{i}\"\nObjectInstance \"o{p}\"\nObjectInstance \"o{p}\"\nObjectEnd\n");
    }
    text += "ObjectInstance \"o39\"\n";
    let msg = dir.load_err("bomb.pbrt", &text);
    assert_contains(&msg, &["bomb.pbrt:", "ObjectInstance", "after flattening instances"]);
}

#[test]
fn experiment_on_a_bmw_named_scene_with_corners_writes_the_side_by_side_table() {
    let dir = TempDir::new();
    // A small stand-in named like the BMW: a 12 x 12 grid of quads.
    let n = 12;
    let mut p = String::new();
    let mut idx = String::new();
    for i in 0..=n {
        for j in 0..=n {
            p += &format!("{i} {j} {} ", (i * j) % 3);
        }
    }
    for i in 0..n {
        for j in 0..n {
            let a = i * (n + 1) + j;
            idx += &format!("{a} {} {} {a} {} {} ", a + 1, a + n + 2, a + n + 2, a + n + 1);
        }
    }
    let scene = dir.write(
        "bmw-m6-small.pbrt",
        format!("WorldBegin\nShape \"trianglemesh\" \"point3 P\" [{p}] \"integer indices\" [{idx}]\n"),
    );
    let out_dir = dir.0.join("out");
    let out = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(["experiment", &scene, "--kind", "corners", "--preset", "thesis", "--seeds", "1"])
        .args(["--percents", "100,10", "--modes", "refill", "--full-builders", "none"])
        .args(["--no-trace", "--quiet", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).unwrap();
    assert_eq!(csv.lines().filter(|l| l.contains(",corners,thesis,")).count(), 2, "{csv}");
    let report = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    let section = report.split("## The thesis's BMW beside ours").nth(1).expect("the BMW section");
    assert_contains(section, &["| 100 | ", "| 10 | ", "20.37", "95684", "Why they differ"]);
}
