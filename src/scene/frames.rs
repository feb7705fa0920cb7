//! Frame sequences: a vdb node's file names one with a run of `#`, `{frame}` or `{frame:0N}`.

use std::path::{Path, PathBuf};

/// `path` with its frame pattern (a run of `#`: zero-padded to its length; `{frame}`;
/// `{frame:0N}`: zero-padded to N) replaced by `frame`; `None` if it has none.
pub fn frame_path(path: &Path, frame: u32) -> Option<PathBuf> {
    let text = path.to_str()?;
    if let Some(start) = text.find('#') {
        let len = text[start..].chars().take_while(|c| *c == '#').count();
        let number = format!("{frame:0len$}");
        return Some(PathBuf::from(format!(
            "{}{number}{}",
            &text[..start],
            &text[start + len..]
        )));
    }
    let start = text.find("{frame")?;
    let end = start + text[start..].find('}')?;
    let number = match &text[start + "{frame".len()..end] {
        "" => frame.to_string(),
        spec => {
            let width: usize = spec.strip_prefix(":0")?.parse().ok()?;
            format!("{frame:0width$}")
        }
    };
    Some(PathBuf::from(format!(
        "{}{number}{}",
        &text[..start],
        &text[end + 1..]
    )))
}
