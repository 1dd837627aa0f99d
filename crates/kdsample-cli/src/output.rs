//! Output files are written whole: to a temporary name beside the target, then renamed, so that an
//! interrupted run never leaves a half-written file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_folder(path)?;
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// Fails, naming the folder, when the folder `path` would be written into does not exist, so that a
/// command can say so before any work (and a write does not report its temporary file instead).
pub fn check_folder(path: &Path) -> Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
            anyhow::bail!("cannot write {}: folder {} does not exist", path.display(), dir.display())
        }
        _ => Ok(()),
    }
}

/// `dir/.name.tmp.ext`: a temporary name that keeps the extension (plotters picks formats by it).
pub fn tmp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = match name.rsplit_once('.') {
        Some((stem, ext)) => format!(".{stem}.tmp.{ext}"),
        None => format!(".{name}.tmp"),
    };
    path.with_file_name(tmp)
}
