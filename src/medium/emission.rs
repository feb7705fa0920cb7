//! Emission: the radiance `Le` the medium emits at each point, fed by outputs of the density
//! graph (a temperature grid, a flame grid) or constants, in Principled Volume's terms.
//!
//! `Le(x) = blackbody_intensity(x) * blackbody_tint * B(temperature(x)) + strength(x) * color`,
//! where `B` is [`crate::medium::blackbody::radiance`] (Stefan-Boltzmann's radiance in 1e-6 W/m^2/sr
//! times Planck's colour at luminance 1: Cycles' normalisation at intensity 1). Inputs that
//! read negative or NaN count as 0 (no emission there) and are counted in the render's report
//! of bad values.
//!
//! The medium emits `sigma_a(x) * Le(x)` per unit length, with `sigma_a = (1 - albedo) *
//! sigma_t`: the radiative transfer equation's form (pbrt-v4's), so a point emits only where
//! it absorbs, and under a majorant that clamps `sigma_t` the clamped medium emits with its
//! clamped `sigma_a`. Tracking collects it at every tentative collision,
//! `throughput * sigma_a * Le / majorant` (see `tracking::free_flight`). With `convention =
//! "coefficient"` it emits `Le(x)` per unit length wherever its density is positive, whatever
//! the density and the albedo: Principled Volume's emission, a coefficient (Cycles emits it
//! over the whole volume object, density or not; here only where tracking has something to
//! track), which a clamping majorant leaves alone.
//!
//! `look`: with `"interpolated"` the inputs read their grids trilinearly and the emission is
//! the blackbody of the interpolated temperature, its channels outside Rec.709's gamut
//! clamped to 0 (Blender 3.x's Cycles interpolates the same way). `"blender"` renders what
//! Cycles 5 renders: each grid lookup of an input reads one voxel of the 8 around the point,
//! picked with its trilinear weight ([`crate::field::FieldEval::one_tap`]), as Cycles 5 reads
//! volume grids, and the blackbody keeps its negative channels
//! ([`blackbody::radiance_signed`]), as Principled Volume does. The emission is then, on
//! average, the interpolation of the voxels' blackbody radiances: `T^4` is convex, so where
//! the temperature varies from voxel to voxel the Blender look is brighter (on a checkerboard
//! of 1000 K and 3000 K voxels 1.7x in red, 2.6x in green; on the shipped explosion 11%, 16%
//! and 14% per channel). Albedo lookups stay trilinear in both; density lookups read one
//! voxel only under `render.interpolation = "stochastic"` where the majorant bounds every
//! voxel (`medium::Interpolation`), with picks of their own.
//!
//! Mapping to the two conventions users know:
//! - Cycles' Principled Volume: `Temperature` times the `Temperature Attribute` grid is our
//!   temperature node's `value_scale` over that grid; `Blackbody Intensity`, `Blackbody Tint`,
//!   `Emission Strength` and `Emission Color` are the keys of the same names. Cycles' emission
//!   is a coefficient that does not depend on the density: `convention = "coefficient"`.
//!   Under the default a Cycles emission `E` is `Le = E / sigma_a`, so thin smoke glows less
//!   than in Cycles unless its albedo is low (fire's soot absorbs: the fire scenes use albedo
//!   0.5–0.6).
//! - pbrt-v4's media: `temperature` grid with `temperaturescale` and `temperatureoffset`
//!   (`T = (v - offset) * scale`) is the node's `value_scale = scale`, `value_offset =
//!   -offset * scale`; `Lescale` is `blackbody_intensity`, but pbrt normalises each
//!   temperature's spectrum to a peak of 1 (hotter is whiter, not brighter) where we follow
//!   Stefan-Boltzmann (radiance grows as T^4); its `temperaturecutoff` has no key (below
//!   1000 K the radiance is under 0.02 of 3000 K's, and a `max`/`sub` node in the graph can
//!   cut a temperature).

use crate::bbox::Aabb;
use crate::check::{check, non_negative};
pub use crate::field::input::Input;
use crate::field::input::Source;
use crate::field::{Field, FieldEval};
use crate::medium::blackbody;
use anyhow::{Result, bail};
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

