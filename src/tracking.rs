//! Null-collision tracking over majorant segments: one driver samples tentative collisions
//! with each segment's majorant; free-flight sampling (weighted delta tracking) and
//! transmittance (ratio tracking) are small estimators over it. What tracking sees of the
//! medium is an [`Extinction`]: sigma_t at a tentative collision (clamped to the majorant or
//! not), and a hook as the walk enters each segment (where learning lookups happen).

use crate::majorant::Segment;
use crate::rng::Rng;

pub trait Extinction {
    /// sigma_t as tracking sees it at distance `t`, inside `seg`.
    fn sigma(&mut self, t: f32, seg: &Segment) -> f32;
    /// Called as the walk enters each segment.
    fn enter(&mut self, _seg: &Segment, _rng: &mut Rng) {}
}

/// Where a walk stopped (`None`: past the last segment), after how many tentative collisions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Walk {
    pub stop: Option<f32>,
    pub collisions: u32,
}

/// Walks `segments`, calling `collide(ext, t, segment, rng)` at each tentative collision,
/// until it returns true (stop). Exponential distances are memoryless, so each segment starts
/// afresh at its `t0`.
#[inline]
pub fn walk<E: Extinction>(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut E,
    mut collide: impl FnMut(&mut E, f32, &Segment, &mut Rng) -> bool,
) -> Walk {
    let mut collisions = 0;
    for seg in segments {
        if seg.maj <= 0.0 {
            continue;
        }
        ext.enter(&seg, rng);
        let mut t = seg.t0;
        loop {
            // At least one float further: a step below t's precision must not stall.
            t = (t - (1.0 - rng.next_f32()).ln() / seg.maj).max(t.next_up());
            if t >= seg.t1 {
                break;
            }
            collisions += 1;
            if collide(ext, t, &seg, rng) {
                return Walk {
                    stop: Some(t),
                    collisions,
                };
            }
        }
    }
    Walk {
        stop: None,
        collisions,
    }
}

/// A free flight: the scattering collision (`None`: the ray left), the product of the
/// collision weights, and the tentative collisions it took (one of them real if it hit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flight {
    pub hit: Option<f32>,
    pub weight: f32,
    pub collisions: u32,
}

/// Weighted delta tracking (Novák et al. 2014). Where the majorant bounds sigma_t it is
/// plain delta tracking (every weight is 1); where it does not, the null density
/// `maj - sigma` is negative and the weights grow geometrically.
#[inline]
pub fn free_flight(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
) -> Flight {
    let mut weight = 1.0;
    let w = walk(segments, rng, ext, |ext, t, seg, rng| {
        let sigma = ext.sigma(t, seg);
        let null = seg.maj - sigma;
        let total = sigma + null.abs();
        if total <= 0.0 {
            return false;
        }
        if rng.next_f32() * total < sigma {
            weight *= total / seg.maj;
            true
        } else {
            weight *= null.signum() * total / seg.maj;
            false
        }
    });
    Flight {
        hit: w.stop,
        weight,
        collisions: w.collisions,
    }
}

/// Ratio tracking: an unbiased estimate of transmittance, the product of the null
/// probabilities `1 - sigma / majorant` at the tentative collisions (negative factors where
/// an unclamped sigma exceeds the majorant).
#[inline]
pub fn ratio_tracking(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
) -> f32 {
    let mut tr = 1.0;
    walk(segments, rng, ext, |ext, t, seg, _| {
        tr *= 1.0 - ext.sigma(t, seg) / seg.maj;
        tr == 0.0
    });
    tr
}
