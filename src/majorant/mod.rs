//! Majorants: what tracking may assume bounds sigma_t, as segments along a ray
//! `(t0, t1, majorant, cell)`. Tracking walks the segments; it never sees how they were built.
//!
//! Kinds (scene `[render.majorant]`, keys documented in `spec`):
//! - `global`: one value, given, or the graph's bound over the medium (exact for a pure VDB
//!   medium: the tree's own maximum);
//! - `grid`: a uniform grid of cells over the medium's bounds, walked by DDA, from a source:
//!   `bound` (interval arithmetic per cell, down to the VDB trees' maxima), `bake` (the
//!   density baked at a voxel size, per-cell maxima widened by one voxel: the baked-grid exact
//!   majorant), `progressive` (learned while rendering, see `learn`), or `fixed` (one value
//!   everywhere, never learned: the clamped baseline). Under motion blur `bound` and `bake`
//!   read the still medium over each cell grown by how far its points move over the shutter
//!   (`Medium::blurred`): bounds of the blurred medium, the bake's no longer exact.

pub mod along;
mod build;
mod file;
pub mod grid;
pub mod learn;
pub mod spec;

pub use file::{check_grid, merge_grids};

use crate::bbox::Aabb;
use crate::tracking::Segment;
use glam::{UVec3, Vec3};
use grid::{CellGrid, Dda};
use learn::Learner;

/// The segments of one ray (an enum, so the tracking loop stays monomorphic).
pub enum Segments<'a> {
    Single(Option<Segment>),
    Dda(Dda<'a>),
}

impl Iterator for Segments<'_> {
    type Item = Segment;
    #[inline]
    fn next(&mut self) -> Option<Segment> {
        match self {
            Segments::Single(s) => s.take(),
            Segments::Dda(d) => d.next(),
        }
    }
}

pub struct Majorant {
    /// A global majorant is a grid of one cell.
    pub grid: CellGrid,
    pub learner: Option<Learner>,
    /// The exact majorant per cell, for the statistics (where one is known).
    pub reference: Option<Vec<f32>>,
    pub label: String,
    /// Time spent building it (bakes included).
    pub build_seconds: f64,
    /// Every voxel a lookup in a cell weighs is at most the cell's majorant, for every pass:
    /// the tree's range of a pure VDB medium, none of whose voxels is negative, from the
    /// start (see `Interpolation::Stochastic`, which reads one voxel where this holds).
    pub bounds_voxels: bool,
}

/// What one pass taught the majorant.
#[derive(Clone, Copy, Debug, Default)]
pub struct PassUpdate {
    pub visited: u64,
    pub raised: u64,
    /// Of the cells visited this pass, the fraction whose majorant bounded the reference.
    pub bounding: Option<f64>,
}
/// A majorant whose tracking would take more steps than this across a cell is refused.
const MAX_STEPS_PER_CELL: f32 = 1e7;

impl Majorant {
    /// A value of the grid (or of `more`) that tracking cannot take (see [`absurd`]).
    fn absurd(&self, more: impl Iterator<Item = f32>) -> Option<(f32, f32)> {
        let values = self.grid.values.iter().copied().chain(more);
        absurd(self.grid.res, &self.grid.bounds, values)
    }

    /// The segments of the ray `o + t d` between `t0` and `t1` (inside the medium's bounds).
    #[inline]
    pub fn segments(&self, o: Vec3, d: Vec3, t0: f32, t1: f32) -> Segments<'_> {
        if self.grid.len() == 1 {
            let maj = self.grid.values[0];
            return Segments::Single((maj > 0.0).then_some(Segment {
                t0,
                t1,
                maj,
                cell: 0,
            }));
        }
        Segments::Dda(self.grid.walk(o, d, t0, t1))
    }

    /// The segment of the cell holding `p` (a point inside the medium's bounds), as tracking
    /// would meet it there.
    #[inline]
    pub fn at(&self, p: Vec3) -> Segment {
        let cell = self.grid.index(self.grid.cell_of(p));
        Segment {
            t0: 0.0,
            t1: 0.0,
            maj: self.grid.values[cell as usize],
            cell,
        }
    }

    /// Between passes: compares with the reference, raises exceeded cells and settles
    /// guesses (`learn`); `passes`: the passes rendered so far, of which the observations
    /// cover the last `covered` (1, or a frozen render's whole range).
    pub fn end_pass(&mut self, passes: u32, covered: u32) -> PassUpdate {
        let Some(learner) = &mut self.learner else {
            return PassUpdate::default();
        };
        let observed = learner.observed();
        let bounding = self.reference.as_ref().map(|r| {
            let visited: Vec<usize> = (0..observed.len())
                .filter(|c| observed[*c].is_some())
                .collect();
            let ok = visited
                .iter()
                .filter(|c| self.grid.values[**c] >= r[**c])
                .count();
            ok as f64 / visited.len().max(1) as f64
        });
        let u = learner.update(&mut self.grid.values, self.grid.res, passes, covered);
        PassUpdate {
            visited: u.visited,
            raised: u.raised,
            bounding,
        }
    }
}

/// A value that is not finite, negative, or so large that tracking would take about
/// `majorant * length` steps across a cell of a grid of `res` cells over `bounds` past 1e7
/// (a hang), with those steps.
fn absurd(res: UVec3, bounds: &Aabb, mut values: impl Iterator<Item = f32>) -> Option<(f32, f32)> {
    let diagonal = (bounds.max - bounds.min).length() / res.as_vec3().length().max(1.0);
    values
        .find(|v| !v.is_finite() || *v < 0.0 || *v * diagonal > MAX_STEPS_PER_CELL)
        .map(|v| (v, v * diagonal))
}
