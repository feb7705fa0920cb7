//! Atomic file output: everything nulltrack writes goes to a temporary file beside the
//! target and is renamed over it only when complete, so a failed or interrupted write never
//! leaves a half-written file under the target's name.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// A temporary path in the same directory as `path` (so the rename stays on one filesystem).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Renames `tmp` over `path` if `written` succeeded; removes `tmp` otherwise.
pub fn finish_temp(written: Result<()>, tmp: &Path, path: &Path) -> Result<()> {
    if let Err(e) = written {
        let _ = std::fs::remove_file(tmp);
        return Err(e);
    }
    std::fs::rename(tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes a file atomically with the given writer function.
pub fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        anyhow::bail!(
            "cannot write {}: directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    let tmp = temp_path(path);
    let written = write(&tmp);
    finish_temp(written, &tmp, path)
}
