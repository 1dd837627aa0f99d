//! The core's one error type: a scene that cannot be read, or parameters / input arrays that are wrong.

use crate::scene::SceneError;

/// Everything the core can refuse. Messages name the file (and line) or the argument, and the problem.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene file or built-in scene spec that cannot be read.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Build or sampling parameters out of range (e.g. a sample percent of 0).
    #[error("{0}")]
    Params(String),
    /// Caller-supplied geometry or rays that cannot be used (e.g. a face index past the vertices).
    #[error("{0}")]
    Input(String),
}

/// `Result` with the core's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
