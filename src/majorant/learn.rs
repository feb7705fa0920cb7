//! Progressive learning of a majorant grid (after Misso et al. 2023): every density lookup
//! records the true sigma_t into its cell's observed maximum (an atomic max, race-free);
//! between passes, cells whose observations exceeded their majorant are raised, so each pass
//! renders one fixed clamped medium and the render stays deterministic.
//!
//! Beyond the prototype (which left 7.8% of a cloud's cells non-bounding after 1 spp):
//! - learning lookups: a traversed cell still at its initial guess is probed at a random
//!   point with probability `learn_rate`, so cells with a tiny guess (hardly any tentative
//!   collisions) still learn in the first pass; once raised, a cell's own tentative
//!   collisions teach it, and it pays nothing more (measured on the 128-cube plume: probing
//!   every traversed cell kept 40% of all lookups learning lookups, pass after pass);
//! - settled guesses: a cell still at its guess whose probes found nothing above it is
//!   *settled* once they are about `SETTLE_PROBES` (its probes in the pass times the passes
//!   so far, with at least 4 in the pass: a pass's count tells the rate, and a count kept
//!   from pass to pass would be state that resumed and split renders do not carry; a frozen
//!   render's counts over its range are divided by its length); it is probed no more (its own
//!   tentative collisions still teach it). A warm start from the previous frame does not
//!   carry settled marks: the density moves. Empty space the bound cannot prove empty (the
//!   corners of a procedural fireball's box, where its noise's interval does not reach 0)
//!   otherwise paid learning lookups on every ray in every pass: 13 of the fireball's 14
//!   lookups per path. Settling raises the cell to `settled(initial)`, the float just above
//!   `initial`, where no cell is probed: the grid itself carries the mark (saved grids,
//!   partials, merges), and the majorant never decreases. (No learned cell is below
//!   `initial`, unless its cap is: the pilot's start and every raise are floored there.);
//! - growth (optional): a raised cell raises its 26 neighbours to at least its observed
//!   value. It spreads a dense region's majorant in one pass, but leaves sparse neighbours
//!   loose for good (measured: 1.8x the null collisions on the plume scene), so it is off
//!   by default;
//! - a cap: no cell is raised above the graph's conservative bound, which is exact for
//!   VDB inputs; and a snap: a cell whose raised value comes within a factor `snap` of its
//!   cap goes straight to the cap, since a bound that close to what lookups see is nearly
//!   tight, and the peaks that lookups rarely reach are then bounded too.

use std::sync::atomic::{AtomicU32, Ordering};

/// Learning lookups, all below a cell's guess, that settle it (counted as its probes in a
/// pass times the passes so far, and at least a sixteenth of them in that pass; see the
/// notes): where density fills a twentieth of a cell, 64 random probes miss it with
/// probability 4%.
pub const SETTLE_PROBES: u32 = 64;

/// The value of a settled cell whose learning starts at `initial`: the float just above it.
pub fn settled(initial: f32) -> f32 {
    initial.next_up()
}

/// How an exceeded cell is raised from its observed maximum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// `observed + margin` (the prototype's rule, margin 0.2).
    Margin(f32),
    /// `observed * (1 + eps)`.
    Relative(f32),
}

impl Rule {
    pub fn raise(self, observed: f32) -> f32 {
        match self {
            Rule::Margin(m) => observed + m,
            Rule::Relative(eps) => observed * (1.0 + eps),
        }
    }
}

pub struct Learner {
    pub rule: Rule,
    /// The probability of a learning lookup in a traversed cell whose majorant is still at
    /// most `initial`.
    pub learn_rate: f32,
    pub initial: f32,
    pub grow: bool,
    pub snap: f32,
    /// Per cell: 0 if no lookup landed there this pass, else `1 + max sigma_t bits` (the bit
    /// patterns of non-negative floats order like the floats).
    observed: Vec<AtomicU32>,
    /// Per cell: the learning lookups of this pass.
    probes: Vec<AtomicU32>,
    /// Per cell: the highest value learning may set.
    cap: Vec<f32>,
}

/// What one update did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Update {
    pub visited: u64,
    pub raised: u64,
}

