//! Volumetric path tracing: free flights by delta tracking, the sun by next-event estimation
//! with ratio-tracked (or importance-sampled ratio-tracked) transmittance under Russian
//! roulette, the environment by escaping paths (and, for an HDR map, by next-event
//! estimation too, the two combined by multiple importance sampling), Russian roulette below
//! a throughput threshold.
//! It knows tracking, lights and the film's samples, not how the majorant was built.
//!
//! Emission is collected along every free flight (`tracking::free_flight`), the flight after
//! the last scattering event included (it does not scatter, but sees the flame in front of
//! it). Where it is also sampled as a light (`emission.sampling = "light"`, not the default), each
//! scattering event at `p` picks a point `q` by the light's grid (`light::volume`, density
//! `p_L(q)` per unit volume) and adds `phase * T(p, q) * sigma_a Le(q) / (p_L r^2 + phase *
//! maj(q))`, `r = |q - p|`, with ratio-tracked `T`; and the flight that leaves `p` weighs what
//! it collects at a tentative collision `q` by `phase * maj(q) / (phase * maj(q) + p_L(q)
//! r^2)`. These are the balance heuristic's weights between the light's density and
//! `phase * maj / r^2`, the density over volume of the flight's tentative collisions before
//! transmittance: the two weights sum to 1 at every point, so the sum is unbiased whatever
//! the grid is, and neither strategy's estimate can exceed what it would be alone where the
//! other samples well. Near `p` the flight dominates (no `1 / r^2` blow-up); in a bright core
//! far from `p` the light does (a path in dim smoke no longer finds the core only by chance,
//! the fireflies around a fireball). Both see the medium tracking sees: under the clamped
//! estimator, the clamped `sigma_a`.

use crate::film::layers::{Light, Sample};
use crate::light::volume::VolumeLight;
use crate::light::{Environment, Sun};
use crate::majorant::Majorant;
use crate::majorant::along::LookupStats;
use crate::medium::{Medium, MediumEval};
use crate::rng::Rng;
use crate::tracking::{Estimator, Extinction, Segment, Transmittance, free_flight};
use glam::Vec3;

/// Counters of one pass (or one thread's share of it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathStats {
    pub paths: u64,
    pub lookups: u64,
    pub real: u64,
    pub null: u64,
    /// Of `lookups`, those made only to learn the majorant (not tentative collisions).
    pub learning: u64,
    /// Lookups whose true sigma_t exceeded the majorant of their cell.
    pub above: u64,
    /// Lookups that found a negative, NaN or infinite density (treated as zero).
    pub bad_values: u64,
    /// Samples whose radiance was not finite (counted as zero).
    pub non_finite: u64,
}

impl std::ops::AddAssign for PathStats {
    fn add_assign(&mut self, o: PathStats) {
        self.paths += o.paths;
        self.lookups += o.lookups;
        self.real += o.real;
        self.null += o.null;
        self.above += o.above;
        self.learning += o.learning;
        self.bad_values += o.bad_values;
        self.non_finite += o.non_finite;
    }
}

/// One thread's state: its medium lookups and counters.
pub struct PathContext<'a> {
    eval: MediumEval<'a>,
    lookups: LookupStats,
    pub stats: PathStats,
}

impl PathContext<'_> {
    /// The paths from now on are at time `t` of the shutter (frames from the frame).
    pub fn set_time(&mut self, t: f32) {
        self.eval.set_time(t);
    }

    /// Counters so far, with the lookups' and the medium's.
    pub fn take_stats(&mut self) -> PathStats {
        let mut s = std::mem::take(&mut self.stats);
        let l = std::mem::take(&mut self.lookups);
        (s.lookups, s.learning, s.above) = (l.lookups, l.learning, l.above);
        s.bad_values = std::mem::take(&mut self.eval.bad_values);
        s
    }
}

