//! Volumetric path tracing: free flights by delta tracking, the sun by next-event estimation
//! with ratio-tracked (or importance-sampled ratio-tracked) transmittance, the environment by
//! escaping paths, emission collected along every free flight (`tracking::free_flight`),
//! Russian roulette below a throughput threshold.
//! It knows tracking, lights and the film's samples, not how the majorant was built.

use crate::light::{Environment, Sun};
use crate::majorant::Majorant;
use crate::majorant::along::LookupStats;
use crate::medium::{Medium, MediumSampler};
use crate::rng::Rng;
use crate::tracking::{Transmittance, free_flight};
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
    /// The estimator of shadow rays' and last flights' transmittance.
    pub transmittance: Transmittance,
}

/// Russian roulette plays only on paths whose throughput has fallen below this, and the
/// survivors carry it (a weight window). Playing on every path after a few events, at odds of
/// its throughput (pbrt's and Mitsuba's rule), cuts paths that still carry most of the light
/// in a bright medium: at albedo 0.92 it doubled the relMSE of the shipped smoke and cloud at
/// equal samples for a few percent less time (the README's efficiency section).
const RR_THRESHOLD: f32 = 0.25;

impl<'a> Integrator<'a> {
    pub fn context(&self) -> PathContext<'a> {
        PathContext {
            sampler: self.medium.sampler(),
            lookups: LookupStats::default(),
            stats: PathStats::default(),
        }
    }

    fn transmittance(&self, ctx: &mut PathContext<'a>, rng: &mut Rng, o: Vec3, d: Vec3) -> f32 {
        let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
            return 1.0;
        };
        let mut along = self
            .majorant
            .along(&mut ctx.sampler, &mut ctx.lookups, o, d);
        self.transmittance
            .estimate(self.majorant.segments(o, d, t0, t1), rng, &mut along)
    }

    fn escaped(&self, throughput: Vec3) -> Vec3 {
        self.environment
            .map_or(Vec3::ZERO, |e| throughput * e.radiance)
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
        for depth in 1..=self.max_depth {
            let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
                return l + self.escaped(throughput);
            };
            let mut along = self
                .majorant
                .along(&mut ctx.sampler, &mut ctx.lookups, o, d);
            let flight = free_flight(self.majorant.segments(o, d, t0, t1), rng, &mut along);
            l += throughput * flight.emitted;
            throughput *= flight.weight;
            let collisions = flight.collisions as u64;
            let Some(t) = flight.hit else {
                ctx.stats.null += collisions;
                return l + self.escaped(throughput);
            };
            ctx.stats.real += 1;
            ctx.stats.null += collisions - 1;
            // A real collision scatters with probability albedo (grey extinction).
            let p = o + t * d;
            throughput *= self.medium.albedo;
            if let Some(sun) = self.sun {
                let wi = sun.sample_direction(rng.next_f32(), rng.next_f32());
                let tr = self.transmittance(ctx, rng, p, wi);
                l += throughput * sun.irradiance * (self.medium.phase.eval(d, wi) * tr);
            }
            if depth == self.max_depth {
                // The last scattering event: the path may still escape to the environment
                // (Mitsuba's max_depth counts that last segment too). Ratio tracking
                // estimates its transmittance.
                if let Some(env) = self.environment {
                    let w = self.medium.phase.sample(d, rng.next_f32(), rng.next_f32());
                    l += throughput * env.radiance * self.transmittance(ctx, rng, p, w);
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
            d = self.medium.phase.sample(d, rng.next_f32(), rng.next_f32());
            o = p;
        }
        l
    }
}
