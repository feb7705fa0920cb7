//! Fractal noise: gradient noise ([`super::perlin`]) summed over octaves as fbm, ridged or
//! turbulence, with proven bounds on value and slope.
//!
//! ```toml
//! [density.nodes.detail]
//! kind = "fbm"                # or "ridged", "turbulence"
//! frequency = 4.0
//! ```
//! Its keys are [`NoiseSpec`]'s. fbm sums `n` (values in offset ± A),
//! ridged `(1-|n|)^2` and turbulence `|n|` (values in offset + [0, A]), with
//! `A = sum amplitude gain^o`.
//!
//! Bounds used by the density graph's interval arithmetic:
//! - the base noise is clamped to [-1, 1] (the improved noise's true range is just inside it,
//!   the clamp makes the bound a fact rather than an estimate);
//! - its slope along any axis is at most 6.625. With fade `f(t) = 6t^5 - 15t^4 + 10t^3`
//!   (`|f'| <= 15/8`), corner weights `W_c` and offsets `d_c = p - c`, `dn/dx` is
//!   `sum_c dW_c/dx (g_c . d_c) + sum_c W_c g_cx`. Each gradient has two unit components,
//!   so `|g_c . d_c| <= |d_x| + |d_y| + |d_z|`; the y and z weights average `|d_y|` to
//!   `(1 - f(y)) y + f(y) (1 - y) <= 1/2` (likewise z), and the two x corners give `x` and
//!   `1 - x`: the first sum is at most `f'(x) (1 + 2 (1/2 + 1/2)) <= 3 * 15/8`, the second
//!   at most 1. The clamp keeps the bound.

use super::perlin::{LANES, Octaves, Perlin};
use super::{Field, FieldEval, Node, check, finite};
use crate::bbox::{Aabb, Interval};
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Slope bound of the base noise along one axis (see the module doc).
const SLOPE: f32 = 6.625;

/// How octaves are combined.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fractal {
    /// `sum a_o n_o`: values in [-A, A].
    Fbm,
    /// `sum a_o (1 - |n_o|)^2`: sharp crests, values in [0, A].
    Ridged,
    /// `sum a_o |n_o|`: billows, values in [0, A].
    Turbulence,
}

/// Fractal noise: `offset + sum over octaves o of amplitude gain^o g(n(p frequency lacunarity^o))`.
/// Read-only once built: `amp`, `freq` and `lanes` are derived from the keys.
#[derive(Clone, Debug)]
pub struct FractalNoise {
    fractal: Fractal,
    frequency: f32,
    octaves: u32,
    lacunarity: f32,
    gain: f32,
    amplitude: f32,
    offset: f32,
    perlin: Perlin,
    /// Each octave's amplitude, `amplitude gain^o`, and frequency, `frequency lacunarity^o`
    /// (by repeated products, as the sum runs).
    amp: Vec<f32>,
    freq: Vec<f32>,
    /// The octaves' lattice positions, [`LANES`] at a time.
    lanes: Vec<Octaves>,
}

/// Shifts each octave's lattice so octaves do not share the zero at the origin.
const OCTAVE_SHIFT: Vec3 = Vec3::new(19.191, 47.713, 83.317);

