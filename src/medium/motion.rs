//! Motion blur of the medium: velocity blur (Eulerian motion blur, Kim and Ko 2007), as
//! Cycles, MoonRay and RenderMan do it. Each camera sample has a time `t` in the shutter
//! (frames from the frame, `camera.shutter`); every lookup the medium makes at `p` (density,
//! albedo, emission) reads the graph at the point the velocity carries to `p` by then.
//!
//! Velocity nodes are usually the channels of a vec3 grid (`kind = "vdb"`, `component = "x"`
//! ...; a staggered grid is read at its faces, see `field::vdb`). Cycles' volume settings name
//! the scale and the unit the same way; a per-second velocity moves `velocity / fps` per
//! frame (`camera.fps`).
//!
//! Advection: the point `x` that moves to `p` by time `t` solves `x = p - t v(x)` (each point
//! moves with its own velocity over the shutter); `steps` fixed-point iterations from `x = p`
//! approach it: one step (`p - t v(p)`) is exact for a uniform velocity, two (Cycles'
//! scheme) take the first-order error of one step in a varying field to second order for
//! the cost of one more velocity lookup. The lookups read a dense resampling of the velocity
//! inputs at the finest VDB input's voxel lattice over the part of their support the blur can
//! reach (twice the reach around the still medium: a lookup point lies within the reach of
//! it, every step's input within the reach of the point); exact for cell-centred grids of
//! that lattice and for any linear field; 16 bytes a point, one trilinear fetch per step
//! instead of three tree walks. The velocity's vectors are read as they are: a `rotate` or
//! `scale` on a velocity node moves where it is read, not the vectors.
//!
//! Bounds: each axis' velocity is bounded by its inputs' ranges, so no point moves farther
//! than `reach` (per axis, the largest `|t|` of the shutter times the largest speed) during
//! the shutter; a blurred density over a box is bounded by the still one over the box grown
//! by `reach` (`Medium::sigma_t_range`), which the bound majorant, the bake majorant and the
//! emission's light bounds take.

use crate::bbox::Aabb;
use crate::check::{MAX_COORDINATE, check};
use crate::field::Field;
use crate::field::input::{Input, Source};
use crate::shutter::Shutter;
use anyhow::{Result, bail};
use glam::{IVec3, Vec3, Vec3A};
use rayon::prelude::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

defaults! {
    VELOCITY_SCALE: f32 = 1.0;
    STEPS: u32 = 2;
}

/// `[motion]`: velocity blur over the camera's shutter (`camera.shutter`, `camera.fps`).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// The velocity per axis: a density node (usually a vec3 grid's channel, `kind = "vdb"`
    /// with `component`) or a number, in scene units per `velocity_unit`.
    pub velocity: [Input; 3],
    /// The velocity's multiplier (Cycles' `velocity_scale`).
    #[serde(default = "default::VELOCITY_SCALE")]
    pub velocity_scale: f32,
    /// What the velocity is per.
    #[serde(default)]
    pub velocity_unit: VelocityUnit,
    /// Advection steps per lookup, 1 to 8 (Cycles' scheme is 2).
    #[serde(default = "default::STEPS")]
    pub steps: u32,
}

/// What the velocity is per (Cycles' `velocity_unit`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum VelocityUnit {
    /// Scene units per second: a frame moves `velocity / fps` (Mantaflow's, Houdini's).
    #[default]
    Second,
    /// Scene units per frame.
    Frame,
}

/// A displacement bound widened past the rounding of the times, the interpolation and the
/// advection (relative 1e-5, and 1e-6 of a scene unit): a point never lands an ulp outside
/// the box it is bounded by.
fn widen(reach: Vec3) -> Vec3 {
    reach * (1.0 + 1e-5) + Vec3::select(reach.cmpgt(Vec3::ZERO), Vec3::splat(1e-6), Vec3::ZERO)
}

/// The most advection steps a lookup may take.
const MAX_STEPS: u32 = 8;
/// The most points of the velocity's resampling (16 bytes each: 268 MB); a finer lattice is
/// coarsened to fit.
const MAX_POINTS: f64 = (1u64 << 24) as f64;

impl MotionSpec {
    /// The graph outputs the motion reads (velocity nodes), in the order it binds them.
    pub fn outputs(&self) -> Vec<(&'static str, &str)> {
        self.velocity
            .iter()
            .filter_map(|v| Some(("motion.velocity", v.node()?)))
            .collect()
    }

    pub fn validate(&self) -> Result<()> {
        check(
            self.velocity.iter().all(|v| match v {
                Input::Value(v) => v.is_finite(),
                Input::Node(_) => true,
            }),
            "motion.velocity",
            "per axis a density node's name or a finite number",
            &self.velocity,
        )?;
        check(
            self.velocity_scale.is_finite(),
            "motion.velocity_scale",
            "finite",
            self.velocity_scale,
        )?;
        check(
            (1..=MAX_STEPS).contains(&self.steps),
            "motion.steps",
            "between 1 and 8",
            self.steps,
        )
    }
}

