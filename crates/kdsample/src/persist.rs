//! A built accelerator saved to bytes or a file and loaded back, so that a big scene is built once.
//!
//! Layout: the 16-byte magic `KDSAMPLE-ACCEL\0` + format version byte, a u64 header length, a JSON
//! header (parameters, statistics, counts, and a caller's `extra` value), then little-endian arrays:
//! nodes (u32 data, u32 flags), leaf primitive indices (u32), triangles (9 f32 each), face ids (u32).
//! Loading checks every count, index and node link, so a cut or foreign file is refused, never trusted.

use std::io::Write;
use std::path::Path;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::accel::Accel;
use crate::geometry::Aabb;
use crate::kdtree::params::MAX_SUPPORTED_DEPTH;
use crate::kdtree::{BuildParams, KdNode, KdTree, TreeStats, TriangleAccel};
use crate::sample::SampleInfo;
use crate::scene::SceneError;
use crate::{Error, Result};

const MAGIC: &[u8; 15] = b"KDSAMPLE-ACCEL\0";
const VERSION: u8 = 1;

#[derive(Serialize, Deserialize)]
struct Header {
    params: BuildParams,
    stats: TreeStats,
    sample: Option<SampleInfo>,
    bounds: [f32; 6],
    max_depth_limit: u32,
    build_seconds: f64,
    nodes: usize,
    prim_indices: usize,
    triangles: usize,
    #[serde(default)]
    extra: serde_json::Value,
}

fn bad(msg: impl std::fmt::Display) -> Error {
    Error::Input(format!("not a saved kdsample tree: {msg}"))
}

/// Reads little-endian u32 words from `bytes` at `*at`, advancing it.
fn words(bytes: &[u8], at: &mut usize, n: usize, what: &str) -> Result<Vec<u32>> {
    let len = n.checked_mul(4).ok_or_else(|| bad(format!("{what}: count {n} too large")))?;
    let end = at.checked_add(len).filter(|&e| e <= bytes.len()).ok_or_else(|| bad(format!("{what}: cut short")))?;
    let out = bytes[*at..end].chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    *at = end;
    Ok(out)
}

/// The deepest leaf's depth of a depth-first node array, None when its links do not form a tree
/// (a node reached twice, or a node left out).
fn tree_depth(nodes: &[KdNode]) -> Option<u32> {
    let (mut seen, mut deepest) = (0usize, 0u32);
    let mut stack = vec![(0usize, 0u32)];
    while let Some((i, d)) = stack.pop() {
        let n = nodes.get(i)?;
        seen += 1;
        deepest = deepest.max(d);
        if seen > nodes.len() {
            return None;
        }
        if !n.is_leaf() {
            stack.push((n.above_child() as usize, d + 1));
            stack.push((i + 1, d + 1));
        }
    }
    (seen == nodes.len()).then_some(deepest)
}

impl Accel {
    /// The accelerator as bytes ([`Self::from_bytes`] reads them back), with `extra` (any JSON, e.g. a
    /// caller's own metadata) stored beside it.
    pub fn to_bytes_with(&self, extra: serde_json::Value) -> Vec<u8> {
        let tree = self.tree();
        let b = tree.bounds();
        let header = Header {
            params: *tree.params(),
            stats: self.stats().clone(),
            sample: self.sample_info().cloned(),
            bounds: [b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z],
            max_depth_limit: tree.max_depth_limit(),
            build_seconds: tree.build_seconds(),
            nodes: tree.nodes().len(),
            prim_indices: tree.prim_indices().len(),
            triangles: self.tris.len(),
            extra,
        };
        let json = serde_json::to_vec(&header).expect("the header serialises");
        let mut out =
            Vec::with_capacity(32 + json.len() + 8 * header.nodes + 4 * header.prim_indices + 40 * header.triangles);
        out.extend_from_slice(MAGIC);
        out.push(VERSION);
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for n in tree.nodes() {
            let (data, flags) = n.to_bits();
            out.extend_from_slice(&data.to_le_bytes());
            out.extend_from_slice(&flags.to_le_bytes());
        }
        tree.prim_indices().iter().for_each(|i| out.extend_from_slice(&i.to_le_bytes()));
        for t in &self.tris {
            t.iter().flat_map(|v| v.to_array()).for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
        }
        self.face_ids.iter().for_each(|i| out.extend_from_slice(&i.to_le_bytes()));
        out
    }

