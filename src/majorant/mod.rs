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
pub mod grid;
pub mod learn;
pub mod spec;

use crate::bbox::Aabb;
use crate::check::check;
use crate::field::vdb::Lattice;
use crate::medium::Medium;
use crate::rng::Rng;
use crate::tracking::Segment;
use anyhow::{Context, Result, bail};
use glam::{UVec3, Vec3};
use grid::{Dda, MajorantGrid};
use learn::{Learner, Rule};
use spec::{
    BakeSpec, FixedSpec, GlobalSpec, GridSpec, Kind, LearnSpec, MajorantSpec, Reference,
    ResolutionSpec, RuleKind, Source,
};
use std::path::Path;
use std::time::Instant;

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
    pub grid: MajorantGrid,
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

fn resolution(spec: &GridSpec, medium: &Medium) -> Result<UVec3> {
    let extent = medium.bounds.max - medium.bounds.min;
    let longest = |n: u32| {
        let cell = extent.max_element() / n as f32;
        (extent / cell).ceil().max(Vec3::ONE).as_uvec3()
    };
    let res = match spec.resolution {
        Some(ResolutionSpec::Longest(n)) => longest(n),
        Some(ResolutionSpec::Axes(a)) => UVec3::from(a),
        None => match medium.field.finest_voxel() {
            // At most 64 cells an axis: past that a cell's DDA step costs more than the
            // tighter majorant saves (README, "How fine a majorant grid").
            Some(v) => (extent / (4.0 * v).max(extent.max_element() / 64.0))
                .ceil()
                .max(Vec3::ONE)
                .as_uvec3(),
            None => longest(64),
        },
    };
    check(
        res.min_element() >= 1 && res.max_element() <= spec::MAX_CELLS_PER_AXIS,
        "render.majorant.resolution",
        "between 1 and 1024 cells per axis",
        res,
    )?;
    // A learned grid holds about 16 bytes a cell.
    check(
        res.as_u64vec3().element_product() <= MAX_CELLS,
        "render.majorant.resolution",
        "at most 67M cells in all (about 400^3)",
        res,
    )?;
    Ok(res)
}

/// Per-cell conservative bounds of sigma_t by interval arithmetic.
fn bound_grid(medium: &Medium, res: UVec3) -> Result<MajorantGrid> {
    MajorantGrid::try_from_fn(medium.bounds, res, |b| Ok(medium.sigma_t_range(&b)?.hi))
}

/// Per-cell maxima of the density baked at voxel size `h`, over the voxels whose trilinear
/// stencil reaches the cell (the cell widened by one voxel; under motion blur, first by the
/// motion's reach: the still bake's maxima there bound the blurred bake in the cell).
fn bake_grid(medium: &Medium, res: UVec3, h: f32) -> MajorantGrid {
    MajorantGrid::from_fn(
        medium.bounds,
        res,
        || medium.sampler(),
        |sampler, _, b| {
            let b = medium.blurred(&b);
            let lo = (b.min / h).floor().as_ivec3() - 1;
            let values = sampler.lattice(lo, (b.max / h).ceil().as_ivec3() + 1, h);
            values.into_iter().fold(0.0f32, f32::max)
        },
    )
}

/// The points at which a cell's density is taken for its exact majorant: the tensor grid of
/// the cell's faces and the lattice planes inside it. On a VDB input's own voxel lattice, its
/// trilinear field is trilinear between the planes, so its supremum over the cell is the
/// maximum at these points; for a graph the maximum there is a lower bound of the supremum
/// (the noise between the points is not seen). Without an axis-aligned VDB input, the lattice
/// of the default bake.
fn maxima_lattice(medium: &Medium) -> Lattice {
    medium.field.voxel_lattice().unwrap_or(Lattice {
        origin: Vec3::ZERO,
        spacing: Vec3::splat(medium.field.bake_voxel()),
    })
}

