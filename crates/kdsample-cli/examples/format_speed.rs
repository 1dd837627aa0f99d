//! Loader throughput per format: loads SCENE, writes the same mesh as binary and ASCII PLY, binary and
//! ASCII STL, GLB, OFF, OBJ and XYZ into a scratch directory (removed after), and times `Scene::load` on
//! each (best of 3). Prints MB/s of file bytes and of positions (12 bytes per position as stored).
//!
//! `cargo run --release --example format_speed -- ../shared/scenes/dragon_vrip.ply.gz`
use std::io::Write;
use std::time::Instant;

use kdsample::scene::{PrimKind, Scene};

fn main() {
    let spec = std::env::args().nth(1).expect("usage: format_speed SCENE");
    let t = Instant::now();
    let s = Scene::load(&spec).expect("load");
    let src = std::fs::metadata(&spec).map(|m| m.len()).unwrap_or(0);
    println!(
        "{spec}: {} positions, {} triangles; as given ({} bytes on disk) loaded in {:.3} s",
        s.positions.len(),
        s.triangles.len(),
        src,
        t.elapsed().as_secs_f64()
    );
    let dir = std::env::temp_dir().join(format!("kdsample-format-speed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let (nv, nt) = (s.positions.len(), s.triangles.len());
    let files: Vec<(&str, Vec<u8>, usize)> = vec![
        ("ply (binary)", ply(&s, true), nv),
        ("ply (ascii)", ply(&s, false), nv),
        ("stl (binary)", stl_binary(&s), 3 * nt),
        ("stl (ascii)", stl_ascii(&s), 3 * nt),
        ("glb", glb(&s), nv),
        ("off", off(&s), nv),
        ("obj", obj(&s), nv),
        ("xyz (points)", xyz(&s), nv),
    ];
    println!("{:<14} {:>10} {:>8} {:>10} {:>12}", "format", "MB", "seconds", "file MB/s", "positions MB/s");
    for (name, bytes, positions) in files {
        let ext = name.split(' ').next().unwrap();
        let path = dir.join(format!("mesh.{ext}"));
        std::fs::File::create(&path).and_then(|mut f| f.write_all(&bytes)).expect("write");
        let kind = if ext == "xyz" { PrimKind::Points } else { PrimKind::Triangles };
        let (mut best, mut parse, mut read) = (f64::MAX, f64::MAX, f64::MAX);
        for _ in 0..3 {
            let t = Instant::now();
            let loaded = Scene::load_as(path.to_str().unwrap(), kind).expect("reload");
            best = best.min(t.elapsed().as_secs_f64());
            assert!(loaded.positions.len() >= nv.min(1));
            let t = Instant::now();
            let _ = kdsample::scene::load_mesh(&path).expect("reload");
            parse = parse.min(t.elapsed().as_secs_f64());
            let t = Instant::now();
            let _ = std::fs::read(&path).expect("read");
            read = read.min(t.elapsed().as_secs_f64());
        }
        let mb = bytes.len() as f64 / 1e6;
        let pos_mb = 12.0 * positions as f64 / 1e6;
        println!(
            "{name:<14} {mb:>10.1} {best:>8.3} {:>10.0} {:>12.0}   loader {parse:.3} s, Scene checks {:.3} s, file read {read:.3} s",
            mb / best,
            pos_mb / best,
            best - parse
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn ply(s: &Scene, binary: bool) -> Vec<u8> {
    let enc = if binary { "binary_little_endian" } else { "ascii" };
    let mut out = format!(
        "ply\nformat {enc} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        s.positions.len(),
        s.triangles.len()
    )
    .into_bytes();
    for p in &s.positions {
        if binary {
            p.to_array().iter().for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
        } else {
            writeln!(out, "{} {} {}", p.x, p.y, p.z).unwrap();
        }
    }
    for t in &s.triangles {
        if binary {
            out.push(3);
            t.iter().for_each(|&i| out.extend_from_slice(&(i as i32).to_le_bytes()));
        } else {
            writeln!(out, "3 {} {} {}", t[0], t[1], t[2]).unwrap();
        }
    }
    out
}

fn stl_binary(s: &Scene) -> Vec<u8> {
    let mut out = vec![0u8; 80];
    out.extend_from_slice(&(s.triangles.len() as u32).to_le_bytes());
    for t in s.triangle_soup() {
        out.extend_from_slice(&[0u8; 12]);
        t.iter().flat_map(|p| p.to_array()).for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
        out.extend_from_slice(&[0, 0]);
    }
    out
}

fn stl_ascii(s: &Scene) -> Vec<u8> {
    let mut out = b"solid mesh\n".to_vec();
    for t in s.triangle_soup() {
        out.extend_from_slice(b"facet normal 0 0 0\nouter loop\n");
        for p in t {
            writeln!(out, "vertex {} {} {}", p.x, p.y, p.z).unwrap();
        }
        out.extend_from_slice(b"endloop\nendfacet\n");
    }
    out.extend_from_slice(b"endsolid mesh\n");
    out
}

fn glb(s: &Scene) -> Vec<u8> {
    let mut bin: Vec<u8> = s.positions.iter().flat_map(|p| p.to_array()).flat_map(f32::to_le_bytes).collect();
    let pos_len = bin.len();
    bin.extend(s.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()));
    let (lo, hi) = (s.bounds.lo, s.bounds.hi);
    let mut json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],"buffers":[{{"byteLength":{}}}],
        "bufferViews":[{{"buffer":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{}}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":{},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},
        {{"bufferView":1,"componentType":5125,"count":{},"type":"SCALAR"}}]}}"#,
        bin.len(),
        bin.len() - pos_len,
        s.positions.len(),
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z,
        3 * s.triangles.len()
    )
    .into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&((28 + json.len() + bin.len()) as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

fn off(s: &Scene) -> Vec<u8> {
    let mut out = format!("OFF\n{} {} 0\n", s.positions.len(), s.triangles.len()).into_bytes();
    s.positions.iter().for_each(|p| writeln!(out, "{} {} {}", p.x, p.y, p.z).unwrap());
    s.triangles.iter().for_each(|t| writeln!(out, "3 {} {} {}", t[0], t[1], t[2]).unwrap());
    out
}

fn obj(s: &Scene) -> Vec<u8> {
    let mut out = Vec::new();
    s.positions.iter().for_each(|p| writeln!(out, "v {} {} {}", p.x, p.y, p.z).unwrap());
    s.triangles.iter().for_each(|t| writeln!(out, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap());
    out
}

fn xyz(s: &Scene) -> Vec<u8> {
    let mut out = Vec::new();
    s.positions.iter().for_each(|p| writeln!(out, "{} {} {}", p.x, p.y, p.z).unwrap());
    out
}
