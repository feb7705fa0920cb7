//! The medium: `sigma_t(x) = density_scale * density(x)` over the density graph's support,
//! grey extinction with an RGB albedo (`sigma_s = albedo * sigma_t`, `sigma_a = sigma_t -
//! sigma_s`), a Henyey-Greenstein phase function, and optionally emission (`sigma_a * Le`,
//! see [`crate::emission`]).

use crate::bbox::{Aabb, Interval};
use crate::check::check;
use crate::emission::Emission;
use crate::field::bake::voxel_center;
use crate::field::{Field, FieldEval};
use crate::phase::HenyeyGreenstein;
use anyhow::Result;
use glam::{IVec3, Vec3};
use serde::{Deserialize, Serialize};

pub(crate) fn default_albedo() -> [f32; 3] {
    [0.9; 3]
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MediumSpec {
    pub density_scale: f32,
    #[serde(default = "default_albedo")]
    pub albedo: [f32; 3],
    #[serde(default)]
    pub g: f32,
}

impl MediumSpec {
    pub fn validate(&self) -> Result<()> {
        let s = self.density_scale;
        check(
            s.is_finite() && s >= 0.0,
            "medium.density_scale",
            "finite and non-negative",
            s,
        )?;
        check(
            self.albedo.iter().all(|a| (0.0..=1.0).contains(a)),
            "medium.albedo",
            "within [0, 1] on every channel",
            self.albedo,
        )?;
        check(
            self.g.abs() < 1.0,
            "medium.g",
            "strictly between -1 and 1",
            self.g,
        )
    }
}

pub struct Medium {
    pub field: Field,
    pub density_scale: f32,
    pub albedo: Vec3,
    pub phase: HenyeyGreenstein,
    /// Where sigma_t can be non-zero: the graph's support.
    pub bounds: Aabb,
    pub emission: Option<Emission>,
}

impl Medium {
    /// `field` was compiled with the emission's outputs (`EmissionSpec::outputs`), if any.
    pub fn new(spec: &MediumSpec, field: Field, emission: Option<Emission>) -> Result<Medium> {
        spec.validate()?;
        let s = spec.density_scale;
        let bounds = if s == 0.0 {
            Aabb::EMPTY
        } else {
            field.support()
        };
        let far = bounds.min.abs().max(bounds.max.abs()).max_element();
        if !bounds.is_empty() && far > crate::camera::MAX_COORDINATE {
            anyhow::bail!(
                "the medium reaches {far:e} scene units from the origin (its box is {:?} .. {:?}): \
                 beyond 1e7, float positions are too coarse to render; check the density \
                 nodes' sizes and placements and the grids' transforms",
                bounds.min,
                bounds.max
            );
        }
        Ok(Medium {
            density_scale: s,
            albedo: Vec3::from(spec.albedo),
            phase: HenyeyGreenstein { g: spec.g },
            bounds,
            field,
            emission,
        })
    }

    /// A conservative range of sigma_t over a box, never below 0 (negative densities read
    /// as 0).
    pub fn sigma_t_range(&self, b: &Aabb) -> Result<Interval> {
        let r = self.field.range(b)?;
        Ok(Interval::new(r.lo.max(0.0), r.hi.max(0.0)).map_monotonic(|v| v * self.density_scale))
    }

    pub fn sampler(&self) -> MediumSampler<'_> {
        MediumSampler {
            eval: self.field.evaluator(),
            scale: self.density_scale,
            absorption: Vec3::ONE - self.albedo,
            emission: self.emission.as_ref(),
            bad_values: 0,
        }
    }
}

/// One thread's density lookups.
pub struct MediumSampler<'a> {
    eval: FieldEval<'a>,
    scale: f32,
    /// sigma_a / sigma_t per channel.
    absorption: Vec3,
    emission: Option<&'a Emission>,
    /// Lookups whose density was negative, NaN or infinite (treated as zero).
    pub bad_values: u64,
}

impl MediumSampler<'_> {
    #[inline]
    pub fn sigma_t(&mut self, p: Vec3) -> f32 {
        let v = self.eval.eval(p);
        if v >= 0.0 && v.is_finite() {
            self.scale * v
        } else {
            self.bad_values += 1;
            0.0
        }
    }

    /// Whether the medium emits.
    #[inline]
    pub fn emits(&self) -> bool {
        self.emission.is_some()
    }

    /// The emission `sigma_a * Le` at `p` where tracking sees extinction `sigma_t` (clamped
    /// or not).
    #[inline]
    pub fn emitted(&mut self, p: Vec3, sigma_t: f32) -> Vec3 {
        let Some(e) = self.emission else {
            return Vec3::ZERO;
        };
        if sigma_t == 0.0 {
            return Vec3::ZERO;
        }
        let (le, bad) = e.radiance(&mut self.eval, p);
        self.bad_values += bad;
        self.absorption * sigma_t * le
    }

    /// sigma_t at the lattice points `i * h` for i in `lo..=hi`, z fastest: the voxel centres
    /// of a bake at voxel size `h` (`field::bake`).
    pub fn lattice(&mut self, lo: IVec3, hi: IVec3, h: f32) -> Vec<f32> {
        let mut values = Vec::new();
        for x in lo.x..=hi.x {
            for y in lo.y..=hi.y {
                for z in lo.z..=hi.z {
                    values.push(self.sigma_t(voxel_center(IVec3::new(x, y, z), h)));
                }
            }
        }
        values
    }
}