/// Per cell, the maximum of sigma_t at the maxima lattice's points (see `maxima_lattice`): the
/// exact majorant of a pure VDB medium on an axis-aligned grid, a near one for graphs. A
/// rotated pure VDB takes its tree's range instead. Under motion blur the still medium's
/// maximum over the cell grown by the motion's reach: a bound of the blurred one, no longer
/// its exact value.
fn lattice_grid(medium: &Medium, res: UVec3) -> Result<MajorantGrid> {
    let lattice = maxima_lattice(medium);
    let cell = blurred_cell(medium, res);
    let rotated = medium.field.is_pure_vdb() && medium.field.voxel_lattice().is_none();
    // Cells far coarser than the lattice (a global majorant), or a grid whose declared
    // voxels outnumber what statistics are worth (a huge active tile), would gather too many
    // points: the bound stands in, an upper bound of the exact value.
    let points = lattice.points_per_box(cell);
    let total = points as f64 * res.as_dvec3().element_product();
    if rotated || points > MAX_POINTS_PER_CELL || total > REFERENCE_LOOKUPS {
        return bound_grid(medium, res);
    }
    Ok(MajorantGrid::from_fn(
        medium.bounds,
        res,
        || medium.sampler(),
        |sampler, _, b| {
            lattice
                .points(&medium.blurred(&b))
                .into_iter()
                .map(|p| sampler.sigma_t(p))
                .fold(0.0f32, f32::max)
        },
    ))
}

/// The size of a cell of a grid of `res` cells over the medium, grown by the motion's global
/// reach on every side (at least what the still medium is read over for it).
fn blurred_cell(medium: &Medium, res: UVec3) -> Vec3 {
    let cell = (medium.bounds.max - medium.bounds.min) / res.as_vec3();
    cell + 2.0 * medium.motion.as_ref().map_or(Vec3::ZERO, |m| m.reach)
}

/// A majorant whose tracking would take more steps than this across a cell is refused.
const MAX_STEPS_PER_CELL: f32 = 1e7;
/// Majorant grids of more cells than this are refused before they are allocated.
const MAX_CELLS: u64 = 1 << 26;
/// The most lattice points a cell gathers at once (the bake source and the lattice reference).
const MAX_POINTS_PER_CELL: usize = 1 << 18;
/// The most lookups the statistics' lattice reference may take in all (about 3 s here).
const REFERENCE_LOOKUPS: f64 = (1u64 << 25) as f64;

/// What a builder makes: the grid, its label, and a learner for learned grids.
type Built = (MajorantGrid, String, Option<Learner>);

fn global(spec: &GlobalSpec, medium: &Medium) -> Result<Built> {
    let v = match spec.value {
        Some(v) => v,
        None => medium.sigma_t_range(&medium.bounds)?.hi,
    };
    Ok((
        MajorantGrid::constant(medium.bounds, UVec3::ONE, v),
        format!("global {v}"),
        None,
    ))
}

/// The bake source: per-cell maxima of the density baked at `voxel_size`. For a pure VDB
/// medium the bake at its own voxel size is the grid itself, whose exact majorant per cell is
/// its tree's range there, at any transform (a lattice of ours would miss the voxels of a
/// translated or rotated grid): that is what it takes.
fn bake(spec: &BakeSpec, medium: &Medium, res: UVec3) -> Result<(MajorantGrid, String)> {
    if medium.field.is_pure_vdb() && spec.voxel_size.is_none() {
        return Ok((bound_grid(medium, res)?, "bake (the tree's range)".into()));
    }
    let extent = (medium.bounds.max - medium.bounds.min).max_element();
    let h = spec.voxel_size.unwrap_or(medium.field.bake_voxel());
    check(
        h.is_finite() && extent / h < 4096.0,
        "render.majorant.voxel_size",
        "at most 4096 voxels across the medium",
        h,
    )?;
    // Each cell evaluates its widened lattice at once.
    let cell = blurred_cell(medium, res);
    let per_cell = (cell / h + 3.0).ceil().as_dvec3().element_product();
    check(
        per_cell <= MAX_POINTS_PER_CELL as f64,
        "render.majorant.voxel_size",
        "at least 1/64 of a majorant cell (at most 262144 lattice points per cell)",
        h,
    )?;
    Ok((bake_grid(medium, res, h), format!("bake at voxel size {h}")))
}

/// How the pilot looks at each cell before the first pass.
enum Pilot {
    /// None: every cell starts at `initial` (the paper's cold start).
    Cold,
    /// A pure VDB medium: its tree's range (exact, nothing left to learn).
    Tree,
    /// The exact lattice's points of each cell (see `maxima_lattice`).
    Lattice(Lattice),
    /// This many lookups at random points of each cell.
    Random(u32),
}

