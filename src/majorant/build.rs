//! Building a majorant from its spec: every kind and source, the learned grid's pilot, and
//! the reference the statistics compare with.

use super::Majorant;
use super::grid::{self, CellGrid};
use super::learn::{Learner, Rule};
use super::spec::{
    BakeSpec, FixedSpec, GlobalSpec, GridSpec, Kind, LearnSpec, MAX_RESOLUTION, MajorantSpec,
    Reference, ResolutionSpec, RuleKind, Source,
};
use crate::bbox::Aabb;
use crate::check::check;
use crate::field::vdb::Lattice;
use crate::medium::Medium;
use crate::rng::Rng;
use anyhow::{Result, bail};
use glam::{UVec3, Vec3};
use std::time::Instant;

fn resolution(spec: &GridSpec, medium: &Medium) -> Result<UVec3> {
    let extent = medium.bounds.max - medium.bounds.min;
    let res = match spec.resolution {
        Some(ResolutionSpec::Longest(n)) => grid::along_longest(extent, n),
        Some(ResolutionSpec::Axes(a)) => UVec3::from(a),
        None => grid::default_resolution(extent, medium.field.finest_voxel()),
    };
    check(
        res.min_element() >= 1 && res.max_element() <= MAX_RESOLUTION,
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
fn bound_grid(medium: &Medium, res: UVec3) -> Result<CellGrid> {
    CellGrid::try_from_fn(medium.bounds, res, |b| Ok(medium.sigma_t_range(&b)?.hi))
}

/// Per-cell maxima of the density baked at voxel size `h`, over the voxels whose trilinear
/// stencil reaches the cell (the cell widened by one voxel; under motion blur, first by the
/// motion's reach: the still bake's maxima there bound the blurred bake in the cell).
fn bake_grid(medium: &Medium, res: UVec3, h: f32) -> CellGrid {
    CellGrid::from_fn(
        medium.bounds,
        res,
        || medium.eval(),
        |eval, _, b| {
            let b = medium.blurred(&b);
            let lo = (b.min / h).floor().as_ivec3() - 1;
            let values = eval.lattice(lo, (b.max / h).ceil().as_ivec3() + 1, h);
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
fn lattice_grid(medium: &Medium, res: UVec3) -> Result<CellGrid> {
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
    Ok(CellGrid::from_fn(
        medium.bounds,
        res,
        || medium.eval(),
        |eval, _, b| {
            lattice
                .points(&medium.blurred(&b))
                .into_iter()
                .map(|p| eval.sigma_t(p))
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
/// Majorant grids of more cells than this are refused before they are allocated.
pub(super) const MAX_CELLS: u64 = 1 << 26;
/// The most lattice points a cell gathers at once (the bake source and the lattice reference).
const MAX_POINTS_PER_CELL: usize = 1 << 18;
/// The most lookups the statistics' lattice reference may take in all (about 3 s here).
const REFERENCE_LOOKUPS: f64 = (1u64 << 25) as f64;

/// What a builder makes: the grid, its label, and a learner for learned grids.
type Built = (CellGrid, String, Option<Learner>);

fn global(spec: &GlobalSpec, medium: &Medium) -> Result<Built> {
    let v = match spec.value {
        Some(v) => v,
        None => medium.sigma_t_range(&medium.bounds)?.hi,
    };
    Ok((
        CellGrid::constant(medium.bounds, UVec3::ONE, v),
        format!("global {v}"),
        None,
    ))
}

/// The bake source: per-cell maxima of the density baked at `voxel_size`. For a pure VDB
/// medium the bake at its own voxel size is the grid itself, whose exact majorant per cell is
/// its tree's range there, at any transform (a lattice of ours would miss the voxels of a
/// translated or rotated grid): that is what it takes.
fn bake(spec: &BakeSpec, medium: &Medium, res: UVec3) -> Result<(CellGrid, String)> {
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
            CellGrid::from_fn(
                medium.bounds,
                res,
                || medium.eval(),
                |eval, cell, b| {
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
                                eval.set_time(m.shutter.time(rng.next_f32()));
                            }
                            eval.sigma_t(p)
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
fn fixed(spec: &FixedSpec, medium: &Medium, res: UVec3) -> Result<CellGrid> {
    let mut g = CellGrid::constant(medium.bounds, res, spec.initial);
    for (v, c) in g.values.iter_mut().zip(caps(spec.cap, medium, res)?) {
        *v = v.min(c);
    }
    Ok(g)
}

/// A learned grid from its pilot, its learner, and how it started.
fn learned(spec: &LearnSpec, medium: &Medium, res: UVec3) -> Result<(CellGrid, Learner, String)> {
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
    let mut g = CellGrid::constant(medium.bounds, res, spec.initial);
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
                CellGrid::constant(Aabb::new(Vec3::ZERO, Vec3::ONE), UVec3::ONE, 0.0),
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
}
