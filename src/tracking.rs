//! Null-collision tracking over majorant segments: one driver samples tentative collisions
//! with each segment's majorant; free-flight sampling (spectral tracking, weighted) and
//! transmittance (ratio tracking, and importance-sampled ratio tracking, which walks at rates
//! it chooses) are small estimators over it. What tracking sees of the medium is an
//! [`Extinction`]: sigma_t at a tentative collision (clamped to the majorant or not), and a
//! hook as the walk enters each segment (where learning lookups happen).

use crate::rng::Rng;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One stretch of a ray with a constant majorant; `cell` names the majorant cell it lies in
/// (what a learning majorant records lookups against).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub t0: f32,
    pub t1: f32,
    pub maj: f32,
    pub cell: u32,
}

/// How tracking treats density above the majorant (`render.estimator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Estimator {
    /// Density clamped to the majorant: delta and ratio tracking of the clamped medium.
    #[default]
    Clamped,
    /// Weighted delta tracking and ratio tracking with the true density: unbiased for any
    /// majorant, with variance that explodes where it does not bound.
    Unclamped,
}

pub trait Extinction {
    /// sigma_t as tracking sees it at distance `t`, inside `seg`.
    fn sigma(&mut self, t: f32, seg: &Segment) -> f32;
    /// Called as the walk enters each segment.
    fn enter(&mut self, _seg: &Segment, _rng: &mut Rng) {}
    /// Whether the medium emits (`emitted` is called only then).
    fn emits(&self) -> bool {
        false
    }
    /// The emission `sigma_a * Le` (or `Le`, as a coefficient) at distance `t` inside `seg`,
    /// where tracking saw extinction `sigma`.
    fn emitted(&mut self, _t: f32, _sigma: f32, _seg: &Segment) -> Vec3 {
        Vec3::ZERO
    }
}

/// Where a walk stopped (`None`: past the last segment), after how many tentative collisions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Walk {
    pub stop: Option<f32>,
    pub collisions: u32,
}

/// What a walk at chosen rates tells its estimator: a tentative collision at `t`, `dt` after
/// the previous event, sampled at `rate`; or the walk leaving `seg` `dt` after its last event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum At {
    Collision { t: f32, dt: f32, rate: f32 },
    Leave { dt: f32, rate: f32 },
}

/// Walks `segments`, sampling tentative collisions at a rate the estimator chooses: each
/// segment starts at its majorant, and `on` answers each collision with the rate of the next
/// step (`None`: stop here); its answer to a `Leave` is ignored. A step is an exponential
/// optical depth `tau` at the step's rate; one that runs past a segment's end carries what it
/// has left, `tau - rate (t1 - t)`, into the next (exponential distances are memoryless, so
/// what is left is again exponential), and a walk draws one exponential per collision rather
/// than one per segment it crosses.
#[inline]
pub fn walk_at_rates<E: Extinction>(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut E,
    mut on: impl FnMut(&mut E, At, &Segment, &mut Rng) -> Option<f32>,
) -> Walk {
    let mut collisions = 0;
    let mut tau = rng.exponential();
    for seg in segments {
        if seg.maj <= 0.0 {
            continue;
        }
        ext.enter(&seg, rng);
        let (mut t, mut rate) = (seg.t0, seg.maj);
        loop {
            // The optical depth to the segment's end; a step inside it goes at least one
            // float further (a step below t's precision must not stall).
            let depth = rate * (seg.t1 - t);
            let next = if tau < depth {
                let next = t + tau / rate;
                if next > t { next } else { t.next_up() }
            } else {
                f32::INFINITY
            };
            if next >= seg.t1 {
                tau = (tau - depth).max(0.0);
                on(
                    ext,
                    At::Leave {
                        dt: seg.t1 - t,
                        rate,
                    },
                    &seg,
                    rng,
                );
                break;
            }
            collisions += 1;
            tau = rng.exponential();
            let dt = next - t;
            t = next;
            match on(ext, At::Collision { t, dt, rate }, &seg, rng) {
                Some(r) => rate = r,
                None => {
                    return Walk {
                        stop: Some(t),
                        collisions,
                    };
                }
            }
        }
    }
    Walk {
        stop: None,
        collisions,
    }
}

