//! Frame sequences: a vdb node's file names one with a run of `#`, `{frame}` or `{frame:0N}`.

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// The widest frame number a pattern may ask for (a u32 has 10 digits).
const MAX_DIGITS: usize = 10;

/// `path` with its frame pattern (a run of `#`: zero-padded to its length; `{frame}`;
/// `{frame:0N}`: zero-padded to N) replaced by `frame`; `None` if it has none. A pattern wider
/// than 10 digits is refused, naming the path.
pub fn frame_path(path: &Path, frame: u32) -> Result<Option<PathBuf>> {
    let Some(text) = path.to_str() else {
        return Ok(None);
    };
    // (where the pattern starts, where it ends, its width: 0 unpadded)
    let pattern = if let Some(start) = text.find('#') {
        let len = text[start..].chars().take_while(|c| *c == '#').count();
        Some((start, start + len, len))
    } else {
        text.find("{frame").and_then(|start| {
            let end = start + text[start..].find('}')?;
            let width = match &text[start + "{frame".len()..end] {
                "" => 0,
                spec => spec.strip_prefix(":0")?.parse().ok()?,
            };
            Some((start, end + 1, width))
        })
    };
    let Some((start, end, width)) = pattern else {
        return Ok(None);
    };
    if width > MAX_DIGITS {
        bail!(
            "{}: its frame pattern asks for {width} digits; at most {MAX_DIGITS}",
            path.display()
        );
    }
    Ok(Some(PathBuf::from(format!(
        "{}{frame:0width$}{}",
        &text[..start],
        &text[end..]
    ))))
}
