//! glTF 2.0 (`.gltf` with external or data-URI buffers, `.glb`) via the `gltf` crate for the document
//! (parsed and validated JSON). Accessors are read here, bounds-checked, rather than by the crate's
//! reader, which can overflow on hostile counts. Every triangle primitive of every mesh reached from the
//! scene is placed by its node's world transform; POINTS primitives form a point cloud; lines are
//! skipped with a count. The first node with a perspective camera, in the default scene's traversal
//! order, gives the scene's [`Camera`].
use std::io::{BufRead, Read};
use std::path::Path;

use glam::{DMat4, DQuat, DVec3, Vec3};
use gltf::mesh::Mode;
use gltf::{Gltf, Semantic, accessor::DataType, accessor::Dimensions, buffer::Source};

use super::{Camera, Location, Mesh, SceneError, quote, quote_whole, warn};

/// Reads a glTF 2.0 file: all triangles of the default scene (or, without scenes, of every root node).
pub fn load(path: &Path, reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    load_with_camera(path, reader).map(|(mesh, _)| mesh)
}

/// As [`load`], with the camera of the first node (depth first, children in order, as the meshes are
/// placed) that has a perspective camera: eye = world (0,0,0), forward = world (0,0,-1), up = world
/// (0,1,0), right = world (1,0,0), and `yfov` (glTF's vertical angle) as the field of view.
pub fn load_with_camera(path: &Path, mut reader: Box<dyn BufRead>) -> Result<(Mesh, Option<Camera>), SceneError> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).map_err(|err| SceneError::Io { path: path.into(), err })?;
    let err = |msg: String| SceneError::Parse { path: path.into(), loc: Location::None, msg };
    let raw = Gltf::from_slice_without_validation(&bytes).map_err(|e| err(describe(&e)))?;
    // gltf-json's validation indexes the POSITION accessor before checking it exists: check first.
    let mut json = raw.document.into_json();
    // glTF 2.0 section 3.12: a loader must refuse a file that requires an extension it does not support.
    if let Some(ext) = json.extensions_required.iter().find(|e| !ignorable_extension(e)) {
        return Err(err(format!(
            "requires extension {ext}, which kdsample does not read (its triangles could not be placed exactly)"
        )));
    }
    // The looks-only ones are met by reading the geometry as usual (the crate's validation refuses any).
    json.extensions_required.clear();
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(acc) = prim.attributes.get(&gltf::json::validation::Checked::Valid(Semantic::Positions))
                && acc.value() >= json.accessors.len()
            {
                let msg = format!("mesh {m} primitive {p}: POSITION accessor {} does not exist", acc.value());
                return Err(err(msg));
            }
        }
    }
    let document = gltf::Document::from_json(json).map_err(|e| err(describe(&e)))?;
    let gltf = Gltf { document, blob: raw.blob };
    drop(bytes);
    let buffers = resolve_buffers(path, &gltf)?;
    let doc = &gltf.document;

    // Nodes must form trees: a node with two parents or on a cycle is rejected before traversal.
    let n_nodes = doc.nodes().len();
    let mut parent: Vec<Option<usize>> = vec![None; n_nodes];
    for node in doc.nodes() {
        for child in node.children() {
            if let Some(p) = parent[child.index()] {
                return Err(err(format!(
                    "node {} is a child of nodes {p} and {} (glTF nodes must form trees)",
                    child.index(),
                    node.index()
                )));
            }
            parent[child.index()] = Some(node.index());
        }
    }
    let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().map(|n| n.index()).collect(),
        None => (0..n_nodes).filter(|&i| parent[i].is_none()).collect(),
    };
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut out = Out { mesh: Mesh::default(), points: Vec::new(), lines: 0 };
    let mut camera: Option<Camera> = None;
    let mut visited = vec![false; n_nodes];
    let mut stack: Vec<(usize, DMat4)> = roots.iter().rev().map(|&r| (r, DMat4::IDENTITY)).collect();
    while let Some((i, parent_world)) = stack.pop() {
        if std::mem::replace(&mut visited[i], true) {
            return Err(err(format!("node graph is recursive or shared: node {i} is reached twice")));
        }
        let node = &nodes[i];
        let world =
            parent_world * local_transform(node).ok_or_else(|| err(format!("node {i} has a non-finite transform")))?;
        if camera.is_none() {
            camera = node_camera(path, node, &world);
        }
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                let ctx = Prim { path, mesh: mesh.index(), prim: prim.index(), buffers: &buffers };
                add_primitive(&ctx, &prim, &world, &mut out)?;
            }
        }
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child.index(), world));
        }
    }
    if out.lines > 0 {
        warn(path, &format!("{} line primitive(s) skipped (only triangles and points are used)", out.lines));
    }
    if out.mesh.triangles.is_empty() {
        if !out.points.is_empty() {
            return Ok((Mesh { positions: out.points, triangles: Vec::new() }, camera));
        }
        return Err(SceneError::NoFaces { path: path.into() });
    }
    if !out.points.is_empty() {
        warn(path, &format!("{} points of POINTS primitives ignored beside the triangles", out.points.len()));
    }
    Ok((out.mesh, camera))
}

