//! The density graph: VDB grids, fractal noise, arithmetic, shapes and warps combined into
//! one scalar field, compiled from its scene description into a flat list of nodes (inputs
//! before the nodes that read them) and evaluated on the fly at every density lookup.
//!
//! Each node answers three questions (`Node`): its value at a point, the box outside of
//! which it is zero (its support), and a conservative range of its values over any box
//! (interval arithmetic down to the VDB trees' own min/max). Each family of kinds keeps its
//! scene keys, checks and those three answers side by side in its own file: [`vdb`],
//! [`arith`] (constants, folds, maps), [`noise`] (over [`perlin`], the gradient noise),
//! [`shapes`], [`warp`] (warp, transform); [`spec`] is the registry of kinds and [`compile`]
//! builds the node list.

pub mod arith;
pub mod bake;
pub mod compile;
pub mod input;
pub mod noise;
pub mod perlin;
pub mod shapes;
pub mod spec;
pub mod vdb;
pub mod warp;

use crate::bbox::{Aabb, Interval};
use crate::rng::{mix, unit3};
use crate::vdb::{Sampler, ScalarGrid};
use anyhow::{Context, Result, bail};
use glam::Vec3;

/// What every compiled node answers. Composite nodes reach their inputs through the field
/// (`support_of`, `range_of`) and the evaluator (`node`).
pub(crate) trait Node {
    /// The nodes this one reads.
    fn inputs(&self) -> Vec<usize> {
        Vec::new()
    }
    /// The box outside of which the value is zero.
    fn support(&self, field: &Field) -> Aabb;
    /// The value at `p`: the hot path (no allocation).
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32;
    /// A conservative range of the value over `b`.
    fn range(&self, field: &Field, b: &Aabb) -> Result<Interval>;
}

/// The compiled kinds (enum dispatch: the hot path stays monomorphic).
#[derive(Clone, Debug)]
pub(crate) enum Op {
    Vdb(vdb::VdbNode),
    Constant(arith::Constant),
    Noise(noise::NoiseNode),
    Fold(arith::Fold),
    Map(arith::Map),
    Shape(shapes::ShapeNode),
    Warp(warp::Warp),
    Transform(warp::Transform),
}

/// `$body` with `$n` bound to the node inside `$op`, whatever its kind.
macro_rules! with_node {
    ($op:expr, $n:ident => $body:expr) => {
        match $op {
            Op::Vdb($n) => $body,
            Op::Constant($n) => $body,
            Op::Noise($n) => $body,
            Op::Fold($n) => $body,
            Op::Map($n) => $body,
            Op::Shape($n) => $body,
            Op::Warp($n) => $body,
            Op::Transform($n) => $body,
        }
    };
}

fn node_support(field: &Field, op: &Op) -> Aabb {
    with_node!(op, n => n.support(field))
}

#[derive(Clone, Debug)]
struct NodeEntry {
    name: String,
    op: Op,
    support: Aabb,
    /// Read by more than one parent or output: a lookup evaluates it once (the evaluator
    /// keeps its value at the last point).
    shared: bool,
}

/// A compiled density graph, shared (read-only) by every thread.
pub struct Field {
    nodes: Vec<NodeEntry>,
    /// The density's node, then the other outputs' (`compile_with`).
    outputs: Vec<usize>,
    grids: Vec<ScalarGrid>,
    /// The finest voxel size among the VDB inputs, if any.
    finest_voxel: Option<f32>,
    /// Warp displacements read by more than one warp node (`Warp::shared`).
    displacements: usize,
}

/// One thread's evaluator: the field plus a sampler per grid, and the last point and value
/// of each shared node and shared warp displacement (a lookup of several outputs, the
/// density's and the emission's, at one point evaluates what they share once).
pub struct FieldEval<'a> {
    field: &'a Field,
    samplers: Vec<Sampler>,
    memo: Vec<(Vec3, f32)>,
    displacements: Vec<(Vec3, Vec3)>,
    /// While set, each grid lookup reads one voxel of its trilinear stencil, picked with its
    /// weight by the next word of this hash chain (see [`FieldEval::one_tap`]).
    picks: Option<u64>,
}

