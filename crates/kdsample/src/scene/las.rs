//! LAS 1.0-1.4 and LAZ point clouds via the `las` crate (feature `laz`). The crate applies each file's
//! scale and offset in f64; the points are then recentred on the header's bounding box before becoming
//! f32 (survey coordinates such as UTM metres lose centimetres in f32 otherwise), with a warning saying
//! by how much.
use std::io::{BufRead, Cursor, Read};
use std::path::Path;

use glam::DVec3;

use super::{Location, Mesh, SceneError, quote, warn};

/// Points per bulk read.
const CHUNK: u64 = 1 << 20;

/// Reads a LAS or LAZ file: positions only.
pub fn load(path: &Path, mut reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    let mut bytes = Vec::new();
    reader.read_to_end(&mut bytes).map_err(|err| SceneError::Io { path: path.into(), err })?;
    let err = |e: las::Error| SceneError::Parse {
        path: path.into(),
        loc: Location::None,
        msg: format!("malformed LAS/LAZ file ({})", quote(&e.to_string())),
    };
    let mut las = las::Reader::new(Cursor::new(bytes)).map_err(err)?;
    let header = las.header();
    let b = header.bounds();
    let centre = (DVec3::new(b.min.x, b.min.y, b.min.z) + DVec3::new(b.max.x, b.max.y, b.max.z)) / 2.0;
    let centre = if centre.is_finite() { centre } else { DVec3::ZERO };
    let total = header.number_of_points();
    if total > u32::MAX as u64 {
        let msg = format!("too many points ({total})");
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
    }
    let mut mesh = Mesh::default();
    mesh.positions.reserve(total.min(CHUNK) as usize);
    while (mesh.positions.len() as u64) < total {
        let data = las.read_points(CHUNK.min(total - mesh.positions.len() as u64)).map_err(err)?;
        if data.is_empty() {
            let msg = format!("file ends early: {} of {total} points read", mesh.positions.len());
            return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg });
        }
        for ((x, y), z) in data.x().zip(data.y()).zip(data.z()) {
            let p = (DVec3::new(x, y, z) - centre).as_vec3();
            if !p.is_finite() {
                let loc = Location::Element("point".into(), mesh.positions.len());
                return Err(SceneError::NonFinite { path: path.into(), loc });
            }
            mesh.positions.push(p);
        }
    }
    if mesh.positions.is_empty() {
        return Err(SceneError::Parse { path: path.into(), loc: Location::None, msg: "no points".into() });
    }
    if centre != DVec3::ZERO {
        let c = centre.to_array();
        warn(
            path,
            &format!("LAS coordinates recentred to keep f32 precision: ({}, {}, {}) subtracted", c[0], c[1], c[2]),
        );
    }
    Ok(mesh)
}