/// The camera of `node` placed by its world transform, if it has a perspective one.
fn node_camera(path: &Path, node: &gltf::Node, world: &DMat4) -> Option<Camera> {
    let cam = node.camera()?;
    let gltf::camera::Projection::Perspective(p) = cam.projection() else { return None };
    let file = path.file_name().unwrap_or(path.as_os_str()).to_string_lossy();
    let source = format!("glTF camera {} (node {} of {file})", cam.index(), node.index());
    Camera::from_transform(world, -1.0, p.yfov().to_degrees(), source)
}

/// Required extensions that change only looks (materials, textures, lights), never positions or indices:
/// a file that requires one loads, its geometry read as usual.
fn ignorable_extension(name: &str) -> bool {
    name.starts_with("KHR_materials_")
        || name.starts_with("KHR_texture_")
        || matches!(name, "KHR_lights_punctual" | "EXT_texture_webp" | "EXT_texture_avif" | "MSFT_texture_dds")
}

/// What the traversal collects.
struct Out {
    mesh: Mesh,
    points: Vec<Vec3>,
    lines: usize,
}

/// One primitive being read, for messages.
struct Prim<'a> {
    path: &'a Path,
    mesh: usize,
    prim: usize,
    buffers: &'a [Vec<u8>],
}

impl Prim<'_> {
    fn err(&self, msg: String) -> SceneError {
        let loc = Location::Element(format!("mesh {} primitive", self.mesh), self.prim);
        SceneError::Parse { path: self.path.into(), loc, msg }
    }

    /// The bytes of `count` items of `size` bytes of `acc`, checked against its view and buffer, with
    /// the stride between items.
    fn data<'b>(&'b self, acc: &gltf::Accessor, size: usize, what: &str) -> Result<(&'b [u8], usize), SceneError> {
        if acc.sparse().is_some() {
            return Err(self.err(format!("{what}: sparse accessors are not supported")));
        }
        let Some(view) = acc.view() else {
            return Err(self.err(format!("{what}: accessor {} has no buffer view", acc.index())));
        };
        let buffer = self.buffers.get(view.buffer().index()).map(Vec::as_slice).unwrap_or_default();
        let stride = view.stride().unwrap_or(size);
        let count = acc.count();
        let short = || self.err(format!("{what}: accessor {} reaches past the end of its buffer", acc.index()));
        let view_end = view.offset().checked_add(view.length()).filter(|&e| e <= buffer.len()).ok_or_else(short)?;
        let start = view.offset().checked_add(acc.offset()).ok_or_else(short)?;
        if count == 0 {
            return Ok((&[], stride));
        }
        let end = stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(size))
            .and_then(|x| x.checked_add(start))
            .filter(|&e| e <= view_end)
            .ok_or_else(short)?;
        Ok((&buffer[start..end], stride))
    }
}

