//! Lights: a sun (a directional light with an optional angular radius, sampled by next-event
//! estimation) and a constant environment (seen by paths that escape the medium).

use crate::check::check;
use crate::phase::basis;
use anyhow::Result;
use glam::Vec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SunSpec {
    /// The direction the light travels (from the sun towards the scene).
    pub direction: [f32; 3],
    pub irradiance: [f32; 3],
    /// Angular radius of the sun's disc in degrees (0: a directional light).
    #[serde(default)]
    pub angular_radius: f32,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    pub radiance: [f32; 3],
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
        let d = Vec3::from(spec.direction);
        check(
            d.is_finite() && d.length() > 1e-6,
            "sun.direction",
            "a non-zero vector",
            spec.direction,
        )?;
        let e = Vec3::from(spec.irradiance);
        check(
            e.is_finite() && e.min_element() >= 0.0,
            "sun.irradiance",
            "finite and non-negative",
            spec.irradiance,
        )?;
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

/// Constant radiance from every direction.
#[derive(Clone, Debug)]
pub struct Environment {
    pub radiance: Vec3,
}

impl Environment {
    pub fn new(spec: &EnvironmentSpec) -> Result<Environment> {
        let l = Vec3::from(spec.radiance);
        check(
            l.is_finite() && l.min_element() >= 0.0,
            "environment.radiance",
            "finite and non-negative",
            spec.radiance,
        )?;
        Ok(Environment { radiance: l })
    }
}
