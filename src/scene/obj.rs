//! Wavefront OBJ via tobj.
use std::io::BufRead;
use std::path::Path;

use super::{Mesh, SceneError};

pub fn load(_path: &Path, _reader: Box<dyn BufRead>) -> Result<Mesh, SceneError> {
    todo!()
}