/// The pilot's budget of lookups over the whole grid, where `pilot` is not given.
const PILOT_LOOKUPS: usize = 1 << 22;

impl Pilot {
    /// `pilot` lookups at random points if given; else the tree for a pure VDB medium, the
    /// lattice of an axis-aligned VDB input if that fits the budget, or random points, 64 per
    /// cell or as many as the budget allows (at least 4).
    fn choose(spec: &LearnSpec, medium: &Medium, cap: &[f32], cell: Vec3) -> Pilot {
        let cells = cap.iter().filter(|c| **c > 0.0).count().max(1);
        match spec.pilot {
            Some(0) => Pilot::Cold,
            Some(n) => Pilot::Random(n),
            // Under motion the caps are bounds over grown cells: the pilot looks instead.
            None if medium.field.is_pure_vdb() && spec.cap && medium.motion.is_none() => {
                Pilot::Tree
            }
            None => match medium.field.voxel_lattice() {
                Some(l) if l.points_per_box(cell) * cells <= PILOT_LOOKUPS => Pilot::Lattice(l),
                _ => Pilot::Random((PILOT_LOOKUPS / cells).clamp(4, 64) as u32),
            },
        }
    }

    fn describe(&self, initial: f32) -> String {
        match self {
            Pilot::Cold => format!("{initial}"),
            Pilot::Tree => "the tree's range".into(),
            Pilot::Lattice(l) => format!("a pilot at the voxel lattice {}", l.spacing),
            Pilot::Random(n) => format!("a pilot of {n} lookups per cell"),
        }
    }
}

/// The learned grid's start, from the pilot: per cell whose cap is not 0, the maximum the
/// pilot found, raised by the rule and capped, or `initial` where it found 0 (a cell at 0
/// would never learn). Random points come from each cell's own seeded stream.
fn start(
    pilot: &Pilot,
    spec: &LearnSpec,
    medium: &Medium,
    rule: Rule,
    cap: &[f32],
    res: UVec3,
) -> Vec<f32> {
    let found = match pilot {
        Pilot::Tree => return cap.to_vec(),
        Pilot::Cold => vec![0.0; cap.len()],
        Pilot::Lattice(_) | Pilot::Random(_) => {
            MajorantGrid::from_fn(
                medium.bounds,
                res,
                || medium.sampler(),
                |sampler, cell, b| {
                    if cap[cell as usize] == 0.0 {
                        return 0.0;
                    }
                    let mut rng = Rng::new(0x70696c6f74, cell as u64);
                    let points = match pilot {
                        Pilot::Lattice(l) => l.points(&b),
                        Pilot::Random(n) => (0..*n).map(|_| rng.in_box(b.min, b.max)).collect(),
                        Pilot::Tree | Pilot::Cold => Vec::new(),
                    };
                    // Under motion blur each lookup at a time of its own: the pilot sees the
                    // blurred medium, as the passes do.
                    points
                        .into_iter()
                        .map(|p| {
                            if let Some(m) = &medium.motion {
                                sampler.set_time(m.shutter.time(rng.next_f32()));
                            }
                            sampler.sigma_t(p)
                        })
                        .fold(0.0f32, f32::max)
                },
            )
            .values
        }
    };
    found
        .iter()
        .zip(cap)
        .map(|(p, c)| {
            // No learned cell starts below `initial`: one that did would learn its way up
            // by 10% a pass, probed on every pass (see `learn`'s settled guesses).
            let v = if *p > 0.0 {
                rule.raise(*p).max(spec.initial)
            } else {
                spec.initial
            };
            v.min(*c)
        })
        .collect()
}

/// The highest value each cell may take: the bound (`cap`), or no limit.
fn caps(cap: bool, medium: &Medium, res: UVec3) -> Result<Vec<f32>> {
    Ok(if cap {
        bound_grid(medium, res)?.values
    } else {
        vec![f32::INFINITY; (res.x * res.y * res.z) as usize]
    })
}

/// `initial` everywhere, except where the bound is 0 (provably empty: skipped).
fn fixed(spec: &FixedSpec, medium: &Medium, res: UVec3) -> Result<MajorantGrid> {
    let mut g = MajorantGrid::constant(medium.bounds, res, spec.initial);
    for (v, c) in g.values.iter_mut().zip(caps(spec.cap, medium, res)?) {
        *v = v.min(c);
    }
    Ok(g)
}

