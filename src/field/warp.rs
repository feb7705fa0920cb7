//! Nodes that move where their input is evaluated: a rigid-or-scaled placement
//! (`transform`, and the placement of `vdb` nodes) and a noise displacement (`warp`).
//!
//! ```toml
//! [density.nodes.moved]
//! kind = "transform"
//! input = "cloud"
//! translate = [0.0, 1.0, 0.0]
//! rotate = [0.0, 0.0, 30.0]   # degrees about x, then y, then z
//! scale = 2.0                 # or [x, y, z]
//! ```
//! Kinds (their keys are [`TransformSpec`]'s and [`WarpSpec`]'s):
//! - `transform` moves `input`;
//! - `warp` evaluates `input` at `p + amplitude * v(p)`, `v` a vector of three fbm noises.
//!
//! Ranges: a transform maps the box into its input's space; a warp widens the box by the
//! largest displacement its noise can reach.

use super::noise::{Fractal, FractalNoise, NoiseSpec};
use super::{Field, FieldEval, Node, check, finite};
use crate::bbox::{Aabb, Interval};
use anyhow::Result;
use glam::{Affine3A, EulerRot, Quat, Vec3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A uniform scale or one per axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum ScaleSpec {
    /// One factor for every axis.
    Uniform(f32),
    /// A factor per axis, `[x, y, z]`.
    Axes([f32; 3]),
}

impl Default for ScaleSpec {
    fn default() -> Self {
        ScaleSpec::Uniform(1.0)
    }
}

impl ScaleSpec {
    fn axes(self) -> [f32; 3] {
        match self {
            ScaleSpec::Uniform(s) => [s; 3],
            ScaleSpec::Axes(a) => a,
        }
    }
}

/// Checks a node's `translate`, `rotate` and `scale`.
pub(super) fn check_placement(
    node: &str,
    translate: [f32; 3],
    rotate: [f32; 3],
    scale: ScaleSpec,
) -> Result<()> {
    finite(node, "translate", &translate)?;
    finite(node, "rotate", &rotate)?;
    for v in scale.axes() {
        check(
            v.is_finite() && v != 0.0,
            node,
            "scale",
            "finite and non-zero",
            v,
        )?;
    }
    Ok(())
}

/// The translate, rotate and scale whose [`placement`] is `m` (to float rounding), if it is
/// one: none if `m` shears, which they cannot hold.
pub(crate) fn placement_of(m: Affine3A) -> Option<([f32; 3], [f32; 3], ScaleSpec)> {
    let (s, q, t) = m.to_scale_rotation_translation();
    let (z, y, x) = q.to_euler(EulerRot::ZYX);
    let rotate = (Vec3::new(x, y, z) * (180.0 / std::f32::consts::PI)).to_array();
    let uniform = (s - Vec3::splat(s.x)).abs().max_element() <= 1e-6 * s.x.abs();
    let scale = match uniform {
        true => ScaleSpec::Uniform(s.x),
        false => ScaleSpec::Axes(s.to_array()),
    };
    let back = placement(t.to_array(), rotate, scale);
    let size = m
        .matrix3
        .abs()
        .to_cols_array()
        .into_iter()
        .fold(0.0, f32::max);
    // `all` fails on NaN (a zero scale makes the rotation NaN), where a max would skip it.
    let close = (back.matrix3 - m.matrix3)
        .to_cols_array()
        .into_iter()
        .all(|d| d.abs() <= 1e-5 * size);
    let finite = s.is_finite() && t.is_finite() && rotate.iter().all(|r| r.is_finite());
    (close && finite && s.abs().min_element() > 0.0).then_some((t.to_array(), rotate, scale))
}

/// The map from a node's own space to the scene: scale, then rotate (x, then y, then z),
/// then translate.
pub(crate) fn placement(translate: [f32; 3], rotate: [f32; 3], scale: ScaleSpec) -> Affine3A {
    let r = Vec3::from(rotate) * (std::f32::consts::PI / 180.0);
    Affine3A::from_scale_rotation_translation(
        Vec3::from(scale.axes()),
        Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x),
        Vec3::from(translate),
    )
}

/// `kind = "transform"`: `input` scaled, rotated and translated (in that order).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TransformSpec {
    /// The node it moves.
    pub input: String,
    /// The translation, in world units.
    #[serde(default)]
    pub translate: [f32; 3],
    /// The rotation, in degrees about x, then y, then z.
    #[serde(default)]
    pub rotate: [f32; 3],
    /// The scale: a number or per axis `[x, y, z]`.
    #[serde(default)]
    pub scale: ScaleSpec,
}

