//! Volumetric path tracing: free flights by delta tracking, the sun by next-event estimation
//! with ratio-tracked (or importance-sampled ratio-tracked) transmittance, the environment by
//! escaping paths (and, for an HDR map, by next-event estimation too, the two combined by
//! multiple importance sampling), emission collected along every free flight (`tracking::free_flight`),
//! Russian roulette below a throughput threshold.
//! It knows tracking, lights and the film's samples, not how the majorant was built.

use crate::light::{Environment, Sun};
use crate::majorant::Majorant;
use crate::majorant::along::LookupStats;
use crate::medium::{Medium, MediumSampler};
use crate::rng::Rng;
use crate::tracking::{Estimator, Transmittance, free_flight};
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

/// One thread's state: its density sampler and counters.
pub struct PathContext<'a> {
    sampler: MediumSampler<'a>,
    lookups: LookupStats,
    pub stats: PathStats,
}

impl PathContext<'_> {
    /// Counters so far, with the lookups' and the sampler's.
    pub fn take_stats(&mut self) -> PathStats {
        let mut s = std::mem::take(&mut self.stats);
        let l = std::mem::take(&mut self.lookups);
        (s.lookups, s.learning, s.above) = (l.lookups, l.learning, l.above);
        s.bad_values = std::mem::take(&mut self.sampler.bad_values);
        s
    }
}

pub struct Integrator<'a> {
    pub medium: &'a Medium,
    pub majorant: &'a Majorant,
    pub sun: Option<&'a Sun>,
    pub environment: Option<&'a Environment>,
    /// Scattering events per path; 1 is single scattering (the path after its last event
    /// still sees the environment if it escapes).
    pub max_depth: u32,
    /// Whether tracking clamps sigma_t to the majorant.
    pub estimator: Estimator,
    /// The estimator of shadow rays' and last flights' transmittance.
    pub transmittance: Transmittance,
}

/// Russian roulette plays only on paths whose throughput has fallen below this, and the
/// survivors carry it (a weight window). Playing on every path after a few events, at odds of
/// its throughput (pbrt's and Mitsuba's rule), cuts paths that still carry most of the light
/// in a bright medium: at albedo 0.92 it doubled the relMSE of the shipped smoke and cloud at
/// equal samples for a few percent less time (the README's efficiency section).
const RR_THRESHOLD: f32 = 0.25;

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
        PathContext {
            sampler: self.medium.sampler(),
            lookups: LookupStats::default(),
            stats: PathStats::default(),
        }
    }

    fn transmittance(&self, ctx: &mut PathContext<'a>, rng: &mut Rng, o: Vec3, d: Vec3) -> Vec3 {
        let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
            return Vec3::ONE;
        };
        let mut along = self
            .majorant
            .along(&mut ctx.sampler, &mut ctx.lookups, self.clamp(), o, d);
        self.transmittance.estimate(
            self.majorant.segments(o, d, t0, t1),
            rng,
            &mut along,
            self.medium.chroma,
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
        let tr = self.transmittance(ctx, rng, p, wi);
        map.radiance(wi) * tr * (phase / pdf * power_heuristic(pdf, phase))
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

    /// Radiance arriving at `o` from direction `-d`.
    pub fn radiance(
        &self,
        ctx: &mut PathContext<'a>,
        rng: &mut Rng,
        mut o: Vec3,
        mut d: Vec3,
    ) -> Vec3 {
        ctx.stats.paths += 1;
        let mut throughput = Vec3::ONE;
        let mut l = Vec3::ZERO;
        let mut phase_pdf = None;
        for depth in 1..=self.max_depth {
            let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
                return l + self.escaped(throughput, d, phase_pdf);
            };
            let mut along =
                self.majorant
                    .along(&mut ctx.sampler, &mut ctx.lookups, self.clamp(), o, d);
            let segments = self.majorant.segments(o, d, t0, t1);
            let flight = free_flight(segments, rng, &mut along, self.medium.chroma, throughput);
            l += throughput * flight.emitted;
            throughput *= flight.weight;
            let collisions = flight.collisions as u64;
            let Some(t) = flight.hit else {
                ctx.stats.null += collisions;
                return l + self.escaped(throughput, d, phase_pdf);
            };
            ctx.stats.real += 1;
            ctx.stats.null += collisions - 1;
            // A real collision scatters a share albedo of each channel.
            let p = o + t * d;
            throughput *= ctx.sampler.albedo(p);
            if let Some(sun) = self.sun {
                let wi = sun.sample_direction(rng.next_f32(), rng.next_f32());
                let tr = self.transmittance(ctx, rng, p, wi);
                l += throughput * sun.irradiance * tr * self.medium.phase.eval(d, wi);
            }
            l += throughput * self.sample_map(ctx, rng, p, d);
            if depth == self.max_depth {
                // The last scattering event: the path may still escape to the environment
                // (Mitsuba's max_depth counts that last segment too). Ratio tracking
                // estimates its transmittance.
                if self.environment.is_some() {
                    let (w, pdf) = self.sample_phase(rng, d);
                    let tr = self.transmittance(ctx, rng, p, w);
                    l += self.escaped(throughput * tr, w, pdf);
                }
                break;
            }
            // abs: unclamped weights can be negative.
            let m = throughput.abs().max_element();
            if m < RR_THRESHOLD {
                if rng.next_f32() * RR_THRESHOLD >= m {
                    break;
                }
                throughput *= RR_THRESHOLD / m;
            }
            (d, phase_pdf) = self.sample_phase(rng, d);
            o = p;
        }
        l
    }
}
