//! Atomic file output: everything nulltrack writes goes to a temporary file beside the
//! target and is renamed over it only when complete, so a failed or interrupted write never
//! leaves a half-written file under the target's name, nor a temporary file beside it. Only
//! a regular file is ever replaced: a directory, a device (`/dev/null`) or a pipe is refused
//! by name before anything is written. A process ended by Ctrl-C mid-write removes its
//! temporary files first ([`remove_unfinished`]).

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Temporary files being written now.
static UNFINISHED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes the temporary files of writes in progress: for a process about to exit mid-write.
pub fn remove_unfinished() {
    if let Ok(paths) = UNFINISHED.lock() {
        for p in paths.iter() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// A temporary path in the same directory as `path` (so the rename stays on one filesystem).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Fails unless `path` can be replaced by a file of ours: it does not exist or is a regular
/// file, and its directory exists.
pub fn check_target(path: &Path) -> Result<()> {
    if let Ok(m) = std::fs::metadata(path)
        && !m.is_file()
    {
        bail!(
            "cannot write {}: it exists and is not a regular file (a directory, device or pipe); give a file name",
            path.display()
        );
    }
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        bail!(
            "cannot write {}: directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}

/// Renames `tmp` over `path` if `written` succeeded; removes `tmp` otherwise.
pub fn finish_temp(written: Result<()>, tmp: &Path, path: &Path) -> Result<()> {
    let done = written
        .with_context(|| format!("cannot write {}", path.display()))
        .and_then(|()| {
            std::fs::rename(tmp, path).with_context(|| format!("cannot write {}", path.display()))
        });
    if done.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    done
}

/// Writes a file atomically with the given writer function.
pub fn write_atomic(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    check_target(path)?;
    let tmp = temp_path(path);
    if let Ok(mut paths) = UNFINISHED.lock() {
        paths.push(tmp.clone());
    }
    let done = finish_temp(write(&tmp), &tmp, path);
    if let Ok(mut paths) = UNFINISHED.lock() {
        paths.retain(|p| p != &tmp);
    }
    done
}
