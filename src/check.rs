//! Errors that name the scene key whose value is wrong and say what was expected.

use anyhow::{Result, bail};

/// Checks a value, naming its scene key.
pub fn check(ok: bool, key: &str, expected: &str, got: impl std::fmt::Debug) -> Result<()> {
    if !ok {
        bail!("scene key '{key}' must be {expected} (got {got:?})");
    }
    Ok(())
}