/// The velocity the lookups read.
#[derive(Clone, Debug)]
enum Velocity {
    Uniform(Vec3),
    Grid(VelocityGrid),
}

/// The velocity resampled at a lattice `origin + i * spacing`, `i` in `0..n` (z fastest),
/// read trilinearly; `outside` beyond it (the axes given as numbers, 0 on the others).
#[derive(Clone, Debug)]
struct VelocityGrid {
    origin: Vec3,
    inv_spacing: Vec3,
    n: IVec3,
    /// 16 bytes a point: aligned loads, SIMD arithmetic.
    values: Vec<Vec3A>,
    outside: Vec3,
}

impl VelocityGrid {
    /// Per axis, the largest `|v|` a lookup inside `b` can read: over the lattice points of
    /// the cells `b` overlaps, and `outside` where `b` leaves the lattice.
    fn speed_over(&self, b: &Aabb) -> Vec3 {
        let lo = ((b.min - self.origin) * self.inv_spacing).floor();
        let hi = ((b.max - self.origin) * self.inv_spacing).ceil();
        let last = (self.n - 1).as_vec3();
        let mut speed = if lo.cmplt(Vec3::ZERO).any() || hi.cmpgt(last).any() {
            self.outside.abs()
        } else {
            Vec3::ZERO
        };
        let (lo, hi) = (lo.max(Vec3::ZERO), hi.min(last));
        if lo.cmpgt(hi).any() {
            return speed;
        }
        let (lo, hi) = (lo.as_ivec3(), hi.as_ivec3());
        let (ny, nz) = (self.n.y as usize, self.n.z as usize);
        for x in lo.x..=hi.x {
            for y in lo.y..=hi.y {
                let row = (x as usize * ny + y as usize) * nz;
                for v in &self.values[row + lo.z as usize..=row + hi.z as usize] {
                    speed = speed.max(Vec3::from(v.abs()));
                }
            }
        }
        speed
    }

    #[inline]
    fn at(&self, p: Vec3) -> Vec3 {
        let f = (p - self.origin) * self.inv_spacing;
        let last = (self.n - 1).as_vec3();
        if !(f.cmpge(Vec3::ZERO).all() && f.cmple(last).all()) {
            return self.outside;
        }
        // f >= 0: truncation is the floor (and no call to floorf).
        let i = f.as_ivec3().min(self.n - 2);
        let w = f - i.as_vec3();
        let (ny, nz) = (self.n.y as usize, self.n.z as usize);
        let base = (i.x as usize * ny + i.y as usize) * nz + i.z as usize;
        let v = |dx: usize, dy: usize, dz: usize| self.values[base + (dx * ny + dy) * nz + dz];
        let lerp = |a: Vec3A, b: Vec3A, t: f32| a + (b - a) * t;
        let x0 = lerp(
            lerp(v(0, 0, 0), v(0, 0, 1), w.z),
            lerp(v(0, 1, 0), v(0, 1, 1), w.z),
            w.y,
        );
        let x1 = lerp(
            lerp(v(1, 0, 0), v(1, 0, 1), w.z),
            lerp(v(1, 1, 0), v(1, 1, 1), w.z),
            w.y,
        );
        lerp(x0, x1, w.x).into()
    }
}

/// The medium's motion over the shutter, bound to the field its velocity nodes were compiled
/// into.
#[derive(Clone, Debug)]
pub struct Motion {
    velocity: Velocity,
    /// Displacement per frame of time per unit of velocity.
    per_frame: f32,
    steps: u32,
    /// Per axis, the largest displacement of any point during the shutter.
    pub reach: Vec3,
    pub shutter: Shutter,
    /// Points of the velocity's resampling (0 for a uniform velocity).
    pub points: usize,
}