pub struct Integrator<'a> {
    pub medium: &'a Medium,
    pub majorant: &'a Majorant,
    pub sun: Option<&'a Sun>,
    pub environment: Option<&'a Environment>,
    /// The medium's emission as a light (where it is sampled so).
    pub volume_light: Option<&'a VolumeLight>,
    /// Scattering events per path; 1 is single scattering (the path after its last event
    /// still sees the environment if it escapes).
    pub max_depth: u32,
    /// Whether tracking clamps sigma_t to the majorant.
    pub estimator: Estimator,
    /// The estimator of shadow rays' and last flights' transmittance.
    pub transmittance: Transmittance,
    /// Tracking's lookups read one voxel (`medium::Interpolation::Stochastic`, where the
    /// majorant bounds every voxel).
    pub one_tap: bool,
}

/// Russian roulette plays only on paths whose throughput has fallen below this, and the
/// survivors carry it (a weight window). Playing on every path after a few events, at odds of
/// its throughput (pbrt's and Mitsuba's rule), cuts paths that still carry most of the light
/// in a bright medium: at albedo 0.92 it doubled the relMSE of the shipped smoke and cloud at
/// equal samples for a few percent less time (`scripts/peers.sh`, docs/bench/levers.md).
const RR_THRESHOLD: f32 = 0.25;

/// Shadow rays (and a path's last flight, where ratio tracking estimates its escape) play
/// Russian roulette once their transmittance falls below this (`tracking::roulette`): the
/// lookups spent on the dim end of a shadow ray cost more than the noise the roulette adds.
/// On the shipped smoke and cloud (`scripts/peers.sh`'s settings) 0.1 saved a quarter of
/// the lookups at relMSE within noise of walking every ray to its end; 0.4 saves more, at
/// 1.6% / 2% more relMSE for 0.94x / 0.92x the wall time (0.3 to 0.5 all within a percent
/// or two of each other, 0.6 and above worse: docs/bench/levers.md).
const SHADOW_ROULETTE: f32 = 0.4;

/// The power heuristic's weight (exponent 2) of a strategy of density `a` against one of `b`.
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

impl<'a> Integrator<'a> {
    fn clamp(&self) -> bool {
        self.estimator == Estimator::Clamped
    }