impl FractalNoise {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fractal: Fractal,
        frequency: f32,
        octaves: u32,
        lacunarity: f32,
        gain: f32,
        amplitude: f32,
        offset: f32,
        seed: u64,
    ) -> Self {
        let (mut amp, mut freq, mut a, mut f) = (Vec::new(), Vec::new(), amplitude, frequency);
        for _ in 0..octaves {
            amp.push(a);
            freq.push(f);
            a *= gain;
            f *= lacunarity;
        }
        let lanes = (0..octaves as usize)
            .step_by(LANES)
            .map(|first| {
                let len = LANES.min(octaves as usize - first);
                let lane = |k: usize| (first + k.min(len - 1)) as f32;
                let shift = |c: usize| std::array::from_fn(|k| (OCTAVE_SHIFT * lane(k))[c]);
                Octaves {
                    len,
                    freq: std::array::from_fn(|k| freq[first + k.min(len - 1)]),
                    shift: [shift(0), shift(1), shift(2)],
                }
            })
            .collect();
        FractalNoise {
            fractal,
            frequency,
            octaves,
            lacunarity,
            gain,
            amplitude,
            offset,
            perlin: Perlin::new(seed),
            amp,
            freq,
            lanes,
        }
    }

    /// Calls `f(o, n)` with each octave's base noise `n` in turn.
    #[inline]
    fn each_octave(&self, p: Vec3, mut f: impl FnMut(usize, f32)) {
        for (chunk, oct) in self.lanes.iter().enumerate() {
            let n = self.perlin.octaves(p, oct);
            for (k, v) in n.iter().enumerate().take(oct.len) {
                f(chunk * LANES + k, *v);
            }
        }
    }

    /// The reference: each octave by [`Perlin::noise`] (tests and `bench graph`).
    pub fn eval_reference(&self, p: Vec3) -> f32 {
        let mut sum = 0.0;
        for (chunk, oct) in self.lanes.iter().enumerate() {
            let n = self.perlin.octaves_reference(p, oct);
            for (k, v) in n.iter().enumerate().take(oct.len) {
                sum += self.amp[chunk * LANES + k] * self.shape(*v);
            }
        }
        self.offset + sum
    }

    fn shape(&self, n: f32) -> f32 {
        match self.fractal {
            Fractal::Fbm => n,
            Fractal::Ridged => (1.0 - n.abs()) * (1.0 - n.abs()),
            Fractal::Turbulence => n.abs(),
        }
    }

    pub fn eval(&self, p: Vec3) -> f32 {
        let mut sum = 0.0;
        self.each_octave(p, |o, n| sum += self.amp[o] * self.shape(n));
        self.offset + sum
    }

    /// The wavelength of the finest octave, `1 / (frequency lacunarity^(octaves - 1))`.
    pub fn finest_wavelength(&self) -> f32 {
        1.0 / self.freq[self.freq.len() - 1]
    }

    /// `sum |amplitude gain^o|`: the largest magnitude the octave sum can reach.
    fn total_amplitude(&self) -> f32 {
        (0..self.octaves)
            .map(|o| (self.amplitude * self.gain.powi(o as i32)).abs())
            .sum()
    }

    /// The proven range of values anywhere.
    pub fn bound(&self) -> Interval {
        let a = self.total_amplitude();
        let lo = if self.fractal == Fractal::Fbm {
            -a
        } else {
            0.0
        };
        let sum = if self.amplitude >= 0.0 {
            Interval::new(lo, a)
        } else {
            Interval::new(-a, -lo)
        };
        Interval::new(self.offset + sum.lo, self.offset + sum.hi)
    }

    /// Slope bound along one axis: `|f(p + d e_i) - f(p)| <= slope |d|`.
    pub fn slope(&self) -> f32 {
        // (1 - |n|)^2 has slope at most 2 in n.
        let per_octave = if self.fractal == Fractal::Ridged {
            2.0 * SLOPE
        } else {
            SLOPE
        };
        (0..self.octaves)
            .map(|o| {
                (self.amplitude * self.gain.powi(o as i32)).abs()
                    * self.frequency
                    * self.lacunarity.powi(o as i32)
                    * per_octave
            })
            .sum()
    }

    /// A range over the box with centre `c` and half-size `h`, octave by octave: each
    /// octave's base noise at the centre widened by its slope bound and kept within [-1, 1],
    /// mapped through the octave's shape (|n|, (1 - |n|)^2) and amplitude, and summed. An
    /// octave whose wavelength is far below the box contributes its whole range, one far
    /// above it nearly a point: much tighter than widening the sum by the total slope.
    pub fn range_over_box(&self, c: Vec3, h: Vec3) -> Interval {
        let (mut lo, mut hi) = (self.offset, self.offset);
        let width = h.x + h.y + h.z;
        self.each_octave(c, |o, n| {
            let r = SLOPE * self.freq[o] * width;
            let n = Interval::new((n - r).max(-1.0), (n + r).min(1.0));
            // |n| over the interval.
            let a = if n.lo <= 0.0 && n.hi >= 0.0 {
                Interval::new(0.0, n.lo.abs().max(n.hi.abs()))
            } else {
                Interval::new(n.lo.abs().min(n.hi.abs()), n.lo.abs().max(n.hi.abs()))
            };
            let shaped = match self.fractal {
                Fractal::Fbm => n,
                Fractal::Ridged => Interval::new((1.0 - a.hi).powi(2), (1.0 - a.lo).powi(2)),
                Fractal::Turbulence => a,
            };
            let scaled = shaped.map_monotonic(|v| self.amp[o] * v);
            lo += scaled.lo;
            hi += scaled.hi;
        });
        Interval::new(lo, hi).intersect(self.bound())
    }
}

