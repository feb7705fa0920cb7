//! Errors that name the scene key whose value is wrong and say what was expected.

use anyhow::{Result, bail};

/// Positions farther from the origin than this are refused: an f32 step there exceeds 1.
pub const MAX_COORDINATE: f32 = 1e7;

/// Checks a value, naming its scene key.
pub fn check(ok: bool, key: &str, expected: &str, got: impl std::fmt::Debug) -> Result<()> {
    if !ok {
        bail!("scene key '{key}' must be {expected} (got {got:?})");
    }
    Ok(())
}

/// Checks a vector: finite and non-negative on every channel (colours, irradiance).
pub fn non_negative(key: &str, v: [f32; 3]) -> Result<()> {
    check(
        v.iter().all(|c| c.is_finite() && *c >= 0.0),
        key,
        "finite and non-negative on every channel",
        v,
    )
}

/// Checks a direction: finite and not zero.
pub fn direction(key: &str, v: [f32; 3]) -> Result<()> {
    let ok = v.iter().all(|c| c.is_finite()) && v.iter().map(|c| c * c).sum::<f32>() > 1e-12;
    check(ok, key, "a non-zero vector", v)
}
