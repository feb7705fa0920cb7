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

/// Walks `segments`, calling `collide(ext, t, segment, rng)` at each tentative collision,
/// until it returns true (stop). Returns the stopping distance, or `None` past the last
/// segment. Exponential distances are memoryless, so each segment starts afresh at its `t0`.
#[inline]
pub fn walk<E: Extinction>(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut E,
    mut collide: impl FnMut(&mut E, f32, &Segment, &mut Rng) -> bool,
) -> Option<f32> {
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
            if collide(ext, t, &seg, rng) {
                return Some(t);
            }
        }
    }
    None
}

/// Weighted delta tracking (Novák et al. 2014): the distance to a scattering collision, or
/// `None` if the ray leaves, multiplying `weight` by the collision weights. Where the
/// majorant bounds sigma_t it is plain delta tracking (every weight is 1); where it does not,
/// the null density `maj - sigma` is negative and the weights grow geometrically.
#[inline]
pub fn free_flight(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    ext: &mut impl Extinction,
    weight: &mut f32,
) -> Option<f32> {
    walk(segments, rng, ext, |ext, t, seg, rng| {
        let sigma = ext.sigma(t, seg);
        let null = seg.maj - sigma;
        let total = sigma + null.abs();
        if total <= 0.0 {
            return false;
        }
        if rng.next_f32() * total < sigma {
            *weight *= total / seg.maj;
            true
        } else {
            *weight *= null.signum() * total / seg.maj;
            false
        }
    })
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
