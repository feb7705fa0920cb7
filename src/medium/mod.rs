//! The medium: `sigma_t,c(x) = density_scale * extinction_c * density(x)` per channel c over
//! the density graph's support, an RGB albedo (`sigma_s = albedo * sigma_t`, `sigma_a =
//! sigma_t - sigma_s`), a Henyey-Greenstein phase function, and optionally emission
//! (`sigma_a * Le`, see [`emission`]), and optionally motion blur ([`motion`]: every
//! lookup at the sample's time reads the graph where the velocity carries from).
//!
//! Tracking sees one extinction, the largest channel's, `sigma(x) = density_scale *
//! max(extinction) * density(x)`, and the channels as fixed fractions of it
//! (`chroma = extinction / max(extinction)`): the majorant bounds that one value, and
//! spectral tracking (`tracking::free_flight`) decides collisions for all channels at once.
//! An albedo node (a colour grid's channel, e.g. Blender's `color`) is read at each
//! collision, clamped to [0, 1] (NaN reads as 0, counted with the bad values).

pub mod blackbody;
pub mod cie1931;
pub mod emission;
pub mod motion;
pub mod phase;

use crate::bbox::{Aabb, Interval};
use crate::check::check;
use crate::field::bake::voxel_center;
use crate::field::input::{Input, Source};
use crate::field::{Field, FieldEval};
use crate::medium::emission::{Convention, Emission};
use crate::medium::motion::Motion;
use crate::medium::phase::HenyeyGreenstein;
use anyhow::Result;
use glam::{IVec3, Vec3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

defaults! {
    EXTINCTION: [f32; 3] = [1.0; 3];
    pub(crate) ALBEDO: [Input; 3] = [Input::Value(0.9), Input::Value(0.9), Input::Value(0.9)];
}

/// `[medium]`: what the density graph's value means. `sigma_t,c(x) = density_scale *
/// extinction_c * density(x)` per channel c, `sigma_s = albedo * sigma_t`.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MediumSpec {
    /// Extinction per unit density, in inverse world units (of the VDB's transform).
    pub density_scale: f32,
    /// Each channel's extinction relative to the others (not all 0): `[1, 1, 1]` is grey
    /// smoke; otherwise a chromatic medium, tracked by its largest channel.
    #[serde(default = "default::EXTINCTION")]
    pub extinction: [f32; 3],
    /// The single-scattering albedo per channel: each a number in [0, 1], or the name of a
    /// density node read at each collision (clamped to [0, 1]).
    #[serde(default = "default::ALBEDO")]
    pub albedo: [Input; 3],
    /// The Henyey-Greenstein phase function's anisotropy, strictly between -1 and 1 (0:
    /// isotropic; > 0: forward scattering).
    #[serde(default)]
    pub g: f32,
}

impl MediumSpec {
    /// An albedo of `a` on every channel.
    pub fn grey(a: f32) -> [Input; 3] {
        [Input::Value(a), Input::Value(a), Input::Value(a)]
    }

    /// The graph outputs the medium reads (albedo nodes), in the order it binds them.
    pub fn outputs(&self) -> Vec<(&'static str, &str)> {
        self.albedo
            .iter()
            .filter_map(|a| Some(("medium.albedo", a.node()?)))
            .collect()
    }