defaults! {
    BLACKBODY_INTENSITY: Input = Input::Value(1.0);
    STRENGTH: Input = Input::Value(0.0);
    WHITE: [f32; 3] = [1.0; 3];
}

/// `[emission]`: the radiance the medium emits, `Le(x) = blackbody_intensity(x) *
/// blackbody_tint * B(temperature(x)) + strength(x) * color`, in Principled Volume's terms.
/// Each input is a number or the name of a density node; one that reads negative or NaN
/// counts as 0 there (and in the render's report of bad values).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EmissionSpec {
    /// The temperature in kelvin, for blackbody emission (scale a grid with its node's
    /// `value_scale`). Default: none, no blackbody emission.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<Input>,
    /// The blackbody's multiplier (Principled Volume's Blackbody Intensity).
    #[serde(default = "default::BLACKBODY_INTENSITY")]
    pub blackbody_intensity: Input,
    /// The blackbody's colour filter, linear RGB.
    #[serde(default = "default::WHITE")]
    pub blackbody_tint: [f32; 3],
    /// Emission strength (Principled Volume's Emission Strength), times `color`.
    #[serde(default = "default::STRENGTH")]
    pub strength: Input,
    /// Emission colour, linear RGB.
    #[serde(default = "default::WHITE")]
    pub color: [f32; 3],
    /// How the inputs read their grids.
    #[serde(default)]
    pub look: Look,
    /// How paths find the emission.
    #[serde(default)]
    pub sampling: Sampling,
    /// What `Le` is: emitted where the medium absorbs, or a coefficient.
    #[serde(default)]
    pub convention: Convention,
}

/// What `Le` is (see the module's notes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// The medium emits `sigma_a * Le` (the transfer equation's form, pbrt-v4's).
    #[default]
    Absorption,
    /// The medium emits `Le` per unit length where its density is positive (Principled
    /// Volume's emission coefficient).
    Coefficient,
}

/// How paths find the emission (see `render::integrator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// Collected by tracking alone, at the tentative collisions of every flight: the default
    /// (on the shipped fire sampling as a light costs 1.8x for a 9% lower error: the points
    /// it picks in the flame are mostly hidden by the flame's own density; `scripts/peers.sh
    /// --fire`).
    #[default]
    Tracking,
    /// Also sampled as a light at every scattering event (next-event estimation from a grid
    /// of per-cell bounds, `light::volume`), combined with what tracking collects by multiple
    /// importance sampling: for smoke lit by a fire it surrounds (1.5x the efficiency of
    /// tracking on a core in a scattering shell).
    Light,
}

/// How the emission's inputs read grids (see the module's notes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Look {
    /// Trilinear lookups: the blackbody of the interpolated temperature.
    #[default]
    Interpolated,
    /// One-tap lookups, as Cycles 5: the interpolation of the voxels' blackbody.
    Blender,
}

impl EmissionSpec {
    /// No emission yet: blackbody at intensity 1 (once a temperature is given), or a flame's
    /// orange at strength 1 (once a strength is given).
    pub fn flame() -> EmissionSpec {
        EmissionSpec {
            temperature: None,
            blackbody_intensity: BLACKBODY_INTENSITY,
            blackbody_tint: WHITE,
            strength: STRENGTH,
            color: [4.0, 1.6, 0.4],
            look: Look::Interpolated,
            sampling: Sampling::Tracking,
            convention: Convention::Absorption,
        }
    }
}

/// The hottest constant temperature accepted (a typo guard: the sun's surface is 5800 K).
const MAX_KELVIN: f32 = 1e5;

/// The stream of the Blender look's one-voxel picks (apart from the density's).
const EMISSION_PICKS: u64 = 0x656d_6974;