/// Appends one primitive: its positions transformed by `world`, its triangles (or points).
fn add_primitive(ctx: &Prim, prim: &gltf::Primitive, world: &DMat4, out: &mut Out) -> Result<(), SceneError> {
    let mode = prim.mode();
    if matches!(mode, Mode::Lines | Mode::LineLoop | Mode::LineStrip) {
        out.lines += 1;
        return Ok(());
    }
    let acc = prim.get(&Semantic::Positions).ok_or_else(|| ctx.err("no POSITION attribute".into()))?;
    if acc.data_type() != DataType::F32 || acc.dimensions() != Dimensions::Vec3 {
        return Err(ctx.err(format!(
            "POSITION must be float VEC3, found {:?} {:?}",
            acc.data_type(),
            acc.dimensions()
        )));
    }
    let (data, stride) = ctx.data(&acc, 12, "POSITION")?;
    let n = acc.count();
    let mut positions = Vec::with_capacity(n);
    for i in 0..n {
        let at = i * stride;
        let f = |k: usize| {
            let b = &data[at + 4 * k..at + 4 * k + 4];
            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
        };
        let p = Vec3::new(f(0), f(1), f(2));
        if !p.is_finite() {
            let loc = Location::Element(format!("mesh {} primitive {} vertex", ctx.mesh, ctx.prim), i);
            return Err(SceneError::NonFinite { path: ctx.path.into(), loc });
        }
        let q = world.transform_point3(p.as_dvec3()).as_vec3();
        if !q.is_finite() {
            return Err(ctx.err(format!("vertex {i} is not finite after its node's transform")));
        }
        positions.push(q);
    }
    if mode == Mode::Points {
        out.points.extend(positions);
        return Ok(());
    }
    let indices: Vec<u32> = match prim.indices() {
        None => (0..n as u32).collect(),
        Some(acc) => {
            let size = match acc.data_type() {
                DataType::U8 => 1,
                DataType::U16 => 2,
                DataType::U32 => 4,
                t => return Err(ctx.err(format!("indices must be unsigned integers, found {t:?}"))),
            };
            if acc.dimensions() != Dimensions::Scalar {
                return Err(ctx.err("indices must be SCALAR".into()));
            }
            let (data, stride) = ctx.data(&acc, size, "indices")?;
            let mut v = Vec::with_capacity(acc.count());
            for i in 0..acc.count() {
                let b = &data[i * stride..i * stride + size];
                let index = match size {
                    1 => b[0] as u32,
                    2 => u16::from_le_bytes([b[0], b[1]]) as u32,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                };
                if index as usize >= n {
                    let loc = Location::Element(format!("mesh {} primitive {} index", ctx.mesh, ctx.prim), i);
                    return Err(SceneError::IndexOutOfRange {
                        path: ctx.path.into(),
                        loc,
                        index: index.into(),
                        count: n,
                    });
                }
                v.push(index);
            }
            v
        }
    };
    let base = out.mesh.positions.len();
    if base + n > u32::MAX as usize {
        return Err(ctx.err("too many vertices".into()));
    }
    out.mesh.positions.extend(positions);
    let b = base as u32;
    let tris = &mut out.mesh.triangles;
    match mode {
        Mode::TriangleStrip => {
            for i in 0..indices.len().saturating_sub(2) {
                let (a, c) = if i % 2 == 0 { (indices[i], indices[i + 1]) } else { (indices[i + 1], indices[i]) };
                tris.push([b + a, b + c, b + indices[i + 2]]);
            }
        }
        Mode::TriangleFan => {
            for i in 1..indices.len().saturating_sub(1) {
                tris.push([b + indices[0], b + indices[i], b + indices[i + 1]]);
            }
        }
        _ => {
            if !indices.len().is_multiple_of(3) {
                warn(
                    ctx.path,
                    &format!(
                        "mesh {} primitive {}: {} indices, not a multiple of 3; the rest ignored",
                        ctx.mesh,
                        ctx.prim,
                        indices.len()
                    ),
                );
            }
            tris.extend(indices.chunks_exact(3).map(|t| [b + t[0], b + t[1], b + t[2]]));
        }
    }
    Ok(())
}