    /// [`Self::to_bytes_with`] without extra data.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.to_bytes_with(serde_json::Value::Null)
    }

    /// An accelerator from [`Self::to_bytes_with`]'s bytes, and the extra value stored with it. The
    /// same answers as the one saved; statistics and parameters come back as they were.
    pub fn from_bytes(bytes: &[u8]) -> Result<(Accel, serde_json::Value)> {
        if bytes.len() < 24 || &bytes[..15] != MAGIC {
            return Err(bad("no kdsample header"));
        }
        if bytes[15] != VERSION {
            return Err(bad(format!("format version {} (this kdsample reads {VERSION})", bytes[15])));
        }
        let hlen = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes")) as usize;
        let mut at = 24usize.checked_add(hlen).filter(|&e| e <= bytes.len()).ok_or_else(|| bad("header cut short"))?;
        let h: Header = serde_json::from_slice(&bytes[24..at]).map_err(|e| bad(format!("header: {e}")))?;
        let node_words = words(bytes, &mut at, h.nodes.checked_mul(2).ok_or_else(|| bad("node count"))?, "nodes")?;
        let nodes: Vec<KdNode> = node_words.chunks_exact(2).map(|w| KdNode::from_bits(w[0], w[1])).collect();
        let prims = words(bytes, &mut at, h.prim_indices, "primitive indices")?;
        let coords =
            words(bytes, &mut at, h.triangles.checked_mul(9).ok_or_else(|| bad("triangle count"))?, "triangles")?;
        let face_ids = words(bytes, &mut at, h.triangles, "face ids")?;
        if at != bytes.len() {
            return Err(bad(format!("{} bytes after the end", bytes.len() - at)));
        }
        if let Some(p) = prims.iter().find(|&&p| p as usize >= h.triangles) {
            return Err(bad(format!("primitive index {p} past the {} triangles", h.triangles)));
        }
        let tris: Vec<[Vec3; 3]> = coords
            .chunks_exact(9)
            .map(|c| {
                let f = |k: usize| f32::from_bits(c[k]);
                [Vec3::new(f(0), f(1), f(2)), Vec3::new(f(3), f(4), f(5)), Vec3::new(f(6), f(7), f(8))]
            })
            .collect();
        if tris.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad("a non-finite vertex"));
        }
        h.params.validate().map_err(|e| bad(format!("parameters: {e}")))?;
        let depth = tree_depth(&nodes).ok_or_else(|| bad("nodes do not form a tree"))?;
        if depth > MAX_SUPPORTED_DEPTH {
            return Err(bad(format!("depth {depth} is more than the traversal's {MAX_SUPPORTED_DEPTH}")));
        }
        let bounds = Aabb::new(Vec3::from_slice(&h.bounds[..3]), Vec3::from_slice(&h.bounds[3..]));
        let tree =
            KdTree::from_parts(nodes, prims, bounds, h.params, h.max_depth_limit, h.build_seconds).map_err(bad)?;
        let accel = TriangleAccel::new(tree, &tris);
        Ok((Accel::from_saved(accel, face_ids, tris, h.stats, h.sample), h.extra))
    }

    /// Saves the accelerator to `path` ([`Self::to_bytes_with`]), written to a temporary file beside
    /// it and renamed, so a reader never sees half a file.
    pub fn save(&self, path: &Path, extra: serde_json::Value) -> Result<()> {
        let io = |err| Error::Scene(SceneError::Io { path: path.to_path_buf(), err });
        let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
        let write = || -> std::io::Result<()> {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(&self.to_bytes_with(extra))?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }

    /// Loads an accelerator [`Self::save`] wrote, and its extra value.
    pub fn load(path: &Path) -> Result<(Accel, serde_json::Value)> {
        let bytes =
            std::fs::read(path).map_err(|err| Error::Scene(SceneError::Io { path: path.to_path_buf(), err }))?;
        Self::from_bytes(&bytes).map_err(|e| Error::Input(format!("{}: {e}", path.display())))
    }
}