/// Walks `segments` at each segment's majorant, calling `collide(ext, t, segment, rng)` at
/// each tentative collision until it returns true (stop).
#[inline]
pub fn walk<E: Extinction>(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut E,
    mut collide: impl FnMut(&mut E, f32, &Segment, &mut Rng) -> bool,
) -> Walk {
    walk_at_rates(segments, rng, ext, |ext, at, seg, rng| match at {
        At::Collision { t, .. } => (!collide(ext, t, seg, rng)).then_some(seg.maj),
        At::Leave { .. } => None,
    })
}

/// A free flight: the scattering collision (`None`: the ray left), the product of the
/// collision weights per channel, the tentative collisions it took (one of them real if it
/// hit), and the emission collected on the way (in units of the throughput at the flight's
/// start).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flight {
    pub hit: Option<f32>,
    pub weight: Vec3,
    pub collisions: u32,
    pub emitted: Vec3,
}

/// Spectral tracking (Kutz et al. 2017) with weighted delta tracking's signs (Novák et al.
/// 2014): `ext` gives the largest channel's sigma, channel c's is `chroma_c * sigma`. At each
/// tentative collision the path is real with probability `P = Σ b_c sigma_c / Σ b_c (sigma_c +
/// |maj - sigma_c|)`, `b` the path's throughput per channel so far (`throughput` at the
/// flight's start), and the channels' weights become `sigma_c / (maj P)` (real) or `(maj -
/// sigma_c) / (maj (1 - P))` (null): unbiased for every channel, and where channels differ
/// the decision follows the ones that carry the light. A grey medium (chroma 1) is plain
/// delta tracking where the majorant bounds sigma (every weight 1); where it does not, the
/// null density is negative and the weights grow geometrically. An emitting medium's
/// emission is collected at every tentative collision, before it is decided, as `weight *
/// sigma_a * Le / maj` (pbrt-v4's estimator): the collisions are a Poisson process of rate
/// `maj`, each reached with the probability (times weight) of transmittance to it, so the
/// sum's expectation is the emission integral `∫ T(t) sigma_a Le dt` up to the flight's end,
/// of the medium tracking sees (the clamped one, under the clamped estimator).
#[inline]
pub fn free_flight(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
    chroma: Vec3,
    throughput: Vec3,
) -> Flight {
    let mut weight = Vec3::ONE;
    let mut emitted = Vec3::ZERO;
    let emits = ext.emits();
    let grey = chroma == Vec3::ONE;
    let w = walk(segments, rng, ext, |ext, t, seg, rng| {
        let sigma = ext.sigma(t, seg);
        if emits {
            emitted += ext.emitted(t, sigma, seg) * (weight / seg.maj);
        }
        let s = chroma * sigma;
        let null = Vec3::splat(seg.maj) - s;
        // The decision's odds (grey, they need no throughput).
        let (real, nul) = if grey {
            (sigma, (seg.maj - sigma).abs())
        } else {
            let b = (throughput * weight).abs();
            (b.dot(s), b.dot(null.abs()))
        };
        let total = real + nul;
        if total <= 0.0 {
            return false;
        }
        // Written so that a null collision where sigma is 0 weighs exactly 1.
        if rng.next_f32() * total < real {
            weight *= s / seg.maj / (real / total);
            true
        } else {
            weight *= null / seg.maj / (nul / total);
            false
        }
    });
    Flight {
        hit: w.stop,
        weight,
        collisions: w.collisions,
        emitted,
    }
}

/// Russian roulette on a transmittance estimate `tr` (a weight window): once its largest
/// channel `m` (in magnitude) falls below `threshold`, the walk goes on with probability `m /
/// threshold` carrying `tr * threshold / m`, else it stops at 0. The expectation is
/// unchanged; the lookups a walk would spend on the dim end of its light are saved.
/// Whether the walk stops (`tr` is then 0): also where `tr` is 0 (nothing left to carry),
/// whatever the threshold. A NaN goes on, to be counted as a non-finite sample.
#[inline]
fn roulette(tr: &mut Vec3, threshold: f32, rng: &mut Rng) -> bool {
    let m = tr.abs().max_element();
    if tr.is_nan() || (m >= threshold && m > 0.0) {
        return false;
    }
    if m > 0.0 && rng.next_f32() * threshold < m {
        *tr *= threshold / m;
        return false;
    }
    *tr = Vec3::ZERO;
    true
}