/// A node's local transform (matrix, or translation * rotation * scale), `None` if not finite.
fn local_transform(node: &gltf::Node) -> Option<DMat4> {
    let m = match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => DMat4::from_cols_array_2d(&matrix.map(|c| c.map(f64::from))),
        gltf::scene::Transform::Decomposed { translation: t, rotation: r, scale: s } => {
            let q = DQuat::from_xyzw(r[0].into(), r[1].into(), r[2].into(), r[3].into());
            let q = if q.length() > 0.0 { q.normalize() } else { DQuat::IDENTITY };
            DMat4::from_scale_rotation_translation(DVec3::from(s.map(f64::from)), q, DVec3::from(t.map(f64::from)))
        }
    };
    m.is_finite().then_some(m)
}

/// The bytes of every buffer: the GLB's BIN chunk, a data URI, or a file beside the glTF.
fn resolve_buffers(path: &Path, gltf: &Gltf) -> Result<Vec<Vec<u8>>, SceneError> {
    let mut out = Vec::new();
    for buffer in gltf.document.buffers() {
        let i = buffer.index();
        let err =
            |msg: String| SceneError::Parse { path: path.into(), loc: Location::Element("buffer".into(), i), msg };
        let data = match buffer.source() {
            Source::Bin => {
                gltf.blob.clone().ok_or_else(|| err("refers to the GLB's binary chunk, which is missing".into()))?
            }
            Source::Uri(uri) if uri.starts_with("data:") => {
                let payload = uri.split_once(";base64,").map(|(_, d)| d);
                let payload = payload.ok_or_else(|| err("data URI is not base64".into()))?;
                base64(payload).ok_or_else(|| err("malformed base64 in data URI".into()))?
            }
            Source::Uri(uri) => {
                if uri.contains("://") {
                    return Err(err(format!("'{}': only local files and data URIs are read", quote(uri))));
                }
                let file = path.parent().unwrap_or(Path::new(".")).join(percent_decode(uri));
                std::fs::read(&file).map_err(|e| err(format!("cannot read {}: {e}", file.display())))?
            }
        };
        if data.len() < buffer.length() {
            return Err(err(format!("has {} bytes, fewer than the {} it declares", data.len(), buffer.length())));
        }
        out.push(data);
    }
    Ok(out)
}

/// Decodes standard base64 (padding optional); `None` on any other character.
fn base64(text: &str) -> Option<Vec<u8>> {
    let text = text.trim_end_matches('=');
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for c in text.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

/// Decodes `%XX` escapes of a relative URI.
fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |k: usize| b.get(k).and_then(|c| (*c as char).to_digit(16));
        match (b[i], hex(i + 1), hex(i + 2)) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, _, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// One sentence for a gltf crate error.
fn describe(e: &gltf::Error) -> String {
    match e {
        gltf::Error::Binary(_) => "malformed GLB container (bad header or chunk lengths)".into(),
        gltf::Error::Deserialize(e) => {
            let what = match e.classify() {
                serde_json::error::Category::Eof => "ends early",
                serde_json::error::Category::Syntax => "has a syntax error",
                _ => "does not match the glTF schema",
            };
            let detail = e.to_string();
            let detail = detail.split(" at line ").next().unwrap_or("");
            format!("glTF JSON {what} at line {} column {} ({})", e.line(), e.column(), quote_whole(detail))
        }
        gltf::Error::Validation(errors) => match errors.first() {
            Some((p, v)) => {
                use gltf::json::validation::Error as V;
                let problem = match v {
                    V::IndexOutOfBounds => "refers to an index that does not exist",
                    V::Invalid => "has an invalid value",
                    V::Missing => "is missing",
                    V::Oversize => "is too large to read",
                    V::Unsupported => "needs an extension kdsample does not read",
                };
                let more = match errors.len() {
                    1 => String::new(),
                    n => format!(" (and {} more problems)", n - 1),
                };
                format!("invalid glTF: {} {problem}{more}", quote_whole(&p.to_string()))
            }
            None => "invalid glTF".into(),
        },
        gltf::Error::Io(e) => format!("cannot read: {e}"),
    }
}
