//! The film's layers beside the beauty: alpha, the light layers (the image split by what lit
//! it) and the albedo and depth a denoiser or a comp uses; and the `[film]` keys that choose
//! them.
//!
//! Definitions (each a per-sample value the film averages, so every layer but `depth`, a
//! ratio, is an unbiased estimate of its expectation, and all merge like the beauty):
//! - `A`: 1 minus the camera ray's transmittance through the medium, as tracking estimates
//!   it (the channels' mean of the first flight's escape weight: 0 or 1 for grey smoke). On a
//!   transparent film RGBA is premultiplied and `RGB + (1 - A) * plate` is the render over a
//!   plate of that radiance (for a chromatic medium only approximately: one alpha for three
//!   channels); on an opaque film RGB holds the sky too and `A` is the medium's matte.
//! - the light layers, by the light and the number of scattering events before it arrives:
//!   `background` (the environment seen directly, through the medium), `sun_direct` and
//!   `environment_direct` (arriving at the first scattering event: next-event estimation
//!   there, and for the environment the path escaping after it), `sun_indirect` and
//!   `environment_indirect` (after two or more), `emission_direct` (the medium's emission
//!   seen along the camera ray) and `emission_indirect` (emission arriving after one or more
//!   scattering events). They sum to the beauty (the beauty without `background` under a
//!   transparent film) to float rounding: the integrator adds each term to one of them.
//! - `albedo`: the medium's albedo at the camera ray's first scattering event, 0 where it
//!   passes through: the albedo times the probability of scattering (the opacity, for grey
//!   media under the clamped estimator), as a denoiser's albedo guide of a volume.
//! - `depth` (channel `Z`): the mean distance along the camera ray (not a planar Z) to its
//!   first scattering event over the samples that scatter; 1e10 where none does (Blender's
//!   background depth).
//!
//! `layers` names any of them, or `lights` for all seven light layers.

use crate::check::check;
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `[film]`: what the EXR holds beside the beauty.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FilmSpec {
    /// The environment seen directly leaves RGB (Cycles' Film > Transparent): RGBA is then
    /// premultiplied, to go over a plate in the comp.
    #[serde(default)]
    pub transparent: bool,
    /// Layers beside the beauty and alpha: any of `background`, `sun_direct`,
    /// `sun_indirect`, `environment_direct`, `environment_indirect`, `emission_direct`,
    /// `emission_indirect`, `lights` (all seven light layers), `albedo`, `depth`.
    #[serde(default)]
    pub layers: Vec<String>,
}

/// What lit a contribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Light {
    Sun,
    Environment,
    Emission,
}

/// The light layers, in the order `Split` holds them.
pub const LIGHT_LAYERS: [&str; 7] = [
    "background",
    "sun_direct",
    "sun_indirect",
    "environment_direct",
    "environment_indirect",
    "emission_direct",
    "emission_indirect",
];

/// A sample's radiance split by what lit it (`LIGHT_LAYERS`), and its total in the order the
/// terms came (an opaque film's beauty: the same bits as before there were layers).
#[derive(Clone, Copy, Debug, Default)]
pub struct Split {
    pub layers: [Vec3; 7],
    total: Vec3,
}

impl Split {
    /// Adds `v`, from `light`, arriving after `events` scattering events (the sun and the
    /// sky's next-event estimates come at events from 1 on).
    #[inline]
    pub fn add(&mut self, light: Light, events: u32, v: Vec3) {
        let i = match (light, events) {
            (Light::Environment, 0) => 0,
            (Light::Sun, 0 | 1) => 1,
            (Light::Sun, _) => 2,
            (Light::Environment, 1) => 3,
            (Light::Environment, _) => 4,
            (Light::Emission, 0) => 5,
            (Light::Emission, _) => 6,
        };
        self.layers[i] += v;
        self.total += v;
    }

    /// The beauty: every layer, without the background under a transparent film.
    #[inline]
    pub fn beauty(&self, transparent: bool) -> Vec3 {
        if transparent {
            self.layers[1..].iter().fold(Vec3::ZERO, |a, b| a + *b)
        } else {
            self.total
        }
    }
}

/// One camera sample: its radiance by light, its opacity, and what its first scattering
/// event saw.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sample {
    pub split: Split,
    /// 1 minus the camera ray's transmittance estimate.
    pub alpha: f32,
    /// The albedo and the distance of the first scattering event, if the camera ray scattered.
    pub first: Option<(Vec3, f32)>,
}

impl Sample {
    /// Whether every value it adds to a film (its beauty `l` and each layer) is finite and
    /// within `limit`: an exploding estimator must poison no layer.
    pub fn is_sane(&self, l: Vec3, limit: f32) -> bool {
        let ok = |v: Vec3| v.is_finite() && v.abs().max_element() <= limit;
        ok(l)
            && self.split.layers.iter().all(|v| ok(*v))
            && self.alpha.is_finite()
            && self.alpha.abs() <= limit
    }
}

/// A layer the film can hold beside the beauty.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    Alpha,
    /// One of `LIGHT_LAYERS`.
    Light(usize),
    Albedo,
    Depth,
}

/// Where the environment is seen directly, what the depth layer holds.
pub const NO_DEPTH: f32 = 1e10;