    pub fn validate(&self) -> Result<()> {
        let s = self.density_scale;
        check(
            s.is_finite() && s >= 0.0,
            "medium.density_scale",
            "finite and non-negative",
            s,
        )?;
        check(
            self.albedo.iter().all(|a| match a {
                Input::Value(v) => (0.0..=1.0).contains(v),
                Input::Node(_) => true,
            }),
            "medium.albedo",
            "within [0, 1] (or a density node's name) on every channel",
            &self.albedo,
        )?;
        let e = self.extinction;
        check(
            e.iter().all(|c| c.is_finite() && *c >= 0.0) && e.iter().any(|c| *c > 0.0),
            "medium.extinction",
            "finite, non-negative and not all 0",
            e,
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
    /// Each channel's sigma_t as a fraction of the largest channel's (all 1: grey).
    pub chroma: Vec3,
    /// sigma_t of the largest channel per unit density.
    sigma_scale: f32,
    albedo: Albedo,
    pub phase: HenyeyGreenstein,
    /// Where sigma_t can be non-zero: the graph's support (grown by the motion's reach).
    pub bounds: Aabb,
    pub emission: Option<Emission>,
    pub motion: Option<Motion>,
}

/// The albedo: constant, or read from the graph at each collision.
#[derive(Clone, Copy, Debug)]
enum Albedo {
    Constant(Vec3),
    Read([Source; 3]),
}

impl Medium {
    /// `field` was compiled with the medium's outputs and then the emission's
    /// (`MediumSpec::outputs`, `EmissionSpec::outputs`): the medium's nodes take the outputs
    /// from 1 on, the emission's those after them.
    /// `motion` was bound after them (`MotionSpec::outputs`).
    pub fn new(
        spec: &MediumSpec,
        field: Field,
        emission: Option<Emission>,
        motion: Option<Motion>,
    ) -> Result<Medium> {
        spec.validate()?;
        let max = spec.extinction.iter().fold(0.0f32, |a, b| a.max(*b));
        let s = spec.density_scale * max;
        let reach = motion.as_ref().map_or(Vec3::ZERO, |m| m.reach);
        let bounds = if s == 0.0 {
            Aabb::EMPTY
        } else {
            field.support().expand(reach)
        };
        let far = bounds.min.abs().max(bounds.max.abs()).max_element();
        if !bounds.is_empty() && far > crate::check::MAX_COORDINATE {
            anyhow::bail!(
                "the medium reaches {far:e} scene units from the origin (its box is {:?} .. {:?}): \
                 beyond 1e7, float positions are too coarse to render; check the density \
                 nodes' sizes and placements and the grids' transforms",
                bounds.min,
                bounds.max
            );
        }
        let mut next = 1;
        Ok(Medium {
            density_scale: spec.density_scale,
            chroma: Vec3::from(spec.extinction) / max,
            sigma_scale: s,
            albedo: Medium::bind_albedo(spec, &mut next),
            phase: HenyeyGreenstein { g: spec.g },
            bounds,
            field,
            emission,
            motion,
        })
    }

    /// Binds the albedo's nodes to the field's outputs from `*next` on.
    fn bind_albedo(spec: &MediumSpec, next: &mut usize) -> Albedo {
        match &spec.albedo {
            [Input::Value(r), Input::Value(g), Input::Value(b)] => {
                Albedo::Constant(Vec3::new(*r, *g, *b))
            }
            a => Albedo::Read([a[0].bind(next), a[1].bind(next), a[2].bind(next)]),
        }
    }

    /// A conservative range of sigma_t (the largest channel's) over a box at any time of
    /// the shutter, never below 0 (negative densities read as 0).
    pub fn sigma_t_range(&self, b: &Aabb) -> Result<Interval> {
        self.still_range(&self.blurred(b))
    }

    /// The box the still graph is read over when the blurred medium is read over `b`: `b`
    /// grown by how far its points move over the shutter (`Motion::reach_over`).
    pub fn blurred(&self, b: &Aabb) -> Aabb {
        match &self.motion {
            Some(m) if !b.is_empty() => b.expand(m.reach_over(b)),
            _ => *b,
        }
    }

    /// The range of the still medium's sigma_t over a box.
    fn still_range(&self, b: &Aabb) -> Result<Interval> {
        let r = self.field.range(b)?;
        Ok(Interval::new(r.lo.max(0.0), r.hi.max(0.0)).map_monotonic(|v| v * self.sigma_scale))
    }

    /// An upper bound of the emission `sigma_a * Le` (or `Le`, as a coefficient; its largest
    /// channel) over a box at any time of the shutter: 0 where the medium does not emit.
    pub fn emission_bound(&self, b: &Aabb) -> Result<f32> {
        let Some(e) = &self.emission else {
            return Ok(0.0);
        };
        let b = &self.blurred(b);
        let sigma = self.still_range(b)?.hi;
        if sigma <= 0.0 {
            return Ok(0.0);
        }
        let per_le = match e.convention {
            Convention::Coefficient => 1.0,
            Convention::Absorption => match self.albedo {
                Albedo::Constant(a) => sigma * ((Vec3::ONE - a) * self.chroma).max_element(),
                Albedo::Read(_) => sigma * self.chroma.max_element(),
            },
        };
        if per_le <= 0.0 {
            return Ok(0.0);
        }
        Ok(per_le * e.bound(&self.field, b)?)
    }

    pub fn eval(&self) -> MediumEval<'_> {
        MediumEval {
            eval: self.field.evaluator(),
            scale: self.sigma_scale,
            albedo: self.albedo,
            chroma: self.chroma,
            emission: self.emission.as_ref(),
            motion: self.motion.as_ref(),
            shift: 0.0,
            moved: (Vec3::NAN, Vec3::NAN),
            bad_values: 0,
            one_tap: false,
        }
    }
}

/// The stream of one-voxel density lookups' picks (apart from the emission's).
const DENSITY_PICKS: u64 = 0x6465_6e73;

/// How tracking reads the density (`render.interpolation`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// One voxel of the 8 a trilinear lookup weighs, picked with its weight (stochastic
    /// filtering, as Cycles 5 reads grids), where the majorant bounds every voxel
    /// (`Majorant::bounds_voxels`: a pure VDB medium under its tree's range, no voxel
    /// negative) and no emission is a coefficient (`Renderer::one_tap`); trilinear elsewhere.
    /// Where the majorant bounds, the clamp never bites and tracking's estimates are linear
    /// in each lookup's sigma, so a lookup's expectation (the trilinear value) is all the
    /// image sees: the same image in expectation, for one voxel read instead of 8. (Next to
    /// a NaN voxel, bad input the render reports, trilinear reads 0 and one voxel the
    /// others.)
    #[default]
    Stochastic,
    /// Trilinear everywhere (the baseline).
    Trilinear,
}

