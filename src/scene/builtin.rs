//! Built-in procedural scenes.
use super::{Mesh, SceneError};

pub fn generate(name: &str, _size: Option<&str>) -> Result<Mesh, SceneError> {
    Err(SceneError::UnknownBuiltin { name: name.into() })
}