impl Layer {
    /// Its name: the EXR layer its channels are under (`A` has none).
    pub fn name(self) -> &'static str {
        match self {
            Layer::Alpha => "A",
            Layer::Light(i) => LIGHT_LAYERS[i],
            Layer::Albedo => "albedo",
            Layer::Depth => "depth",
        }
    }

    /// Its channels as written: full names.
    pub fn channels(self) -> Vec<String> {
        match self {
            Layer::Alpha => vec!["A".into()],
            Layer::Depth => vec!["depth.Z".into()],
            _ => ["R", "G", "B"]
                .iter()
                .map(|c| format!("{}.{c}", self.name()))
                .collect(),
        }
    }

    /// The sums a pixel keeps for it (the depth: distance sum and scattering count).
    pub fn sums(self) -> usize {
        match self {
            Layer::Alpha => 1,
            Layer::Depth => 2,
            _ => 3,
        }
    }

    /// Adds a sample's values for this layer to `out` (its `sums()` values).
    #[inline]
    fn accumulate(self, s: &Sample, out: &mut [f64]) {
        match self {
            Layer::Alpha => out[0] += s.alpha as f64,
            Layer::Light(i) => add3(out, s.split.layers[i]),
            Layer::Albedo => add3(out, s.first.map_or(Vec3::ZERO, |f| f.0)),
            Layer::Depth => {
                if let Some((_, t)) = s.first {
                    out[0] += t as f64;
                    out[1] += 1.0;
                }
            }
        }
    }

    /// How many channels it writes.
    pub fn channel_count(self) -> usize {
        match self {
            Layer::Alpha | Layer::Depth => 1,
            _ => 3,
        }
    }

    /// Adds the values written from its sums over `count` samples to `out`, one per channel.
    pub fn write_values(self, sums: &[f64], count: u32, out: &mut [Vec<f32>]) {
        let n = count.max(1) as f64;
        match self {
            Layer::Depth if sums[1] > 0.0 => out[0].push((sums[0] / sums[1]) as f32),
            Layer::Depth => out[0].push(NO_DEPTH),
            _ => {
                for (o, s) in out.iter_mut().zip(sums) {
                    o.push((s / n) as f32);
                }
            }
        }
    }
}

fn add3(out: &mut [f64], v: Vec3) {
    for c in 0..3 {
        out[c] += v[c] as f64;
    }
}

/// The layers a film holds: alpha first, then those `[film] layers` names, each once.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layers(pub Vec<Layer>);

impl Default for Layers {
    fn default() -> Self {
        Layers(vec![Layer::Alpha])
    }
}

impl Layers {
    pub fn from_names(names: &[String]) -> Result<Layers> {
        let mut layers = Layers::default();
        let mut push = |l: Layer| {
            if !layers.0.contains(&l) {
                layers.0.push(l);
            }
        };
        for n in names {
            match n.as_str() {
                "lights" => (0..LIGHT_LAYERS.len()).for_each(|i| push(Layer::Light(i))),
                "albedo" => push(Layer::Albedo),
                "depth" => push(Layer::Depth),
                other => {
                    let i = LIGHT_LAYERS.iter().position(|l| *l == other);
                    check(
                        i.is_some(),
                        "film.layers",
                        "a list of \"lights\", \"albedo\", \"depth\" or a light layer \
                         (background, sun_direct, sun_indirect, environment_direct, \
                         environment_indirect, emission_direct, emission_indirect)",
                        other,
                    )?;
                    push(Layer::Light(i.expect("checked")));
                }
            }
        }
        Ok(layers)
    }

    /// The layers a partial recorded (`names()` joined by commas): alpha first.
    pub fn recorded(names: &str) -> Result<Layers> {
        let mut parts = names.split(',');
        if parts.next() != Some("A") {
            anyhow::bail!("the alpha layer A is not first");
        }
        let rest: Vec<String> = parts.map(str::to_string).collect();
        let layers = Layers::from_names(&rest)?;
        if layers.0.len() != rest.len() + 1 {
            anyhow::bail!("a layer is named twice");
        }
        Ok(layers)
    }

    /// The names, as a partial records them.
    pub fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|l| l.name()).collect()
    }

    /// Sums a pixel keeps for all of them.
    pub fn sums(&self) -> usize {
        self.0.iter().map(|l| l.sums()).sum()
    }

    /// Adds a sample to a pixel's sums.
    #[inline]
    pub fn accumulate(&self, s: &Sample, mut out: &mut [f64]) {
        for l in &self.0 {
            let (mine, rest) = out.split_at_mut(l.sums());
            l.accumulate(s, mine);
            out = rest;
        }
    }

    /// Each layer with its slice of a pixel's sums.
    pub fn split<'s>(&self, mut sums: &'s [f64]) -> impl Iterator<Item = (Layer, &'s [f64])> {
        self.0.iter().map(move |l| {
            let (mine, rest) = sums.split_at(l.sums());
            sums = rest;
            (*l, mine)
        })
    }

    /// The name each of a pixel's sums is stored under in a partial, in their order
    /// (`A.sum0`, ..., `depth.sum1`).
    pub fn sum_names(&self) -> Vec<String> {
        self.0
            .iter()
            .flat_map(|l| (0..l.sums()).map(move |c| format!("{}.sum{c}", l.name())))
            .collect()
    }
}

impl FilmSpec {
    /// An opaque film of the beauty and alpha.
    pub fn is_default(&self) -> bool {
        *self == FilmSpec::default()
    }

    pub fn validate(&self) -> Result<()> {
        Layers::from_names(&self.layers).map(|_| ())
    }
}
