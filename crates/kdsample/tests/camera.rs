//! A scene's own camera: pbrt's `LookAt` + `Camera "perspective"` and glTF camera nodes, checked
//! against hand-computed frames; other pbrt camera types and `loopsubdiv` are noted.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::Vec3;
use kdsample::scene::{Camera, Scene};

/// A scratch directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("kdsample-camera-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    fn load(&self, name: &str, text: &str) -> Scene {
        let path = self.0.join(name);
        std::fs::write(&path, text).expect("write fixture");
        Scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{name}: {e}"))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const TRI: &str = "WorldBegin\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0] \"integer indices\" [0 1 2]\n";

fn assert_vec(what: &str, got: Vec3, want: Vec3) {
    assert!((got - want).abs().max_element() < 1e-6, "{what}: got {got}, want {want}");
}

fn assert_camera(c: &Camera, eye: Vec3, forward: Vec3, up: Vec3, right: Vec3, fov: f32) {
    assert_vec("eye", c.eye, eye);
    assert_vec("forward", c.forward, forward);
    assert_vec("up", c.up, up);
    assert_vec("right", c.right, right);
    assert!((c.fov_deg - fov).abs() < 1e-5, "fov {} vs {fov}", c.fov_deg);
}

#[test]
fn pbrt_look_at_and_perspective_camera_give_the_scene_camera() {
    let dir = TempDir::new();
    let s = dir.load(
        "y.pbrt",
        &format!("# a camera on +z\nLookAt 0 0 10  0 0 0  0 1 0\n\nCamera \"perspective\" \"float fov\" 40\n{TRI}"),
    );
    let c = s.camera.as_ref().expect("a camera");
    // pbrt's LookAt: dir = (0,0,-1), right = up x dir = (0,1,0) x (0,0,-1) = (-1,0,0), up = dir x right.
    assert_camera(c, Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z, Vec3::Y, Vec3::NEG_X, 40.0);
    assert_eq!(c.source, "pbrt Camera \"perspective\" (y.pbrt line 4)");
    assert!(s.notes.is_empty(), "{:?}", s.notes);

    // Z up: dir = (-10,0,-2)/sqrt(104), right = (0,0,1) x dir = (0,-1,0), up = dir x right = (-2,0,10)/sqrt(104).
    let s = dir.load("z.pbrt", &format!("LookAt 10 0 2  0 0 0  0 0 1\nCamera \"perspective\"\n{TRI}"));
    let k = 104f32.sqrt();
    let c = s.camera.as_ref().expect("a camera");
    assert_camera(
        c,
        Vec3::new(10.0, 0.0, 2.0),
        Vec3::new(-10.0, 0.0, -2.0) / k,
        Vec3::new(-2.0, 0.0, 10.0) / k,
        Vec3::NEG_Y,
        90.0,
    );

    // A handedness flip before LookAt flips right only, as in pbrt's image.
    let s = dir.load(
        "flip.pbrt",
        &format!("Scale -1 1 1\nLookAt 0 0 10  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" [ 40 ]\n{TRI}"),
    );
    assert_camera(s.camera.as_ref().unwrap(), Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z, Vec3::Y, Vec3::X, 40.0);

    // pbrt-v3's halffov wins when given.
    let s = dir.load("half.pbrt", &format!("Camera \"perspective\" \"float halffov\" 15 \"float fov\" 80\n{TRI}"));
    assert!((s.camera.unwrap().fov_deg - 30.0).abs() < 1e-6);
}

#[test]
fn other_pbrt_cameras_and_meshes_give_no_camera_and_loopsubdiv_is_noted() {
    let dir = TempDir::new();
    let s = dir.load("o.pbrt", &format!("LookAt 0 0 10  0 0 0  0 1 0\nCamera \"orthographic\"\n{TRI}"));
    assert!(s.camera.is_none());
    assert!(
        s.notes.iter().any(|n| n.contains("Camera \"orthographic\" (o.pbrt line 2)") && n.contains("standard view")),
        "{:?}",
        s.notes
    );
    let s = dir.load("bad.pbrt", &format!("Camera \"perspective\" \"float fov\" 200\n{TRI}"));
    assert!(s.camera.is_none() && s.notes.iter().any(|n| n.contains("fov")), "{:?}", s.notes);
    let s = dir.load("none.pbrt", TRI);
    assert!(s.camera.is_none() && s.notes.is_empty());
    let s = dir.load(
        "loop.pbrt",
        "WorldBegin\nShape \"loopsubdiv\" \"integer levels\" 3 \"point3 P\" [0 0 2 1 0 2 0 1 2] \"integer indices\" [0 1 2]\n",
    );
    assert!(s.notes.iter().any(|n| n.contains("1 loopsubdiv") && n.contains("not subdivided")), "{:?}", s.notes);
    assert!(Scene::load("builtin:tetra:1").unwrap().camera.is_none());
}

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

/// A glTF of one unindexed triangle (node 0) and the given cameras and further nodes.
fn gltf(cameras: &str, nodes: &str, roots: &str) -> String {
    let bin: Vec<u8> = [0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|c| c.to_le_bytes()).collect();
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":{roots}}}],"cameras":{cameras},
        "nodes":[{{"mesh":0}},{nodes}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
        "buffers":[{{"byteLength":36,"uri":"data:application/octet-stream;base64,{}"}}],
        "bufferViews":[{{"buffer":0,"byteLength":36}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}}]}}"#,
        b64(&bin)
    )
}

#[test]
fn gltf_first_perspective_camera_node_is_placed_by_its_world_transform() {
    let dir = TempDir::new();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let cameras = r#"[{"type":"orthographic","orthographic":{"xmag":1,"ymag":1,"zfar":10,"znear":0.1}},
        {"type":"perspective","perspective":{"yfov":0.5,"znear":0.1}},
        {"type":"perspective","perspective":{"yfov":1.0,"znear":0.1}}]"#;
    // Node 1: orthographic (skipped). Node 2: translate (10,0,0), child 3: the perspective camera, translated
    // (1,2,3) and turned 90 degrees about +y. Node 4, later in the traversal: another camera (not used).
    let nodes = format!(
        r#"{{"camera":0}},{{"translation":[10,0,0],"children":[3]}},
        {{"camera":1,"translation":[1,2,3],"rotation":[0,{h},0,{h}]}},{{"camera":2}}"#
    );
    let s = dir.load("cam.gltf", &gltf(cameras, &nodes, "[0,1,2,4]"));
    let c = s.camera.as_ref().expect("a camera");
    // R_y(90): (x, y, z) -> (z, y, -x); forward (0,0,-1) -> (-1,0,0), right (1,0,0) -> (0,0,-1).
    assert_camera(c, Vec3::new(11.0, 2.0, 3.0), Vec3::NEG_X, Vec3::Y, Vec3::NEG_Z, 0.5f32.to_degrees());
    assert_eq!(c.source, "glTF camera 1 (node 3 of cam.gltf)");
    let s = dir.load("nocam.gltf", &gltf(cameras, r#"{"camera":0}"#, "[0,1]"));
    assert!(s.camera.is_none());
}