/// Fails with a message naming the node and key, unless `ok`.
pub(crate) fn check(
    ok: bool,
    node: &str,
    key: &str,
    expected: &str,
    got: impl std::fmt::Display,
) -> Result<()> {
    if !ok {
        bail!("density node '{node}': key '{key}' must be {expected} (got {got})");
    }
    Ok(())
}

pub(crate) fn finite(node: &str, key: &str, values: &[f32]) -> Result<()> {
    for v in values {
        check(v.is_finite(), node, key, "finite", v)?;
    }
    Ok(())
}

impl Field {
    fn output(&self) -> usize {
        self.outputs[0]
    }

    fn inputs_of(&self, i: usize) -> Vec<usize> {
        with_node!(&self.nodes[i].op, n => n.inputs())
    }

    pub(crate) fn support_of(&self, i: usize) -> Aabb {
        self.nodes[i].support
    }

    pub(crate) fn grid(&self, slot: usize) -> &ScalarGrid {
        &self.grids[slot]
    }

    /// How its grids hold their values, for a render's first line: "grids at half
    /// precision", or "grids at half precision (2), full (1)"; empty without grids.
    pub fn precisions(&self) -> String {
        use crate::vdb::Precision;
        let counts: Vec<(Precision, usize)> = [Precision::Full, Precision::Half, Precision::Fp8]
            .into_iter()
            .map(|p| (p, self.grids.iter().filter(|g| g.precision() == p).count()))
            .filter(|(_, n)| *n > 0)
            .collect();
        match counts.as_slice() {
            [] => String::new(),
            [(p, _)] => format!("grids at {} precision", p.as_str()),
            [(p, n), rest @ ..] => {
                let rest: Vec<String> = (rest.iter())
                    .map(|(p, n)| format!("{} ({n})", p.as_str()))
                    .collect();
                format!(
                    "grids at {} precision ({n}), {}",
                    p.as_str(),
                    rest.join(", ")
                )
            }
        }
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// What a lookup of all outputs at one point evaluates once: the nodes read by more
    /// than one parent or output, and the warp displacements more than one warp reads.
    pub fn shared(&self) -> (usize, usize) {
        let nodes = self.nodes.iter().filter(|n| n.shared).count();
        (nodes, self.displacements)
    }

    /// The box outside of which the density is zero.
    pub fn support(&self) -> Aabb {
        self.support_of(self.output())
    }

    /// The finest voxel size (in scene units) among the VDB inputs, if there are any.
    pub fn finest_voxel(&self) -> Option<f32> {
        self.finest_voxel
    }

    /// The voxel size a bake uses unless told otherwise: the finest VDB input's, else 1/256
    /// of the support's longest side. The one definition of that policy.
    pub fn bake_voxel(&self) -> f32 {
        let s = self.support();
        self.finest_voxel
            .unwrap_or((s.max - s.min).max_element() / 256.0)
    }

    /// The voxel lattice of the finest axis-aligned VDB input.
    pub fn voxel_lattice(&self) -> Option<vdb::Lattice> {
        self.nodes
            .iter()
            .filter_map(|n| match &n.op {
                Op::Vdb(v) => v.lattice,
                _ => None,
            })
            .min_by(|a, b| a.spacing.min_element().total_cmp(&b.spacing.min_element()))
    }

    /// The shortest wavelength of the noise the density reads (a noise's or a warp's finest
    /// octave, in scene units: a transform above it scales it), if it reads any noise: the
    /// detail a bake must resolve, at two voxels per wavelength.
    pub fn finest_wavelength(&self) -> Option<f32> {
        self.finest_below(self.output())
    }

    fn finest_below(&self, i: usize) -> Option<f32> {
        let (own, stretch) = match &self.nodes[i].op {
            Op::Noise(n) => (Some(n.0.finest_wavelength()), 1.0),
            Op::Warp(w) => (Some(w.finest_wavelength()), 1.0),
            Op::Transform(t) => (None, t.smallest_scale()),
            _ => (None, 1.0),
        };
        let inputs = self
            .inputs_of(i)
            .into_iter()
            .filter_map(|j| self.finest_below(j));
        inputs.map(|w| w * stretch).chain(own).reduce(f32::min)
    }

    /// Whether the density is one VDB grid, read as is (its tree maxima are exact majorants).
    pub fn is_pure_vdb(&self) -> bool {
        matches!(self.nodes[self.output()].op, Op::Vdb(_))
    }

    pub fn evaluator(&self) -> FieldEval<'_> {
        FieldEval {
            field: self,
            samplers: self.grids.iter().map(ScalarGrid::sampler).collect(),
            // NaN points: no point equals them, so the first lookup computes.
            memo: vec![(Vec3::NAN, 0.0); self.nodes.len()],
            displacements: vec![(Vec3::NAN, Vec3::ZERO); self.displacements],
            picks: None,
        }
    }