impl EmissionSpec {
    /// The inputs in a fixed order, with their scene keys.
    fn inputs(&self) -> [(&'static str, Option<&Input>); 3] {
        [
            ("emission.temperature", self.temperature.as_ref()),
            (
                "emission.blackbody_intensity",
                self.temperature.as_ref().map(|_| &self.blackbody_intensity),
            ),
            ("emission.strength", Some(&self.strength)),
        ]
    }

    /// The graph outputs the emission reads: (scene key, node), in the order
    /// `Field::compile_with` numbers them from 1.
    pub fn outputs(&self) -> Vec<(&'static str, &str)> {
        self.inputs()
            .into_iter()
            .filter_map(|(key, i)| Some((key, i?.node()?)))
            .collect()
    }

    pub fn validate(&self) -> Result<()> {
        for (key, input) in self.inputs() {
            if let Some(Input::Value(v)) = input {
                let max = if key == "emission.temperature" {
                    MAX_KELVIN
                } else {
                    f32::MAX
                };
                check(
                    v.is_finite() && (0.0..=max).contains(v),
                    key,
                    "a density node's name or a finite number >= 0 (kelvin up to 1e5 for temperature)",
                    v,
                )?;
            }
        }
        non_negative("emission.blackbody_tint", self.blackbody_tint)?;
        non_negative("emission.color", self.color)?;
        let blackbody = self.temperature.is_some() && self.blackbody_intensity != Input::Value(0.0);
        let flat = self.strength != Input::Value(0.0) && self.color.iter().any(|c| *c > 0.0);
        if !blackbody && !flat {
            bail!(
                "scene key 'emission': nothing emits: give a temperature (blackbody) or a strength \
                 and colour, or remove the table"
            );
        }
        Ok(())
    }
}

/// The emission, compiled against the field its outputs were compiled into.
#[derive(Clone, Debug)]
pub struct Emission {
    temperature: Option<Source>,
    intensity: Source,
    tint: Vec3,
    strength: Source,
    color: Vec3,
    look: Look,
    pub sampling: Sampling,
    pub convention: Convention,
}

impl Emission {
    /// From its spec; its nodes take the field's outputs from `*next` on, in the order of
    /// `spec.outputs()`.
    pub fn new(spec: &EmissionSpec, next: &mut usize) -> Result<Emission> {
        spec.validate()?;
        let [t, b, s] = spec.inputs().map(|(_, i)| i.map(|i| i.bind(next)));
        Ok(Emission {
            temperature: t,
            intensity: b.unwrap_or(Source::Value(0.0)),
            tint: Vec3::from(spec.blackbody_tint),
            strength: s.unwrap_or(Source::Value(0.0)),
            color: Vec3::from(spec.color),
            look: spec.look,
            sampling: spec.sampling,
            convention: spec.convention,
        })
    }

    /// An upper bound of `Le`'s largest channel over a box, from the inputs' ranges: the
    /// blackbody of the hottest temperature (its red, the largest channel below 6500 K, and
    /// every channel from 2000 K up grow with the temperature; only a negative blue, in
    /// Blender's look, does not) and the largest strength. It steers where emission is sampled
    /// as a light; the estimate stays unbiased where it is loose.
    pub fn bound(&self, field: &Field, b: &Aabb) -> Result<f32> {
        let mut le = 0.0;
        if let Some(t) = self.temperature {
            let i = self.intensity.upper_bound(field, b)?;
            if i > 0.0 {
                let hot = blackbody::radiance_signed(t.upper_bound(field, b)?).abs();
                le += i * (self.tint * hot).max_element();
            }
        }
        le += self.strength.upper_bound(field, b)? * self.color.max_element();
        Ok(le)
    }

    /// `Le` at `p`, and how many inputs read a negative or non-finite value (counted as 0).
    #[inline]
    pub fn radiance(&self, ev: &mut FieldEval, p: Vec3) -> (Vec3, u64) {
        match self.look {
            Look::Interpolated => self.radiance_read(ev, p),
            Look::Blender => ev.one_tap(p, EMISSION_PICKS, |ev| self.radiance_read(ev, p)),
        }
    }

    /// `Le` at `p` as the evaluator reads it.
    #[inline]
    fn radiance_read(&self, ev: &mut FieldEval, p: Vec3) -> (Vec3, u64) {
        let mut bad = 0;
        let mut read = |s: Source| {
            let (v, b) = s.read(ev, p);
            bad += b as u64;
            v
        };
        let mut le = Vec3::ZERO;
        if let Some(t) = self.temperature {
            let i = read(self.intensity);
            if i > 0.0 {
                let t = read(t);
                le += i
                    * self.tint
                    * match self.look {
                        Look::Interpolated => blackbody::radiance(t),
                        Look::Blender => blackbody::radiance_signed(t),
                    };
            }
        }
        let s = read(self.strength);
        le += s * self.color;
        (le, bad)
    }
}
