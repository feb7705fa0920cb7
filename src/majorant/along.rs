//! What tracking sees of the medium along one ray under this majorant: every lookup counted
//! and recorded into the learner (learning majorants), compared with the segment's majorant,
//! and clamped to it where the estimator asks; and, as the walk enters a cell still at its
//! initial guess (not settled), a learning lookup with probability `learn_rate` (see `learn`).

use super::Majorant;
use crate::medium::MediumEval;
use crate::rng::Rng;
use crate::tracking::{Extinction, Segment};
use glam::Vec3;

/// Counters of density lookups (one thread's, or a pass's).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LookupStats {
    pub lookups: u64,
    /// Of `lookups`, those made only to learn the majorant (not tentative collisions).
    pub learning: u64,
    /// Lookups whose true sigma_t exceeded the majorant of their cell.
    pub above: u64,
}

pub struct Along<'r, 'a> {
    majorant: &'a Majorant,
    eval: &'r mut MediumEval<'a>,
    stats: &'r mut LookupStats,
    /// sigma_t is clamped to the segment's majorant (the clamped estimator).
    clamp: bool,
    o: Vec3,
    d: Vec3,
}

impl Majorant {
    /// The medium along the ray `o + t d`, as tracking under this majorant sees it, clamped
    /// to it or not (`clamp`).
    #[inline]
    pub fn along<'r, 'a>(
        &'a self,
        eval: &'r mut MediumEval<'a>,
        stats: &'r mut LookupStats,
        clamp: bool,
        o: Vec3,
        d: Vec3,
    ) -> Along<'r, 'a> {
        Along {
            majorant: self,
            eval,
            stats,
            clamp,
            o,
            d,
        }
    }
}

impl Along<'_, '_> {
    #[inline]
    fn lookup(&mut self, t: f32, seg: &Segment) -> f32 {
        self.stats.lookups += 1;
        let sigma = self.eval.sigma_t(self.o + t * self.d);
        self.stats.above += (sigma > seg.maj) as u64;
        if let Some(l) = &self.majorant.learner {
            l.record(seg.cell, sigma);
        }
        sigma
    }
}

impl Extinction for Along<'_, '_> {
    #[inline]
    fn sigma(&mut self, t: f32, seg: &Segment) -> f32 {
        let sigma = self.lookup(t, seg);
        if self.clamp {
            sigma.min(seg.maj)
        } else {
            sigma
        }
    }

    #[inline]
    fn emits(&self) -> bool {
        self.eval.emits()
    }

    #[inline]
    fn emitted(&mut self, t: f32, sigma: f32, _: &Segment) -> Vec3 {
        self.eval.emitted(self.o + t * self.d, sigma)
    }

    #[inline]
    fn enter(&mut self, seg: &Segment, rng: &mut Rng) {
        let Some(l) = &self.majorant.learner else {
            return;
        };
        // On numbers of its own: which of the sequence's dimensions a path's decisions take
        // must not depend on the learner's state (`rng`).
        rng.independent(|rng| {
            if l.is_guess(seg.cell, seg.maj) && rng.next_f32() < l.learn_rate {
                l.probed(seg.cell);
                self.probe(seg, rng);
            }
        });
    }
}

impl Along<'_, '_> {
    /// A learning lookup at a random point of `seg` (out of line: the walk's check of every
    /// cell it enters stays small).
    #[inline(never)]
    fn probe(&mut self, seg: &Segment, rng: &mut Rng) {
        self.stats.learning += 1;
        self.lookup(seg.t0 + rng.next_f32() * (seg.t1 - seg.t0), seg);
    }
}
