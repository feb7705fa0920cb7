//! Lights: a sun (a directional light with an optional angular radius, sampled by next-event
//! estimation) and an environment, constant or an HDR map (`envmap`), seen by paths that
//! escape the medium; a map is also sampled by next-event estimation, and so is the medium's
//! own emission (`volume`).

pub mod envmap;
pub mod volume;

use crate::check::{check, direction, non_negative};
use crate::light::envmap::EnvMap;
use crate::medium::phase::basis;
use anyhow::{Context, Result};
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `[sun]`: a directional light, with an optional angular radius, sampled by next-event
/// estimation.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SunSpec {
    /// The direction the light travels (from the sun towards the scene); need not be unit.
    pub direction: [f32; 3],
    /// Irradiance on a surface facing the sun, linear Rec.709 RGB (W/m² in Blender's terms).
    pub irradiance: [f32; 3],
    /// Angular radius of the sun's disc, in degrees (0: a directional light; Blender's `angle`
    /// is the diameter).
    #[serde(default)]
    pub angular_radius: f32,
}

defaults! {
    RADIANCE: [f32; 3] = [1.0; 3];
    Z_UP: [f32; 3] = [0.0, 0.0, 1.0];
}

/// `[environment]`: light from every direction, seen by paths that escape the medium:
/// constant, or a lat-long HDR map times `radiance` (importance-sampled; see `envmap` for the
/// orientation).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Radiance, linear Rec.709 RGB: the environment's, or the map's multiplier.
    #[serde(default = "default::RADIANCE")]
    pub radiance: [f32; 3],
    /// A lat-long EXR map (Blender's orientation), relative to the scene file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<PathBuf>,
    /// The map's rotation about `up`, in degrees.
    #[serde(default)]
    pub rotate: f32,
    /// The map's zenith.
    #[serde(default = "default::Z_UP")]
    pub up: [f32; 3],
}

impl EnvironmentSpec {
    /// A constant environment.
    pub fn constant(radiance: [f32; 3]) -> EnvironmentSpec {
        EnvironmentSpec {
            radiance,
            map: None,
            rotate: 0.0,
            up: Z_UP,
        }
    }

    pub fn validate(&self) -> Result<()> {
        non_negative("environment.radiance", self.radiance)?;
        check(
            self.rotate.is_finite(),
            "environment.rotate",
            "a finite angle in degrees",
            self.rotate,
        )?;
        direction("environment.up", self.up)
    }
}

#[derive(Clone, Debug)]
pub struct Sun {
    /// Unit direction towards the sun (opposite to the travel direction in the scene).
    pub to_sun: Vec3,
    pub irradiance: Vec3,
    cos_max: f32,
}

impl Sun {
    pub fn new(spec: &SunSpec) -> Result<Sun> {
        direction("sun.direction", spec.direction)?;
        non_negative("sun.irradiance", spec.irradiance)?;
        let (d, e) = (Vec3::from(spec.direction), Vec3::from(spec.irradiance));
        check(
            (0.0..90.0).contains(&spec.angular_radius),
            "sun.angular_radius",
            "between 0 and 90 degrees",
            spec.angular_radius,
        )?;
        Ok(Sun {
            to_sun: -d.normalize(),
            irradiance: e,
            cos_max: spec.angular_radius.to_radians().cos(),
        })
    }

    /// A direction towards the sun's disc, uniform over its solid angle. The estimate
    /// `irradiance * phase * transmittance` needs no further weight: the disc's radiance is
    /// irradiance / solid angle, and the pdf is 1 / solid angle.
    pub fn sample_direction(&self, u1: f32, u2: f32) -> Vec3 {
        if self.cos_max >= 1.0 {
            return self.to_sun;
        }
        let cos = 1.0 - u1 * (1.0 - self.cos_max);
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let phi = 2.0 * std::f32::consts::PI * u2;
        let (t, b) = basis(self.to_sun);
        (sin * phi.cos() * t + sin * phi.sin() * b + cos * self.to_sun).normalize()
    }
}

/// Radiance from every direction: constant, or an HDR map.
#[derive(Clone, Debug)]
pub struct Environment {
    pub radiance: Vec3,
    pub map: Option<EnvMap>,
}

impl Environment {
    /// From its spec; `base` is the directory the map's path starts from.
    pub fn new(spec: &EnvironmentSpec, base: &Path) -> Result<Environment> {
        spec.validate()?;
        let radiance = Vec3::from(spec.radiance);
        let map = match &spec.map {
            Some(m) => Some(
                EnvMap::load(&base.join(m), Vec3::from(spec.up), spec.rotate, radiance)
                    .context("scene key 'environment.map'")?,
            ),
            None => None,
        };
        Ok(Environment { radiance, map })
    }

    /// The radiance arriving from direction `w` (pointing away from the scene).
    #[inline]
    pub fn radiance(&self, w: Vec3) -> Vec3 {
        self.map.as_ref().map_or(self.radiance, |m| m.radiance(w))
    }

    /// The map to sample by next-event estimation (none for a constant environment, which
    /// phase sampling already samples in proportion to its contribution).
    pub fn sampled(&self) -> Option<&EnvMap> {
        self.map.as_ref().filter(|m| !m.is_black())
    }
}
