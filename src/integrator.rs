//! Volumetric path tracing: free flights by delta tracking, the sun by next-event estimation
//! with ratio-tracked transmittance, the environment by escaping paths, Russian roulette.
//! It knows tracking, lights and the film's samples, not how the majorant was built.

use crate::light::{Environment, Sun};
use crate::majorant::{Majorant, Segment};
use crate::medium::{Medium, MediumSampler};
use crate::rng::Rng;
use crate::tracking::{free_flight, ratio_tracking};
use glam::Vec3;

/// Counters of one pass (or one thread's share of it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PathStats {
    pub paths: u64,
    pub lookups: u64,
    pub real: u64,
    pub null: u64,
    /// Lookups that found a negative, NaN or infinite density (treated as zero).
    pub bad_values: u64,
}

impl std::ops::AddAssign for PathStats {
    fn add_assign(&mut self, o: PathStats) {
        self.paths += o.paths;
        self.lookups += o.lookups;
        self.real += o.real;
        self.null += o.null;
        self.bad_values += o.bad_values;
    }
}

/// One thread's state: its density sampler and counters.
pub struct PathContext<'a> {
    sampler: MediumSampler<'a>,
    pub stats: PathStats,
}

impl PathContext<'_> {
    /// Counters so far, with the sampler's count of bad values.
    pub fn take_stats(&mut self) -> PathStats {
        let mut s = std::mem::take(&mut self.stats);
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
}

/// Russian roulette starts after this many scattering events.
const RR_DEPTH: u32 = 3;

impl<'a> Integrator<'a> {
    pub fn context(&self) -> PathContext<'a> {
        PathContext {
            sampler: self.medium.sampler(),
            stats: PathStats::default(),
        }
    }

    /// The extinction tracking sees at a tentative collision: the true value clamped to the
    /// segment's majorant (a no-op where the majorant bounds).
    #[inline]
    fn sigma(ctx: &mut PathContext, p: Vec3, seg: &Segment) -> f32 {
        ctx.stats.lookups += 1;
        ctx.sampler.sigma_t(p).min(seg.maj)
    }

    fn transmittance(&self, ctx: &mut PathContext, rng: &mut Rng, o: Vec3, d: Vec3) -> f32 {
        let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
            return 1.0;
        };
        ratio_tracking(self.majorant.segments(t0, t1), rng, |t, seg| {
            Self::sigma(ctx, o + t * d, seg)
        })
    }

    fn escaped(&self, throughput: Vec3) -> Vec3 {
        self.environment
            .map_or(Vec3::ZERO, |e| throughput * e.radiance)
    }

    /// Radiance arriving at `o` from direction `-d`.
    pub fn radiance(&self, ctx: &mut PathContext, rng: &mut Rng, mut o: Vec3, mut d: Vec3) -> Vec3 {
        ctx.stats.paths += 1;
        let mut throughput = Vec3::ONE;
        let mut l = Vec3::ZERO;
        for depth in 1..=self.max_depth {
            let Some((t0, t1)) = self.medium.bounds.intersect_ray(o, d) else {
                return l + self.escaped(throughput);
            };
            let lookups_before = ctx.stats.lookups;
            let hit = free_flight(self.majorant.segments(t0, t1), rng, |t, seg| {
                Self::sigma(ctx, o + t * d, seg)
            });
            let flights = ctx.stats.lookups - lookups_before;
            let Some(t) = hit else {
                ctx.stats.null += flights;
                return l + self.escaped(throughput);
            };
            ctx.stats.real += 1;
            ctx.stats.null += flights - 1;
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
            if depth >= RR_DEPTH {
                let q = throughput.max_element().min(1.0);
                if q <= 0.0 || rng.next_f32() >= q {
                    break;
                }
                throughput /= q;
            }
            d = self.medium.phase.sample(d, rng.next_f32(), rng.next_f32());
            o = p;
        }
        l
    }
}