    pub fn context(&self) -> PathContext<'a> {
        let mut eval = self.medium.eval();
        eval.set_one_tap(self.one_tap);
        PathContext {
            eval,
            lookups: LookupStats::default(),
            stats: PathStats::default(),
        }
    }

    /// The transmittance from `o` along `d` up to distance `t_max`.
    fn transmittance(
        &self,
        ctx: &mut PathContext<'a>,
        rng: &mut Rng,
        o: Vec3,
        d: Vec3,
        t_max: f32,
    ) -> Vec3 {
        let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
            return Vec3::ONE;
        };
        let t1 = t1.min(t_max);
        if t1 <= t0 {
            return Vec3::ONE;
        }
        let mut along = self
            .majorant
            .along(&mut ctx.eval, &mut ctx.lookups, self.clamp(), o, d);
        self.transmittance.estimate(
            self.majorant.segments(o, d, t0, t1),
            rng,
            &mut along,
            self.medium.chroma,
            SHADOW_ROULETTE,
        )
    }

    /// What a path of `throughput` leaving the medium along `w` sees of the environment;
    /// `phase_pdf`: the density the phase function sampled `w` with (`None`: a camera ray),
    /// weighted by the power heuristic against the map's next-event estimation.
    fn escaped(&self, throughput: Vec3, w: Vec3, phase_pdf: Option<f32>) -> Vec3 {
        let Some(env) = self.environment else {
            return Vec3::ZERO;
        };
        let mis = match (env.sampled(), phase_pdf) {
            (Some(map), Some(p)) => power_heuristic(p, map.pdf(w)),
            _ => 1.0,
        };
        throughput * env.radiance(w) * mis
    }

    /// Next-event estimation of an environment map from `p` (a path travelling along `d`),
    /// weighted by the power heuristic against phase sampling.
    fn sample_map(&self, ctx: &mut PathContext<'a>, rng: &mut Rng, p: Vec3, d: Vec3) -> Vec3 {
        let Some(map) = self.environment.and_then(Environment::sampled) else {
            return Vec3::ZERO;
        };
        let (wi, pdf) = map.sample(rng.next_f32(), rng.next_f32());
        if pdf <= 0.0 {
            return Vec3::ZERO;
        }
        let phase = self.medium.phase.eval(d, wi);
        let tr = self.transmittance(ctx, rng, p, wi, f32::INFINITY);
        map.radiance(wi) * tr * (phase / pdf * power_heuristic(pdf, phase))
    }

    /// Next-event estimation of the medium's emission from `p` (a path travelling along `d`),
    /// weighted against the flight that leaves `p` (see the module's notes). Its lookup at the
    /// point it picks counts, and teaches a learning majorant, like any other.
    fn sample_emission(&self, ctx: &mut PathContext<'a>, rng: &mut Rng, p: Vec3, d: Vec3) -> Vec3 {
        let Some(light) = self.volume_light else {
            return Vec3::ZERO;
        };
        let u = rng.next_f32();
        let v = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let (q, pdf) = light.sample(u, v);
        let to = q - p;
        let r2 = to.length_squared();
        if !(r2 > 0.0 && pdf > 0.0) {
            return Vec3::ZERO;
        }
        let wi = to / r2.sqrt();
        let seg = self.majorant.at(q);
        let mut at_q = self
            .majorant
            .along(&mut ctx.eval, &mut ctx.lookups, self.clamp(), q, wi);
        let sigma = at_q.sigma(0.0, &seg);
        let le = at_q.emitted(0.0, sigma, &seg);
        if le == Vec3::ZERO {
            return Vec3::ZERO;
        }
        let phase = self.medium.phase.eval(d, wi);
        let tr = self.transmittance(ctx, rng, p, wi, r2.sqrt());
        le * tr * (phase / (pdf * r2 + phase * seg.maj))
    }

    /// A direction by the phase function, with its density where a map is sampled (the other
    /// strategy's weight needs it).
    fn sample_phase(&self, rng: &mut Rng, d: Vec3) -> (Vec3, Option<f32>) {
        let w = self.medium.phase.sample(d, rng.next_f32(), rng.next_f32());
        let pdf = self
            .environment
            .and_then(Environment::sampled)
            .map(|_| self.medium.phase.eval(d, w));
        (w, pdf)
    }

    /// Radiance arriving at `o` from direction `-d`, split by what lit it (`film::layers`),
    /// with the camera ray's opacity and first scattering event.
    pub fn radiance(
        &self,
        ctx: &mut PathContext<'a>,
        rng: &mut Rng,
        mut o: Vec3,
        mut d: Vec3,
    ) -> Sample {
        ctx.stats.paths += 1;
        let mut throughput = Vec3::ONE;
        let mut s = Sample::default();
        let mut phase_pdf = None;
        // The phase function's density of this flight's direction, where the emission was
        // sampled as a light at its start (its collection is then weighted against that).
        let mut against_light = None;
        let mut depth = 0;
        loop {
            let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
                s.split.add(
                    Light::Environment,
                    depth,
                    self.escaped(throughput, d, phase_pdf),
                );
                return s;
            };
            let mut along =
                self.majorant
                    .along(&mut ctx.eval, &mut ctx.lookups, self.clamp(), o, d);
            let segments = self.majorant.segments(o, d, t0, t1);
            let chroma = self.medium.chroma;
            let flight = match (self.volume_light, against_light) {
                (Some(light), Some(phase_pdf)) => {
                    let mut weighted = AgainstLight {
                        inner: along,
                        light,
                        o,
                        d,
                        phase_pdf,
                    };
                    free_flight(segments, rng, &mut weighted, chroma, throughput)
                }
                _ => free_flight(segments, rng, &mut along, chroma, throughput),
            };
            s.split
                .add(Light::Emission, depth, throughput * flight.emitted);
            throughput *= flight.weight;
            let collisions = flight.collisions as u64;
            let Some(t) = flight.hit else {
                ctx.stats.null += collisions;
                if depth == 0 {
                    // The camera ray passed through: its transmittance, as tracking estimates it.
                    s.alpha = 1.0 - flight.weight.element_sum() / 3.0;
                }
                s.split.add(
                    Light::Environment,
                    depth,
                    self.escaped(throughput, d, phase_pdf),
                );
                return s;
            };
            ctx.stats.real += 1;
            ctx.stats.null += collisions - 1;
            if depth == self.max_depth {
                // The flight after the last scattering event (emitting media only): it has
                // collected the emission in front of it, and stops.
                return s;
            }
            // A real collision scatters a share albedo of each channel.
            let p = o + t * d;
            let albedo = ctx.eval.albedo(p);
            if depth == 0 {
                (s.alpha, s.first) = (1.0, Some((albedo, t)));
            }
            depth += 1;
            throughput *= albedo;
            // Next-event estimation, on numbers of its own: the sequence's dimensions are
            // left to the path's decisions (see `rng`).
            rng.independent(|rng| {
                if let Some(sun) = self.sun {
                    let wi = sun.sample_direction(rng.next_f32(), rng.next_f32());
                    let tr = self.transmittance(ctx, rng, p, wi, f32::INFINITY);
                    let v = throughput * sun.irradiance * tr * self.medium.phase.eval(d, wi);
                    s.split.add(Light::Sun, depth, v);
                }
                let v = throughput * self.sample_map(ctx, rng, p, d);
                s.split.add(Light::Environment, depth, v);
                let v = throughput * self.sample_emission(ctx, rng, p, d);
                s.split.add(Light::Emission, depth, v);
            });
            if depth == self.max_depth && self.medium.emission.is_none() {
                // The last scattering event: the path may still escape to the environment
                // (Mitsuba's max_depth counts that last segment too). Ratio tracking
                // estimates its transmittance. (An emitting medium flies once more instead,
                // to collect the emission on the way.)
                if self.environment.is_some() {
                    let (w, pdf) = self.sample_phase(rng, d);
                    let tr = self.transmittance(ctx, rng, p, w, f32::INFINITY);
                    s.split.add(
                        Light::Environment,
                        depth,
                        self.escaped(throughput * tr, w, pdf),
                    );
                }
                return s;
            }
            // abs: unclamped weights can be negative.
            let m = throughput.abs().max_element();
            if m < RR_THRESHOLD {
                if rng.next_f32() * RR_THRESHOLD >= m {
                    return s;
                }
                throughput *= RR_THRESHOLD / m;
            }
            let incoming = d;
            (d, phase_pdf) = self.sample_phase(rng, d);
            against_light = self
                .volume_light
                .map(|_| self.medium.phase.eval(incoming, d));
            o = p;
        }
    }
}

