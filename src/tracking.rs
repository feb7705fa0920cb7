//! Null-collision tracking over majorant segments: one driver samples tentative collisions
//! with each segment's majorant; free-flight sampling (delta tracking) and transmittance
//! (ratio tracking) are small estimators over it. `sigma` returns the (possibly clamped)
//! extinction at a tentative collision, given the segment it lies in.

use crate::majorant::Segment;
use crate::rng::Rng;

/// Walks `segments`, calling `collide(t, segment, rng)` at each tentative collision, until
/// it returns true (stop). Returns the stopping distance, or `None` past the last segment.
/// Exponential distances are memoryless, so each segment starts afresh at its `t0`.
#[inline]
pub fn walk(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    mut collide: impl FnMut(f32, &Segment, &mut Rng) -> bool,
) -> Option<f32> {
    for seg in segments {
        if seg.maj <= 0.0 {
            continue;
        }
        let mut t = seg.t0;
        loop {
            t -= (1.0 - rng.next_f32()).ln() / seg.maj;
            if t >= seg.t1 {
                break;
            }
            if collide(t, &seg, rng) {
                return Some(t);
            }
        }
    }
    None
}

/// Delta tracking: the distance to a real collision, or `None` if the ray leaves.
#[inline]
pub fn free_flight(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    mut sigma: impl FnMut(f32, &Segment) -> f32,
) -> Option<f32> {
    walk(segments, rng, |t, seg, rng| {
        rng.next_f32() * seg.maj < sigma(t, seg)
    })
}

/// Ratio tracking: an unbiased estimate of transmittance, the product of the null
/// probabilities `1 - sigma / majorant` at the tentative collisions.
#[inline]
pub fn ratio_tracking(
    segments: impl Iterator<Item = Segment>,
    rng: &mut Rng,
    mut sigma: impl FnMut(f32, &Segment) -> f32,
) -> f32 {
    let mut tr = 1.0;
    walk(segments, rng, |t, seg, _| {
        tr *= 1.0 - sigma(t, seg) / seg.maj;
        tr == 0.0
    });
    tr
}
