//! `[render]`: the render's settings as a scene writes them, and their checks.

use super::MajorantSpec;
use crate::check::check;
use anyhow::Result;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

defaults! {
    SPP: u32 = 16;
    PASS_SPP: u32 = 1;
    MAX_DEPTH: u32 = 64;
}

/// `[render]`: how many samples, how they are drawn and tracked, and where the image goes.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// Samples per pixel in all (at most 16777216).
    #[serde(default = "default::SPP")]
    pub spp: u32,
    /// Samples per pixel per pass: the majorant learns between passes, and every pass is a
    /// unit of farm work and of `--write-every` (shrunk to `spp` where larger).
    #[serde(default = "default::PASS_SPP")]
    pub pass_spp: u32,
    /// Scattering events per path, at most 100000.
    #[serde(default = "default::MAX_DEPTH")]
    pub max_depth: u32,
    /// The seed of every random decision: the same seed gives the same image for any number
    /// of threads and any split into farm parts.
    #[serde(default)]
    pub seed: u64,
    /// How a sample draws its random numbers.
    #[serde(default)]
    pub sampler: crate::rng::Sampler,
    /// The image's path, relative to the scene file. Default: the scene file's name with
    /// `.exr`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<PathBuf>,
    /// The majorant (`[render.majorant]`): one value or a grid of cells, and where a grid's
    /// values come from.
    #[serde(default)]
    pub majorant: MajorantSpec,
    /// How tracking treats density above the majorant.
    #[serde(default)]
    pub estimator: crate::tracking::Estimator,
    /// The transmittance estimator of shadow rays and of a path's last flight.
    #[serde(default)]
    pub transmittance: crate::tracking::Transmittance,
    /// How tracking reads the density between voxels.
    #[serde(default)]
    pub interpolation: crate::medium::Interpolation,
    /// How float grids hold their values in memory.
    #[serde(default)]
    pub precision: crate::vdb::Precision,
}

impl Default for RenderSpec {
    fn default() -> Self {
        RenderSpec {
            spp: SPP,
            pass_spp: PASS_SPP,
            max_depth: MAX_DEPTH,
            seed: 0,
            sampler: Default::default(),
            output: None,
            majorant: MajorantSpec::default(),
            estimator: Default::default(),
            transmittance: Default::default(),
            interpolation: Default::default(),
            precision: Default::default(),
        }
    }
}

/// Samples per pixel are refused past this.
pub const MAX_SPP: u32 = 1 << 24;

impl RenderSpec {
    pub fn validate(&self) -> Result<()> {
        check(
            (1..=MAX_SPP).contains(&self.spp),
            "render.spp",
            "between 1 and 16777216",
            self.spp,
        )?;
        check(
            self.pass_spp >= 1,
            "render.pass_spp",
            "at least 1",
            self.pass_spp,
        )?;
        check(
            (1..=100_000).contains(&self.max_depth),
            "render.max_depth",
            "between 1 and 100000",
            self.max_depth,
        )?;
        self.majorant.validate()
    }

    /// Samples per pixel per pass: `pass_spp`, shrunk to `spp` where it is larger.
    pub fn pass_spp(&self) -> u32 {
        self.pass_spp.min(self.spp)
    }

    /// The number of passes; the last one may be smaller.
    pub fn passes(&self) -> u32 {
        self.spp.div_ceil(self.pass_spp())
    }
}