/// A learned grid from its pilot, its learner, and how it started.
fn learned(
    spec: &LearnSpec,
    medium: &Medium,
    res: UVec3,
) -> Result<(MajorantGrid, Learner, String)> {
    let cap = caps(spec.cap, medium, res)?;
    let rule = match spec.rule {
        RuleKind::Relative => Rule::Relative(spec.eps),
        RuleKind::Margin => Rule::Margin(spec.margin),
    };
    let snap = spec.snap.unwrap_or(if medium.field.is_pure_vdb() {
        0.25
    } else {
        1.0
    });
    let mut g = MajorantGrid::constant(medium.bounds, res, spec.initial);
    let cell = g.cell_box(0);
    let pilot = Pilot::choose(spec, medium, &cap, cell.max - cell.min);
    g.values = start(&pilot, spec, medium, rule, &cap, res);
    let learner = Learner::new(rule, spec.learn_rate, spec.initial, spec.grow, snap, cap);
    Ok((g, learner, pilot.describe(spec.initial)))
}

impl Majorant {
    pub fn new(spec: &MajorantSpec, medium: &Medium) -> Result<Majorant> {
        spec.validate()?;
        let start = Instant::now();
        let empty = medium.bounds.is_empty();
        let (grid, label, learner): Built = match &spec.kind {
            _ if empty => (
                MajorantGrid::constant(Aabb::new(Vec3::ZERO, Vec3::ONE), UVec3::ONE, 0.0),
                "empty medium".into(),
                None,
            ),
            Kind::Global(g) => global(g, medium)?,
            Kind::Grid(g) => {
                let res = resolution(g, medium)?;
                let label = |what: &str| format!("grid {}x{}x{} {what}", res.x, res.y, res.z);
                match &g.source {
                    Source::Bound => (bound_grid(medium, res)?, label("bound"), None),
                    Source::Bake(b) => {
                        let (g, what) = bake(b, medium, res)?;
                        (g, label(&what), None)
                    }
                    Source::Fixed(f) => (
                        fixed(f, medium, res)?,
                        label(&format!("fixed {}", f.initial)),
                        None,
                    ),
                    Source::Progressive(p) => {
                        let (g, l, from) = learned(p, medium, res)?;
                        let what = format!(
                            "progressive from {from} ({:?}, learn rate {}, grow {}, snap {})",
                            l.rule, p.learn_rate, p.grow, l.snap
                        );
                        (g, label(&what), Some(l))
                    }
                }
            }
        };
        let mut m = Majorant {
            grid,
            learner,
            reference: None,
            label,
            build_seconds: 0.0,
            bounds_voxels: false,
        };
        if let Some(path) = &spec.load {
            m.load(path)?;
        }
        // Under `auto`, a pure VDB medium gets its lattice reference only where the majorant can
        // fall short of it: one that starts at its bound (the tree's range: the default
        // progressive start, `bound`, `bake`; the global bound) bounds every cell by
        // construction, and saying so would cost a pass over the voxel lattice before the
        // first pixel (0.25 s on a 55M-voxel cloud).
        let can_fall_short = spec.load.is_some()
            || match (&m.learner, &spec.kind) {
                (Some(l), _) => m.grid.values.iter().zip(l.caps()).any(|(v, c)| v < c),
                (None, Kind::Global(g)) => g.value.is_some(),
                (None, Kind::Grid(g)) => match &g.source {
                    Source::Fixed(_) => true,
                    Source::Bake(b) => b.voxel_size.is_some(),
                    Source::Bound | Source::Progressive(_) => false,
                },
            };
        // A one-tap lookup of a negative voxel reads 0 where the trilinear one need not: the
        // graph's own range, before the medium reads negative values as 0.
        m.bounds_voxels = !empty
            && !can_fall_short
            && medium.field.is_pure_vdb()
            && medium.field.range(&medium.blurred(&medium.bounds))?.lo >= 0.0;
        m.reference = match (spec.reference, medium.field.is_pure_vdb()) {
            _ if empty => None,
            // Under motion blur no exact reference is known (`lattice_grid`).
            (Reference::Auto, true) if can_fall_short && medium.motion.is_none() => {
                Some(lattice_grid(medium, m.grid.res)?.values)
            }
            (Reference::Lattice, _) => Some(lattice_grid(medium, m.grid.res)?.values),
            (Reference::Bound, _) => Some(bound_grid(medium, m.grid.res)?.values),
            (Reference::Auto, _) | (Reference::None, _) => None,
        };
        let caps = m.learner.as_ref().map(|l| l.caps()).unwrap_or_default();
        if let Some((v, n)) = m.absurd(caps.iter().copied().filter(|c| c.is_finite())) {
            bail!(
                "the majorant reaches {v} (sigma_t), about {n:.0e} tentative collisions per cell: \
                 medium.density_scale ({}) or render.majorant.value is absurd for this medium",
                medium.density_scale
            );
        }
        m.build_seconds = start.elapsed().as_secs_f64();
        Ok(m)
    }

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