/// What tracking collects of the emission on a flight from `o` along `d` that left a
/// scattering event where the emission was also sampled as a light: each tentative
/// collision's emission weighted by the balance heuristic against the light (see the
/// module's notes).
struct AgainstLight<'l, E> {
    inner: E,
    light: &'l VolumeLight,
    o: Vec3,
    d: Vec3,
    /// The phase function's density of `d`.
    phase_pdf: f32,
}

impl<E: Extinction> Extinction for AgainstLight<'_, E> {
    #[inline]
    fn sigma(&mut self, t: f32, seg: &Segment) -> f32 {
        self.inner.sigma(t, seg)
    }

    #[inline]
    fn enter(&mut self, seg: &Segment, rng: &mut Rng) {
        self.inner.enter(seg, rng)
    }

    #[inline]
    fn emits(&self) -> bool {
        self.inner.emits()
    }

    #[inline]
    fn emitted(&mut self, t: f32, sigma: f32, seg: &Segment) -> Vec3 {
        let e = self.inner.emitted(t, sigma, seg);
        let tracked = self.phase_pdf * seg.maj;
        let light = self.light.pdf(self.o + t * self.d) * t * t;
        if tracked + light > 0.0 {
            e * (tracked / (tracked + light))
        } else {
            e
        }
    }
}