impl Learner {
    pub fn new(
        rule: Rule,
        learn_rate: f32,
        initial: f32,
        grow: bool,
        snap: f32,
        cap: Vec<f32>,
    ) -> Learner {
        Learner {
            rule,
            learn_rate,
            initial,
            grow,
            snap,
            observed: (0..cap.len()).map(|_| AtomicU32::new(0)).collect(),
            probes: (0..cap.len()).map(|_| AtomicU32::new(0)).collect(),
            cap,
        }
    }

    #[inline]
    pub fn record(&self, cell: u32, sigma: f32) {
        let slot = &self.observed[cell as usize];
        let bits = sigma.max(0.0).to_bits() + 1;
        // Most lookups are below the maximum so far: read before the atomic write.
        if bits > slot.load(Ordering::Relaxed) {
            slot.fetch_max(bits, Ordering::Relaxed);
        }
    }

    /// Whether a traversed cell of majorant `maj` is still a guess to probe: at most
    /// `initial` (so not settled), below its cap.
    #[inline]
    pub fn is_guess(&self, cell: u32, maj: f32) -> bool {
        self.learn_rate > 0.0 && maj <= self.initial && maj < self.cap[cell as usize]
    }

    /// Records a learning lookup of `cell` (before its `record`).
    #[inline]
    pub fn probed(&self, cell: u32) {
        self.probes[cell as usize].fetch_add(1, Ordering::Relaxed);
    }

    /// The highest value each cell may learn.
    pub fn caps(&self) -> &[f32] {
        &self.cap
    }

    /// The observed maximum of each cell this pass (`None`: not visited).
    pub fn observed(&self) -> Vec<Option<f32>> {
        self.observed
            .iter()
            .map(|o| o.load(Ordering::Relaxed).checked_sub(1).map(f32::from_bits))
            .collect()
    }

    /// Raises the cells of `values` (a grid of resolution `res`) that were exceeded, settles
    /// the guesses probed enough, and clears the observations for the next pass; `passes`:
    /// the passes rendered so far, of which the observations cover the last `covered`.
    pub fn update(
        &mut self,
        values: &mut [f32],
        res: glam::UVec3,
        passes: u32,
        covered: u32,
    ) -> Update {
        let covered = covered.max(1) as u64;
        let observed = self.observed();
        let mut u = Update::default();
        // Guesses probed enough and not exceeded are settled (after the raises).
        let settle: Vec<usize> = (0..values.len())
            .filter(|&c| {
                let probes = self.probes[c].swap(0, Ordering::Relaxed) as u64;
                probes * passes as u64 >= SETTLE_PROBES as u64 * covered
                    && probes * 16 >= SETTLE_PROBES as u64 * covered
                    && self.is_guess(c as u32, values[c])
                    && observed[c].is_none_or(|o| o <= values[c])
                    && settled(self.initial) <= self.cap[c]
            })
            .collect();
        let raised: Vec<(usize, f32)> = observed
            .iter()
            .enumerate()
            .filter_map(|(c, o)| o.filter(|o| *o > values[c]).map(|o| (c, o)))
            .collect();
        u.visited = observed.iter().filter(|o| o.is_some()).count() as u64;
        for &(c, o) in &raised {
            let mut v = self.rule.raise(o).max(self.initial).min(self.cap[c]);
            if v >= self.snap * self.cap[c] {
                v = self.cap[c];
            }
            let v = v.max(values[c]);
            u.raised += (v > values[c]) as u64;
            values[c] = v;
        }
        if self.grow {
            let r = res.as_ivec3();
            for &(c, o) in &raised {
                let c = c as i32;
                let p = glam::IVec3::new(c % r.x, (c / r.x) % r.y, c / (r.x * r.y));
                for n in 0..27 {
                    let q = p + glam::IVec3::new(n % 3 - 1, (n / 3) % 3 - 1, n / 9 - 1);
                    if q.cmpge(glam::IVec3::ZERO).all() && q.cmplt(r).all() {
                        let i = ((q.z * r.y + q.y) * r.x + q.x) as usize;
                        values[i] = values[i].max(o.min(self.cap[i]));
                    }
                }
            }
        }
        for &c in &settle {
            // Unless growth raised it meanwhile.
            if values[c] <= self.initial {
                values[c] = settled(self.initial);
            }
        }
        for o in &self.observed {
            o.store(0, Ordering::Relaxed);
        }
        u
    }
}