defaults! {
    pub(super) FREQUENCY: f32 = 1.0;
    OCTAVES: u32 = 5;
    pub(super) LACUNARITY: f32 = 2.0;
    pub(super) GAIN: f32 = 0.5;
    AMPLITUDE: f32 = 1.0;
}

/// The keys of `fbm`, `ridged` and `turbulence` nodes: octave `o` of gradient noise has
/// frequency `frequency * lacunarity^o` and amplitude `amplitude * gain^o`.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// The first octave's frequency, in cycles per world unit (positive).
    #[serde(default = "default::FREQUENCY")]
    pub frequency: f32,
    /// Octaves, 1 to 24.
    #[serde(default = "default::OCTAVES")]
    pub octaves: u32,
    /// Each octave's frequency over the one before (at least 1).
    #[serde(default = "default::LACUNARITY")]
    pub lacunarity: f32,
    /// Each octave's amplitude over the one before (positive).
    #[serde(default = "default::GAIN")]
    pub gain: f32,
    /// The first octave's amplitude.
    #[serde(default = "default::AMPLITUDE")]
    pub amplitude: f32,
    /// Added to the sum.
    #[serde(default)]
    pub offset: f32,
    /// Which noise: each seed is another permutation.
    #[serde(default)]
    pub seed: u64,
}

impl NoiseSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        check(
            self.frequency > 0.0 && self.frequency.is_finite(),
            node,
            "frequency",
            "positive",
            self.frequency,
        )?;
        check(
            (1..=24).contains(&self.octaves),
            node,
            "octaves",
            "between 1 and 24",
            self.octaves,
        )?;
        check(
            self.lacunarity >= 1.0 && self.lacunarity.is_finite(),
            node,
            "lacunarity",
            "at least 1",
            self.lacunarity,
        )?;
        check(
            self.gain > 0.0 && self.gain.is_finite(),
            node,
            "gain",
            "positive",
            self.gain,
        )?;
        finite(node, "amplitude", &[self.amplitude])?;
        finite(node, "offset", &[self.offset])
    }

    pub fn noise(&self, fractal: Fractal) -> FractalNoise {
        FractalNoise::new(
            fractal,
            self.frequency,
            self.octaves,
            self.lacunarity,
            self.gain,
            self.amplitude,
            self.offset,
            self.seed,
        )
    }
}

/// A noise node (boxed: the permutation table would make every node large).
#[derive(Clone, Debug)]
pub struct NoiseNode(pub(super) Box<FractalNoise>);

impl NoiseNode {
    pub fn new(noise: FractalNoise) -> NoiseNode {
        NoiseNode(Box::new(noise))
    }
}

/// Unbounded unless its amplitude and offset are zero.
impl Node for NoiseNode {
    fn support(&self, _: &Field) -> Aabb {
        if self.0.bound() == Interval::point(0.0) {
            Aabb::EMPTY
        } else {
            Aabb::EVERYWHERE
        }
    }
    fn eval(&self, _: &mut FieldEval, p: Vec3) -> f32 {
        self.0.eval(p)
    }
    fn range(&self, _: &Field, b: &Aabb) -> Result<Interval> {
        Ok(self.0.range_over_box(b.center(), b.half_size()))
    }
}