/// One thread's density lookups.
pub struct MediumEval<'a> {
    eval: FieldEval<'a>,
    scale: f32,
    albedo: Albedo,
    chroma: Vec3,
    emission: Option<&'a Emission>,
    motion: Option<&'a Motion>,
    /// The motion's displacement factor at the sample's time (0: still).
    shift: f32,
    /// The last point advected, and where it came from (the lookups at one point share it).
    moved: (Vec3, Vec3),
    /// Lookups whose density was negative, NaN or infinite (treated as zero).
    pub bad_values: u64,
    /// `sigma_t` reads one voxel (see [`Interpolation::Stochastic`]).
    one_tap: bool,
}

impl MediumEval<'_> {
    /// From now on `sigma_t` reads one voxel of a trilinear lookup's 8 (`on`), or all of them.
    /// Only where the majorant bounds every voxel (see [`Interpolation::Stochastic`]).
    pub fn set_one_tap(&mut self, on: bool) {
        self.one_tap = on;
    }

    /// Lookups from now on are at time `t` (frames from the frame; 0 until set).
    #[inline]
    pub fn set_time(&mut self, t: f32) {
        self.shift = self.motion.map_or(0.0, |m| m.shift(t));
        self.moved = (Vec3::NAN, Vec3::NAN);
    }

    /// Where the graph is read for a lookup at `p` at the current time.
    #[inline]
    fn source(&mut self, p: Vec3) -> Vec3 {
        match self.motion {
            Some(m) if self.shift != 0.0 => {
                if p != self.moved.0 {
                    self.moved = (p, m.advect(p, self.shift));
                }
                self.moved.1
            }
            _ => p,
        }
    }

    #[inline]
    pub fn sigma_t(&mut self, p: Vec3) -> f32 {
        let p = self.source(p);
        let v = if self.one_tap {
            self.eval.one_tap(p, DENSITY_PICKS, |e| e.eval(p))
        } else {
            self.eval.eval(p)
        };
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

    /// The albedo at `p`.
    #[inline]
    pub fn albedo(&mut self, p: Vec3) -> Vec3 {
        match self.albedo {
            Albedo::Constant(a) => a,
            Albedo::Read(sources) => {
                let p = self.source(p);
                let mut a = [0.0; 3];
                for (c, s) in sources.iter().enumerate() {
                    let (v, bad) = s.read(&mut self.eval, p);
                    self.bad_values += bad as u64;
                    a[c] = v.min(1.0);
                }
                Vec3::from(a)
            }
        }
    }

    /// The emission `sigma_a * Le` (or `Le`, as a coefficient) at `p` where tracking sees
    /// extinction `sigma_t` (the largest channel's, clamped or not): 0 where `sigma_t` is.
    #[inline]
    pub fn emitted(&mut self, p: Vec3, sigma_t: f32) -> Vec3 {
        let Some(e) = self.emission else {
            return Vec3::ZERO;
        };
        if sigma_t == 0.0 {
            return Vec3::ZERO;
        }
        let q = self.source(p);
        let (le, bad) = e.radiance(&mut self.eval, q);
        self.bad_values += bad;
        match e.convention {
            Convention::Coefficient => le,
            Convention::Absorption => (Vec3::ONE - self.albedo(p)) * self.chroma * sigma_t * le,
        }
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