    /// The grid as bytes: `NTMAJ001`, its resolution, bounds and values (what `save` writes
    /// and partial renders carry).
    pub fn to_bytes(&self) -> Vec<u8> {
        let g = &self.grid;
        let mut bytes = b"NTMAJ001".to_vec();
        for v in g.res.to_array() {
            bytes.extend(v.to_le_bytes());
        }
        for v in g
            .bounds
            .min
            .to_array()
            .into_iter()
            .chain(g.bounds.max.to_array())
        {
            bytes.extend(v.to_le_bytes());
        }
        for v in &g.values {
            bytes.extend(v.to_le_bytes());
        }
        bytes
    }

    /// Writes the grid (to resume a render, or to start another one warm).
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes();
        crate::files::atomic::write_atomic(path, |tmp| Ok(std::fs::write(tmp, &bytes)?))
    }

    /// Replaces the values with a saved grid's (same resolution and bounds).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        crate::files::check_input(path, "a majorant grid (`nulltrack learn` writes one)")?;
        let bytes = std::fs::read(path)
            .with_context(|| format!("cannot read majorant grid {}", path.display()))?;
        self.load_bytes(&bytes, &path.display().to_string())?;
        self.label += &format!(", loaded from {}", path.display());
        Ok(())
    }

    /// Replaces the values with those of a grid's bytes (`to_bytes`); `what` names them.
    pub fn load_bytes(&mut self, bytes: &[u8], what: &str) -> Result<()> {
        let (res, bounds, mut values) = parse_grid(bytes, what)?;
        if res != self.grid.res
            || !bounds.min.abs_diff_eq(self.grid.bounds.min, 1e-5)
            || !bounds.max.abs_diff_eq(self.grid.bounds.max, 1e-5)
        {
            bail!(
                "{what}: majorant grid of resolution {res} over {:?}..{:?} does not match this scene's {} over {:?}",
                bounds.min,
                bounds.max,
                self.grid.res,
                self.grid.bounds
            );
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite() || **v < 0.0) {
            bail!("{what}: its majorant grid holds {v} (values must be finite and non-negative)");
        }
        // A learned grid never exceeds its cap (the bound): neither does a loaded one, so a
        // file of huge values costs no more than the bound.
        if let Some(l) = &self.learner {
            for (v, c) in values.iter_mut().zip(l.caps()) {
                *v = v.min(*c);
            }
        }
        if let Some((v, n)) = absurd(res, &bounds, values.iter().copied()) {
            bail!(
                "{what}: its majorant grid holds {v} (sigma_t), about {n:.0e} tentative \
                 collisions per cell: not a majorant of this scene (values must be finite, \
                 non-negative and below {MAX_STEPS_PER_CELL:.0e} steps per cell)"
            );
        }
        // Below the grid it replaces somewhere, it may no longer bound every voxel there.
        self.bounds_voxels &= values.iter().zip(&self.grid.values).all(|(v, o)| v >= o);
        self.grid.values = values;
        Ok(())
    }
}