/// Ratio tracking: an unbiased estimate of each channel's transmittance, the product of the
/// null probabilities `1 - chroma_c sigma / majorant` at the tentative collisions (negative
/// factors where an unclamped sigma exceeds the majorant), with Russian roulette below
/// `threshold` (0: none).
#[inline]
pub fn ratio_tracking(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
    chroma: Vec3,
    threshold: f32,
) -> Vec3 {
    let mut tr = Vec3::ONE;
    walk(segments, rng, ext, |ext, t, seg, rng| {
        tr *= Vec3::ONE - chroma * (ext.sigma(t, seg) / seg.maj);
        roulette(&mut tr, threshold, rng)
    });
    tr
}

/// The lowest rate importance-sampled ratio tracking samples at, as a fraction of the
/// majorant (where the density reaches the majorant, steps stay finite).
const IMPORTANCE_FLOOR: f32 = 0.1;

/// Importance-sampled ratio tracking: after a tentative collision where the null density is
/// `n = maj - sigma` (the largest channel's), the next step is sampled at rate `lambda =
/// max(n, 0.1 maj)` instead of the majorant (long steps where the medium is dense, ratio
/// tracking's where it is thin), and each channel's estimate carries the likelihood ratio of
/// that Poisson process against the majorant's: `n_c / lambda` at each collision, `exp((lambda
/// - maj) dt)` for each step. Unbiased wherever plain ratio tracking is. Russian roulette
/// below `threshold` (0: none) as in [`ratio_tracking`].
#[inline]
pub fn importance_ratio_tracking(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
    chroma: Vec3,
    threshold: f32,
) -> Vec3 {
    let mut tr = Vec3::ONE;
    walk_at_rates(segments, rng, ext, |ext, at, seg, rng| match at {
        At::Leave { dt, rate } => {
            tr *= ((rate - seg.maj) * dt).exp();
            None
        }
        At::Collision { t, dt, rate } => {
            let sigma = ext.sigma(t, seg);
            let null = Vec3::splat(seg.maj) - chroma * sigma;
            tr *= null * (((rate - seg.maj) * dt).exp() / rate);
            (!roulette(&mut tr, threshold, rng))
                .then(|| (seg.maj - sigma).max(IMPORTANCE_FLOOR * seg.maj))
        }
    });
    tr
}

/// The transmittance estimator of shadow rays and of a path's last flight
/// (`render.transmittance`; an emitting medium's last flight is tracked instead, to collect
/// the emission on the way).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Transmittance {
    /// Ratio tracking: the default. Under the learned grid majorant it beats importance
    /// sampling on the shipped assets (`nulltrack bench transmittance`, docs/measurements.md).
    #[default]
    Ratio,
    /// Importance-sampled ratio tracking: fewer lookups, a better cost x variance under loose
    /// majorants.
    Importance,
}

impl Transmittance {
    pub const ALL: [Transmittance; 2] = [Transmittance::Ratio, Transmittance::Importance];

    pub fn name(self) -> &'static str {
        match self {
            Transmittance::Ratio => "ratio",
            Transmittance::Importance => "importance",
        }
    }

    /// Each channel's transmittance (channel c's sigma is `chroma_c` times `ext`'s), with
    /// Russian roulette below `threshold` (0: none).
    #[inline]
    pub fn estimate(
        self,
        segments: impl Iterator<Item = Segment>,
        rng: &mut Rng,
        ext: &mut impl Extinction,
        chroma: Vec3,
        threshold: f32,
    ) -> Vec3 {
        match self {
            Transmittance::Ratio => ratio_tracking(segments, rng, ext, chroma, threshold),
            Transmittance::Importance => {
                importance_ratio_tracking(segments, rng, ext, chroma, threshold)
            }
        }
    }
}