impl TransformSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        check_placement(node, self.translate, self.rotate, self.scale)
    }
    pub fn node(&self, input: usize) -> Transform {
        Transform {
            input,
            to_input: placement(self.translate, self.rotate, self.scale).inverse(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Transform {
    input: usize,
    to_input: Affine3A,
}

impl Transform {
    /// The smallest factor a length is scaled by from the input's space into this node's.
    pub(super) fn smallest_scale(&self) -> f32 {
        let m = self.to_input.inverse().matrix3;
        m.x_axis
            .length()
            .min(m.y_axis.length())
            .min(m.z_axis.length())
    }
}

impl Node for Transform {
    fn inputs(&self) -> Vec<usize> {
        vec![self.input]
    }
    fn support(&self, f: &Field) -> Aabb {
        f.support_of(self.input)
            .transformed(&self.to_input.inverse())
    }
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32 {
        ev.node(self.input, self.to_input.transform_point3(p))
    }
    fn range(&self, f: &Field, b: &Aabb) -> Result<Interval> {
        f.range_of(self.input, &b.transformed(&self.to_input))
    }
}

defaults! {
    AMPLITUDE: f32 = 0.1;
    OCTAVES: u32 = 3;
}

/// `kind = "warp"`: `input` evaluated at `p + amplitude * v(p)`, `v` a vector of three fbm
/// noises (one a seed apart per axis).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WarpSpec {
    /// The node it displaces.
    pub input: String,
    /// The displacement's scale, in world units: a point moves by `amplitude` times a vector of
    /// fbm noises, each within ±(1 + gain + gain^2 + ...) over the octaves.
    #[serde(default = "default::AMPLITUDE")]
    pub amplitude: f32,
    /// The displacement noise's first frequency, in cycles per world unit.
    #[serde(default = "super::noise::default::FREQUENCY")]
    pub frequency: f32,
    /// The displacement noise's octaves.
    #[serde(default = "default::OCTAVES")]
    pub octaves: u32,
    /// Each octave's frequency over the one before.
    #[serde(default = "super::noise::default::LACUNARITY")]
    pub lacunarity: f32,
    /// Each octave's amplitude over the one before.
    #[serde(default = "super::noise::default::GAIN")]
    pub gain: f32,
    /// Which noise.
    #[serde(default)]
    pub seed: u64,
}

impl WarpSpec {
    /// The noise of one axis of the displacement.
    fn axis_noise(&self, axis: u64) -> NoiseSpec {
        NoiseSpec {
            frequency: self.frequency,
            octaves: self.octaves,
            lacunarity: self.lacunarity,
            gain: self.gain,
            amplitude: 1.0,
            offset: 0.0,
            seed: self.seed.wrapping_mul(3).wrapping_add(axis),
        }
    }

    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "amplitude", &[self.amplitude])?;
        self.axis_noise(0).validate(node)
    }

    pub fn node(&self, input: usize) -> Warp {
        let axis = |k| self.axis_noise(k).noise(Fractal::Fbm);
        Warp {
            input,
            amplitude: self.amplitude,
            noise: Box::new([axis(0), axis(1), axis(2)]),
            key: [
                (self.frequency.to_bits() as u64) << 32 | self.lacunarity.to_bits() as u64,
                (self.gain.to_bits() as u64) << 32 | self.octaves as u64,
                self.seed,
            ],
            shared: None,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Warp {
    input: usize,
    amplitude: f32,
    noise: Box<[FractalNoise; 3]>,
    /// What makes its displacement noise: frequency, lacunarity, gain, octaves and seed
    /// (warps of equal keys displace every point alike, up to their amplitudes).
    pub(super) key: [u64; 3],
    /// The evaluator's slot of a displacement other warps share (`Field::share`).
    pub(super) shared: Option<usize>,
}

impl Warp {
    /// Its displacement's finest wavelength.
    pub(super) fn finest_wavelength(&self) -> f32 {
        self.noise[0].finest_wavelength()
    }

    /// The largest displacement along each axis.
    fn reach(&self) -> Vec3 {
        Vec3::from_array(std::array::from_fn(|a| {
            let b = self.noise[a].bound();
            self.amplitude.abs() * b.lo.abs().max(b.hi.abs())
        }))
    }
}

impl Node for Warp {
    fn inputs(&self) -> Vec<usize> {
        vec![self.input]
    }
    fn support(&self, f: &Field) -> Aabb {
        f.support_of(self.input).expand(self.reach())
    }
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32 {
        let n = &self.noise;
        let noise = |p| Vec3::new(n[0].eval(p), n[1].eval(p), n[2].eval(p));
        let d = match self.shared {
            Some(k) => ev.displacement(k, p, noise),
            None => noise(p),
        };
        ev.node(self.input, p + self.amplitude * d)
    }
    fn range(&self, f: &Field, b: &Aabb) -> Result<Interval> {
        f.range_of(self.input, &b.expand(self.reach()))
    }
}