impl Majorant {
    /// Starts a learning majorant warm from another one's grid bytes (the previous frame's,
    /// whose medium moved a little): each cell takes the previous grid's value at its centre
    /// where that is above its own start, capped by its bound. A guess, not a bound (the
    /// clamped estimator and learning take care of the rest), so it is not widened to the
    /// neighbours: that would make every cell looser. Returns how many cells it raised;
    /// nothing for a majorant that does not learn.
    pub fn warm_start(&mut self, prev: &[u8], what: &str) -> Result<u64> {
        let Some(learner) = &self.learner else {
            return Ok(0);
        };
        let (res, bounds, values) = parse_grid(prev, what)?;
        let mut old = MajorantGrid::constant(bounds, res, 0.0);
        old.values = values;
        let mut raised = 0;
        for (i, cap) in learner.caps().iter().enumerate() {
            let b = self.grid.cell_box(i as u32);
            let centre = (b.min + b.max) * 0.5;
            let warm = if old.bounds.contains(centre) {
                old.values[old.index(old.cell_of(centre)) as usize]
            } else {
                0.0
            };
            // What the previous frame settled may hold this frame's density: a guess again.
            let warm = if warm <= learn::settled(learner.initial) {
                0.0
            } else {
                warm
            };
            if warm.min(*cap) > self.grid.values[i] {
                self.grid.values[i] = warm.min(*cap);
                raised += 1;
            }
        }
        self.label += &format!(", warm-started from {what} ({raised} cells raised)");
        Ok(raised)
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

/// Fails unless `bytes` are a majorant grid whose values tracking can take (a partial's saved
/// grid, before it is merged); `what` names them.
pub fn check_grid(bytes: &[u8], what: &str) -> Result<()> {
    let (res, bounds, values) = parse_grid(bytes, what)?;
    if !bounds.min.is_finite() || !bounds.max.is_finite() {
        bail!("{what}: its majorant grid's bounds are not finite");
    }
    if let Some((v, n)) = absurd(res, &bounds, values.into_iter()) {
        bail!(
            "{what}: its majorant grid holds {v} (sigma_t), about {n:.0e} tentative collisions \
             per cell (values must be finite, non-negative and below {MAX_STEPS_PER_CELL:.0e} \
             steps per cell)"
        );
    }
    Ok(())
}

/// A grid's bytes (`Majorant::to_bytes`): resolution, bounds, values; `what` names them.
fn parse_grid(bytes: &[u8], what: &str) -> Result<(UVec3, Aabb, Vec<f32>)> {
    let header = 8 + 12 + 24;
    if bytes.len() < header
        || &bytes[..8] != b"NTMAJ001"
        || !(bytes.len() - header).is_multiple_of(4)
    {
        bail!("{what}: not a majorant grid (a file `render.majorant.save` writes)");
    }
    let words: Vec<[u8; 4]> = bytes[8..]
        .chunks(4)
        .map(|c| c.try_into().expect("4 bytes"))
        .collect();
    let res = UVec3::new(
        u32::from_le_bytes(words[0]),
        u32::from_le_bytes(words[1]),
        u32::from_le_bytes(words[2]),
    );
    let f: Vec<f32> = words[3..].iter().map(|w| f32::from_le_bytes(*w)).collect();
    if res.as_u64vec3().element_product() != (f.len() - 6) as u64 {
        bail!(
            "{what}: a majorant grid of resolution {res} should hold {} cells, it holds {}",
            res.as_u64vec3().element_product(),
            f.len() - 6
        );
    }
    let bounds = Aabb::new(Vec3::from_slice(&f[0..3]), Vec3::from_slice(&f[3..6]));
    Ok((res, bounds, f[6..].to_vec()))
}

/// The cell-wise maximum of two grids' bytes (workers' learned majorants), which must share
/// resolution and bounds; `what` names the second.
pub fn merge_grids(a: &[u8], b: &[u8], what: &str) -> Result<Vec<u8>> {
    let (ra, ba, va) = parse_grid(a, "the merged majorant")?;
    let (rb, bb, vb) = parse_grid(b, what)?;
    if ra != rb || !ba.min.abs_diff_eq(bb.min, 1e-5) || !ba.max.abs_diff_eq(bb.max, 1e-5) {
        bail!(
            "{what}: its majorant grid ({rb} cells over {bb:?}) differs from the others' ({ra} over {ba:?})"
        );
    }
    let mut out = a[..8 + 12 + 24].to_vec();
    for (x, y) in va.iter().zip(&vb) {
        out.extend(x.max(*y).to_le_bytes());
    }
    Ok(out)
}