impl Motion {
    /// From its spec; its nodes take the field's outputs from `*next` on (see
    /// `MotionSpec::outputs`). `support` is the still medium's: velocity beyond twice the
    /// blur's reach of it moves nothing and is not resampled.
    pub fn new(
        spec: &MotionSpec,
        field: &Field,
        next: &mut usize,
        shutter: &Shutter,
        support: &Aabb,
    ) -> Result<Motion> {
        spec.validate()?;
        let sources = spec.velocity.clone().map(|v| v.bind(next));
        let per_frame = match spec.velocity_unit {
            VelocityUnit::Second => spec.velocity_scale / shutter.fps,
            VelocityUnit::Frame => spec.velocity_scale,
        };
        // Each axis' speed bound: a number, or its node's range over its support.
        let mut speed = [0.0f32; 3];
        let mut reads = Aabb::EMPTY;
        for (a, s) in sources.iter().enumerate() {
            speed[a] = match *s {
                Source::Value(v) => v.abs(),
                Source::Output(k) => {
                    let box_ = field.output_support(k);
                    reads = reads.union(&box_);
                    if box_.is_empty() {
                        0.0
                    } else {
                        let r = field.output_range(k, &box_)?;
                        r.lo.abs().max(r.hi.abs())
                    }
                }
            };
        }
        let reach = widen(Vec3::from(speed) * (per_frame.abs() * shutter.longest()));
        if !(reach.is_finite() && reach.max_element() <= MAX_COORDINATE) {
            bail!(
                "scene key 'motion': over the shutter the velocity moves the medium by up to \
                 {reach} scene units per axis (speeds up to {speed:?}, times velocity_scale {}, \
                 over {} frames): beyond 1e7; check motion.velocity_scale, velocity_unit and \
                 the velocity grid",
                spec.velocity_scale,
                shutter.longest()
            );
        }
        let region = reads.intersect(&support.expand(2.0 * reach));
        let uniform = Vec3::from(sources.map(|s| match s {
            Source::Value(v) => v,
            Source::Output(_) => 0.0,
        }));
        let (velocity, points) = if region.is_empty() {
            (Velocity::Uniform(uniform), 0)
        } else {
            let g = resample(field, &sources, &region, uniform);
            let points = g.values.len();
            (Velocity::Grid(g), points)
        };
        Ok(Motion {
            velocity,
            per_frame,
            steps: spec.steps,
            reach,
            shutter: *shutter,
            points,
        })
    }

    /// Per axis, the farthest a point of `b` moves during the shutter: the largest `|t|`
    /// times the largest speed the lookups can read over `b` grown by the global reach (every
    /// advection step starts within the global reach of the point). At most `reach`.
    pub fn reach_over(&self, b: &Aabb) -> Vec3 {
        let speed = match &self.velocity {
            Velocity::Uniform(v) => v.abs(),
            Velocity::Grid(g) => g.speed_over(&b.expand(self.reach)),
        };
        widen(speed * (self.per_frame.abs() * self.shutter.longest())).min(self.reach)
    }

    /// The velocity (in the spec's unit, scaled) at `p`.
    pub fn velocity_at(&self, p: Vec3) -> Vec3 {
        match &self.velocity {
            Velocity::Uniform(v) => *v,
            Velocity::Grid(g) => g.at(p),
        }
    }

    /// The displacement factor at time `t` (frames from the frame): what multiplies the
    /// velocity.
    #[inline]
    pub fn shift(&self, t: f32) -> f32 {
        t * self.per_frame
    }

    /// The point that moves to `p` with displacement factor `k` (see the module's notes).
    #[inline]
    pub fn advect(&self, p: Vec3, k: f32) -> Vec3 {
        match &self.velocity {
            Velocity::Uniform(v) => p - k * *v,
            Velocity::Grid(g) => {
                let mut x = p;
                for _ in 0..self.steps {
                    x = p - k * g.at(x);
                }
                x
            }
        }
    }
}

/// The velocity inputs at the lattice of the field's finest axis-aligned VDB input (else its
/// default bake lattice) over `region`, coarsened to at most `MAX_POINTS` points; numbers are
/// their own value, and non-finite reads count as 0. `outside` is the velocity beyond it.
fn resample(field: &Field, sources: &[Source; 3], region: &Aabb, outside: Vec3) -> VelocityGrid {
    let (origin, mut spacing) = match field.voxel_lattice() {
        Some(l) => (l.origin, l.spacing),
        None => (Vec3::ZERO, Vec3::splat(field.bake_voxel())),
    };
    let count = |s: Vec3| {
        ((region.max - region.min) / s + 3.0)
            .as_dvec3()
            .element_product()
    };
    if count(spacing) > MAX_POINTS {
        spacing *= (count(spacing) / MAX_POINTS).cbrt().ceil() as f32;
        while count(spacing) > MAX_POINTS {
            spacing *= 1.25;
        }
    }
    let first = ((region.min - origin) / spacing).floor();
    let last = ((region.max - origin) / spacing).ceil().max(first + 1.0);
    let n = (last - first).as_ivec3() + 1;
    let start = origin + first * spacing;
    let slab = (n.y * n.z) as usize;
    let mut values = vec![Vec3A::ZERO; n.x as usize * slab];
    values.par_chunks_mut(slab).enumerate().for_each_init(
        || field.evaluator(),
        |ev, (x, out)| {
            for y in 0..n.y {
                for z in 0..n.z {
                    let p = start + IVec3::new(x as i32, y, z).as_vec3() * spacing;
                    let v = sources.map(|s| match s {
                        Source::Value(v) => v,
                        Source::Output(k) => ev.output(k, p),
                    });
                    let v = Vec3A::from(v.map(|c| if c.is_finite() { c } else { 0.0 }));
                    out[(y * n.z + z) as usize] = v;
                }
            }
        },
    );
    VelocityGrid {
        origin: start,
        inv_spacing: spacing.recip(),
        n,
        values,
        outside,
    }
}
