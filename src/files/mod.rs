//! Files on disk: images (EXR with variance and integer channels, PNG previews), atomic
//! writes (a temporary file, then a rename), temporary directories, and a stable hash of
//! what a file's name or header keys on.

pub mod atomic;
pub mod image;

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Fails unless `path` is a regular file to read (`what` it should hold names it): a pipe or
/// a device would block the read, a directory cannot be one.
pub fn check_input(path: &Path, what: &str) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(_) => anyhow::bail!(
            "cannot read {}: not a regular file (a directory, pipe or device), expected {what}",
            path.display()
        ),
        Err(e) => anyhow::bail!("cannot read {} ({what}): {e}", path.display()),
    }
}

/// The same path, whether or not it exists yet: its directory made absolute and free of
/// links, then its name (what two names of one file share).
pub fn same_file_key(path: &Path) -> PathBuf {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let full = dir.join(path.file_name().unwrap_or_default());
    std::fs::canonicalize(&full).unwrap_or(full)
}

/// Fails if an output is one of the inputs (`(path, what it is)`): writing it would replace
/// what the command reads, before or after reading it.
pub fn refuse_overwriting_inputs<'a>(
    outputs: impl IntoIterator<Item = &'a Path>,
    inputs: &[(PathBuf, String)],
) -> Result<()> {
    for out in outputs {
        let key = same_file_key(out);
        if let Some((_, what)) = inputs.iter().find(|(i, _)| same_file_key(i) == key) {
            anyhow::bail!(
                "the output {} is the command's input ({what}): writing it would replace it; \
                 give another output name",
                out.display()
            );
        }
    }
    Ok(())
}

/// FNV-1a, 64 bits: a hash that is the same on every machine, build and Rust release (what
/// partial renders and cached references are keyed on).
pub fn stable_hash(text: &str) -> u64 {
    text.bytes().fold(0xcbf29ce484222325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// A directory under the system's temporary directory, removed with what it holds when
/// dropped (on errors too): where bakes made on the way go.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(what: &str) -> Result<TempDir> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::SeqCst);
        let path =
            std::env::temp_dir().join(format!("nulltrack-{what}-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&path)
            .with_context(|| format!("cannot create the directory {}", path.display()))?;
        Ok(TempDir(path))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
