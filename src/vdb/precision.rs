//! How the float grids a render reads hold their values in memory (`render.precision`), and
//! what `auto` resolves to for a render of so many samples.

use super::ffi::bridge;

/// How the float grids a render reads hold their values in memory (`render.precision`):
/// 32-bit floats; 16-bit halves (half the memory; each value rounded to within 2^-11 of
/// itself); or 8 bits a value (a quarter; NanoVDB's Fp8: per leaf of 8^3 voxels an offset and
/// a scale spanning its values, each value rounded to within 1/510 of the leaf's range).
/// Double and vec3 grids, and grids of files older than 2013, are held at full precision.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    Default,
    serde::Deserialize,
    serde::Serialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// The smallest that holds the grid's values and whose rounding stays a tenth of the
    /// render's noise or less ([`Precision::resolve`]): fp8 where every value is finite,
    /// else half where the values fit it (none beyond 65504, the largest not below 2^-14),
    /// else full.
    #[default]
    Auto,
    /// 32-bit floats, as the file's.
    Full,
    /// Half; a grid with a value beyond half's range is refused.
    Half,
    /// 8 bits a value; a grid with a NaN or infinite value is refused.
    Fp8,
    /// What `auto` becomes where fp8 would show: half where the values fit it, else full.
    #[serde(skip)]
    AutoHalf,
}

impl Precision {
    /// Half's rounding moves a value by at most 2^-11 of it. A pixel of `spp` samples whose
    /// samples spread as much as their mean (a transmittance estimate's spread) has a
    /// relative standard error of 1/sqrt(spp); half stays a tenth of it or less up to
    /// (2^11 / 10)^2 samples.
    pub const AUTO_HALF_SPP: u32 = 41_943;
    /// Fp8's rounding moves a value by at most 1/510 of its leaf's range, which bounds the
    /// density's local majorant: a tenth of 1/sqrt(spp) or less up to (510 / 10)^2 samples.
    pub const AUTO_FP8_SPP: u32 = 2_601;

    pub fn as_str(self) -> &'static str {
        match self {
            Precision::Auto => "auto",
            Precision::Full => "full",
            Precision::Half => "half",
            Precision::Fp8 => "fp8",
            Precision::AutoHalf => "auto (half or full)",
        }
    }

    /// What a grid asks for in a render of `spp` samples per pixel, `density_only` where
    /// the grid feeds the density alone (no emission, albedo or motion: a value read
    /// through a steep map, a temperature into blackbody emission, multiplies its rounding):
    /// `auto` allows fp8 for those up to [`Precision::AUTO_FP8_SPP`], half up to
    /// [`Precision::AUTO_HALF_SPP`], and is full beyond.
    pub fn resolve(self, spp: u32, density_only: bool) -> Precision {
        match self {
            Precision::Auto | Precision::AutoHalf if spp > Self::AUTO_HALF_SPP => Precision::Full,
            Precision::Auto if !density_only || spp > Self::AUTO_FP8_SPP => Precision::AutoHalf,
            p => p,
        }
    }

    /// How a render of `spp` samples at this precision holds its grids (those feeding the
    /// density alone, then the others): what partials of one render, and a cached
    /// reference, must agree on.
    pub fn key(self, spp: u32) -> String {
        let held = |d| self.resolve(spp, d).as_str();
        format!("precision {} / {}", held(true), held(false))
    }

    pub(super) fn bridge(self) -> bridge::Precision {
        match self {
            Precision::Auto => bridge::Precision::Fp8IfFits,
            Precision::AutoHalf => bridge::Precision::HalfIfFits,
            Precision::Full => bridge::Precision::Full,
            Precision::Half => bridge::Precision::Half,
            Precision::Fp8 => bridge::Precision::Fp8,
        }
    }
}