    /// A conservative range of the density over a box.
    pub fn range(&self, b: &Aabb) -> Result<Interval> {
        self.range_of(self.output(), b)
    }

    /// The box outside of which output `k` is zero.
    pub fn output_support(&self, k: usize) -> Aabb {
        self.support_of(self.outputs[k])
    }

    /// A conservative range of output `k` (0: the density; see `Field::compile_with`) over
    /// a box.
    pub fn output_range(&self, k: usize, b: &Aabb) -> Result<Interval> {
        self.range_of(self.outputs[k], b)
    }

    pub(crate) fn range_of(&self, i: usize, b: &Aabb) -> Result<Interval> {
        let node = &self.nodes[i];
        if !b.overlaps(&node.support) {
            return Ok(Interval::point(0.0));
        }
        with_node!(&node.op, n => n.range(self, b))
            .with_context(|| format!("density node '{}'", node.name))
    }
}

impl FieldEval<'_> {
    /// The density at `p`.
    #[inline]
    pub fn eval(&mut self, p: Vec3) -> f32 {
        self.node(self.field.output(), p)
    }

    /// The value of output `k` at `p` (0: the density; see `Field::compile_with`).
    #[inline]
    pub fn output(&mut self, k: usize, p: Vec3) -> f32 {
        self.node(self.field.outputs[k], p)
    }

    /// The value of node `i` at `p`.
    pub(crate) fn node(&mut self, i: usize, p: Vec3) -> f32 {
        let field = self.field;
        let entry = &field.nodes[i];
        // One-tap lookups pick voxels at random: they neither read nor keep values.
        if !entry.shared || self.picks.is_some() {
            return with_node!(&entry.op, n => n.eval(self, p));
        }
        // Points compare as floats: 0 and -0 alike (no node tells them apart); a NaN point
        // never matches, nor does the NaN a fresh evaluator starts with.
        if self.memo[i].0 == p {
            return self.memo[i].1;
        }
        let v = with_node!(&entry.op, n => n.eval(self, p));
        self.memo[i] = (p, v);
        v
    }

    /// Shared warp displacement `k`'s value at `p`: `f(p)`, computed once per point.
    #[inline]
    pub(crate) fn displacement(&mut self, k: usize, p: Vec3, f: impl FnOnce(Vec3) -> Vec3) -> Vec3 {
        if self.displacements[k].0 != p {
            self.displacements[k] = (p, f(p));
        }
        self.displacements[k].1
    }

    /// Runs `f` with one-tap grid lookups: every grid `f` reads reads one voxel of the 8 its
    /// trilinear lookup weighs, picked with its weight, independently per lookup (Cycles 5's
    /// stochastic filtering). A lookup's expectation is unchanged; a non-linear function of
    /// lookups becomes the weighted average of that function over the voxels. The picks come
    /// from a hash chain seeded by `p`'s bits and `stream`, so a render stays the same for any
    /// number of threads, and lookups of different purposes at one point (the density's and
    /// the emission's, on grids of one lattice) pick independently.
    #[inline]
    pub fn one_tap<T>(&mut self, p: Vec3, stream: u64, f: impl FnOnce(&mut Self) -> T) -> T {
        let xy = (p.x.to_bits() as u64) << 32 | p.y.to_bits() as u64;
        self.picks = Some(mix(mix(xy ^ stream) ^ p.z.to_bits() as u64));
        let v = f(self);
        self.picks = None;
        v
    }

    /// Grid `slot`'s value at `q` (the grid's world space): trilinear, or one tap while
    /// [`FieldEval::one_tap`] runs.
    #[inline]
    pub(crate) fn sample(&mut self, slot: usize, q: Vec3) -> f32 {
        match self.picks.as_mut() {
            None => self.samplers[slot].sample(q),
            Some(h) => {
                let u = unit3(*h);
                *h = mix(*h);
                self.samplers[slot].sample_one_tap(q, u)
            }
        }
    }
}
