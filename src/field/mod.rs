//! The density graph: VDB grids, fractal noise, arithmetic, shapes and warps combined into
//! one scalar field, compiled from its scene description into a flat list of nodes (inputs
//! before the nodes that read them) and evaluated on the fly at every density lookup.
//!
//! Each node answers three questions: its value at a point ([`FieldEval::eval`]), the box
//! outside of which it is zero ([`Field::support`]), and a conservative range of its values
//! over any box ([`Field::range`], interval arithmetic down to the VDB trees' own min/max).

pub mod bake;
pub mod noise;
pub mod spec;

use crate::bbox::{Aabb, Interval};
use crate::vdb::{Sampler, ScalarGrid, VdbFile};
use anyhow::{Context, Result, bail};
use glam::{Affine3A, EulerRot, Quat, Vec3};
use noise::{Fractal, FractalNoise};
use spec::{GraphSpec, NodeSpec, NoiseSpec, ScaleSpec};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Binary operators over two or more inputs, folded left to right.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fold {
    Add,
    Sub,
    Mul,
    Min,
    Max,
}

/// What a fold combines: values at a point, or their ranges over a box.
trait Arith:
    Copy + std::ops::Add<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Mul<Output = Self>
{
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
}

impl Arith for f32 {
    fn min(self, o: f32) -> f32 {
        f32::min(self, o)
    }
    fn max(self, o: f32) -> f32 {
        f32::max(self, o)
    }
}

impl Arith for Interval {
    fn min(self, o: Interval) -> Interval {
        Interval::min(self, o)
    }
    fn max(self, o: Interval) -> Interval {
        Interval::max(self, o)
    }
}

impl Fold {
    fn apply<T: Arith>(self, a: T, b: T) -> T {
        match self {
            Fold::Add => a + b,
            Fold::Sub => a - b,
            Fold::Mul => a * b,
            Fold::Min => a.min(b),
            Fold::Max => a.max(b),
        }
    }
}

/// Monotonic maps of one input.
#[derive(Clone, Copy, Debug)]
enum Map {
    Clamp {
        min: f32,
        max: f32,
    },
    Affine {
        scale: f32,
        bias: f32,
    },
    Remap {
        from: [f32; 2],
        to: [f32; 2],
        smooth: bool,
    },
    Pow {
        exponent: f32,
    },
}

fn smoothstep(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

impl Map {
    fn apply(self, x: f32) -> f32 {
        match self {
            Map::Clamp { min, max } => x.clamp(min, max),
            Map::Affine { scale, bias } => scale * x + bias,
            Map::Remap { from, to, smooth } => {
                let t = ((x - from[0]) / (from[1] - from[0])).clamp(0.0, 1.0);
                let t = if smooth { smoothstep(t) } else { t };
                to[0] + t * (to[1] - to[0])
            }
            Map::Pow { exponent } => x.max(0.0).powf(exponent),
        }
    }
}

/// A shape's value as a function of signed distance `d`: 1 inside, easing to 0 at the surface.
fn shape_profile(d: f32, edge: f32) -> f32 {
    if edge > 0.0 {
        1.0 - smoothstep((d / edge + 1.0).clamp(0.0, 1.0))
    } else {
        (d <= 0.0) as u8 as f32
    }
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    Sphere { center: Vec3, radius: f32 },
    Box { center: Vec3, half: Vec3 },
}

impl Shape {
    fn distance(&self, p: Vec3) -> f32 {
        match *self {
            Shape::Sphere { center, radius } => p.distance(center) - radius,
            Shape::Box { center, half } => {
                let q = (p - center).abs() - half;
                q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
            }
        }
    }

    /// Signed distances reachable from inside box `b`.
    fn distance_range(&self, b: &Aabb) -> Interval {
        match *self {
            Shape::Sphere { center, radius } => {
                let near = center.clamp(b.min, b.max).distance(center);
                let far = (center - b.min).abs().max((b.max - center).abs()).length();
                Interval::new(near - radius, far - radius)
            }
            // Signed distance is 1-Lipschitz.
            Shape::Box { .. } => {
                let (d, r) = (self.distance(b.center()), b.half_size().length());
                Interval::new(d - r, d + r)
            }
        }
    }

    fn bounds(&self) -> Aabb {
        match *self {
            Shape::Sphere { center, radius } => Aabb::new(center - radius, center + radius),
            Shape::Box { center, half } => Aabb::new(center - half, center + half),
        }
    }
}

#[derive(Clone, Debug)]
enum Op {
    Vdb {
        slot: usize,
        to_grid: Option<Affine3A>,
        grid_bounds: Aabb,
        value_scale: f32,
        value_offset: f32,
    },
    Constant(f32),
    Noise(Box<FractalNoise>),
    Fold {
        op: Fold,
        inputs: Vec<usize>,
    },
    Map {
        op: Map,
        input: usize,
    },
    Shape {
        shape: Shape,
        edge: f32,
    },
    Warp {
        input: usize,
        amplitude: f32,
        noise: Box<[FractalNoise; 3]>,
    },
    Transform {
        input: usize,
        to_input: Affine3A,
    },
}

impl Op {
    fn inputs(&self) -> Vec<usize> {
        match self {
            Op::Fold { inputs, .. } => inputs.clone(),
            Op::Map { input, .. } | Op::Warp { input, .. } | Op::Transform { input, .. } => {
                vec![*input]
            }
            Op::Vdb { .. } | Op::Constant(_) | Op::Noise(_) | Op::Shape { .. } => vec![],
        }
    }
}

#[derive(Clone, Debug)]
struct Node {
    name: String,
    op: Op,
    support: Aabb,
}

/// A compiled density graph, shared (read-only) by every thread.
pub struct Field {
    nodes: Vec<Node>,
    grids: Vec<ScalarGrid>,
    /// The finest voxel size among the VDB inputs, if any.
    finest_voxel: Option<f32>,
}

/// One thread's evaluator: the field plus a sampler per grid.
pub struct FieldEval<'a> {
    field: &'a Field,
    samplers: Vec<Sampler>,
}

fn placement(translate: [f32; 3], rotate: [f32; 3], scale: ScaleSpec) -> Affine3A {
    let s = match scale {
        ScaleSpec::Uniform(s) => Vec3::splat(s),
        ScaleSpec::Axes(a) => Vec3::from(a),
    };
    let r = Vec3::from(rotate) * (std::f32::consts::PI / 180.0);
    Affine3A::from_scale_rotation_translation(
        s,
        Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x),
        Vec3::from(translate),
    )
}

fn check(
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

fn finite(node: &str, key: &str, values: &[f32]) -> Result<()> {
    for v in values {
        check(v.is_finite(), node, key, "finite", v)?;
    }
    Ok(())
}

/// A node's placement (translate, rotate, scale), its keys checked.
fn checked_placement(
    node: &str,
    translate: [f32; 3],
    rotate: [f32; 3],
    scale: ScaleSpec,
) -> Result<Affine3A> {
    finite(node, "translate", &translate)?;
    finite(node, "rotate", &rotate)?;
    check_scale(node, scale)?;
    Ok(placement(translate, rotate, scale))
}

fn check_scale(node: &str, scale: ScaleSpec) -> Result<()> {
    let s = match scale {
        ScaleSpec::Uniform(s) => [s; 3],
        ScaleSpec::Axes(a) => a,
    };
    for v in s {
        check(
            v.is_finite() && v != 0.0,
            node,
            "scale",
            "finite and non-zero",
            v,
        )?;
    }
    Ok(())
}

fn check_edge(node: &str, edge: f32) -> Result<()> {
    check(
        edge >= 0.0 && edge.is_finite(),
        node,
        "edge",
        "zero or positive",
        edge,
    )
}

fn check_noise(node: &str, n: &NoiseSpec) -> Result<()> {
    check(
        n.frequency > 0.0 && n.frequency.is_finite(),
        node,
        "frequency",
        "positive",
        n.frequency,
    )?;
    check(
        (1..=24).contains(&n.octaves),
        node,
        "octaves",
        "between 1 and 24",
        n.octaves,
    )?;
    check(
        n.lacunarity >= 1.0 && n.lacunarity.is_finite(),
        node,
        "lacunarity",
        "at least 1",
        n.lacunarity,
    )?;
    check(
        n.gain > 0.0 && n.gain.is_finite(),
        node,
        "gain",
        "positive",
        n.gain,
    )?;
    finite(node, "amplitude", &[n.amplitude])?;
    finite(node, "offset", &[n.offset])
}

fn fractal_noise(fractal: Fractal, n: &NoiseSpec) -> FractalNoise {
    FractalNoise::new(
        fractal,
        n.frequency,
        n.octaves,
        n.lacunarity,
        n.gain,
        n.amplitude,
        n.offset,
        n.seed,
    )
}

/// Orders the nodes reachable from `output` so that inputs come first; finds missing inputs
/// and cycles.
pub(crate) fn topological_order(spec: &GraphSpec) -> Result<Vec<&str>> {
    if !spec.nodes.contains_key(&spec.output) {
        let names: Vec<&str> = spec.nodes.keys().map(String::as_str).collect();
        bail!(
            "density.output names node '{}', which does not exist (nodes: {})",
            spec.output,
            names.join(", ")
        );
    }
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        Visiting,
        Done,
    }
    let mut marks: HashMap<&str, Mark> = HashMap::new();
    let mut order = Vec::new();
    // Iterative depth-first search: (node, index of the next input to visit).
    let mut stack: Vec<(&str, usize)> = vec![(spec.output.as_str(), 0)];
    marks.insert(&spec.output, Mark::Visiting);
    while let Some((name, next)) = stack.pop() {
        let inputs = spec.nodes[name].inputs();
        if next == inputs.len() {
            marks.insert(name, Mark::Done);
            order.push(name);
            continue;
        }
        stack.push((name, next + 1));
        let input = inputs[next];
        if !spec.nodes.contains_key(input) {
            bail!("density node '{name}': input '{input}' is not a node");
        }
        match marks.get(input) {
            Some(Mark::Visiting) => {
                let mut cycle: Vec<&str> = stack
                    .iter()
                    .map(|(n, _)| *n)
                    .skip_while(|n| *n != input)
                    .collect();
                cycle.push(input);
                bail!("density graph has a cycle: {}", cycle.join(" -> "));
            }
            Some(Mark::Done) => {}
            None => {
                marks.insert(input, Mark::Visiting);
                stack.push((input, 0));
            }
        }
    }
    Ok(order)
}

impl Field {
    /// Compiles a graph; `base` is the directory that relative `file` paths start from.
    pub fn compile(spec: &GraphSpec, base: &Path) -> Result<Field> {
        let order = topological_order(spec)?;
        let mut index: HashMap<&str, usize> = HashMap::new();
        let mut field = Field {
            nodes: Vec::new(),
            grids: Vec::new(),
            finest_voxel: None,
        };
        let mut files: HashMap<PathBuf, VdbFile> = HashMap::new();
        for name in order {
            let node_spec = &spec.nodes[name];
            let inputs: Vec<usize> = node_spec.inputs().iter().map(|i| index[i]).collect();
            let op = field.compile_op(name, node_spec, &inputs, base, &mut files)?;
            let support = field.support_of(&op);
            index.insert(name, field.nodes.len());
            field.nodes.push(Node {
                name: name.to_string(),
                op,
                support,
            });
        }
        Ok(field)
    }

    /// Fails unless the density is zero outside a finite box (a medium must be bounded).
    pub fn check_bounded(&self) -> Result<()> {
        if self.support().is_finite() {
            return Ok(());
        }
        // Walk down from the output along unbounded inputs to the node that starts it.
        let mut culprit = self.output();
        while let Some(i) = self.nodes[culprit]
            .op
            .inputs()
            .into_iter()
            .find(|i| !self.nodes[*i].support.is_finite())
        {
            culprit = i;
        }
        bail!(
            "the density is nonzero everywhere: node '{}' is unbounded and reaches the output '{}'; \
             multiply it by a shape (sphere, box) or a vdb node to bound the medium",
            self.nodes[culprit].name,
            self.nodes[self.output()].name
        );
    }

    fn compile_op(
        &mut self,
        name: &str,
        spec: &NodeSpec,
        inputs: &[usize],
        base: &Path,
        files: &mut HashMap<PathBuf, VdbFile>,
    ) -> Result<Op> {
        let fold = |op: Fold, min_inputs: usize, max_inputs: usize| -> Result<Op> {
            let n = inputs.len();
            check(
                (min_inputs..=max_inputs).contains(&n),
                name,
                "inputs",
                &format!(
                    "a list of {min_inputs}{} node names",
                    if max_inputs > min_inputs {
                        " or more"
                    } else {
                        ""
                    }
                ),
                n,
            )?;
            Ok(Op::Fold {
                op,
                inputs: inputs.to_vec(),
            })
        };
        Ok(match spec {
            NodeSpec::Vdb {
                file,
                grid,
                translate,
                rotate,
                scale,
                value_scale,
                value_offset,
            } => {
                let to_scene = checked_placement(name, *translate, *rotate, *scale)?;
                finite(name, "value_scale", &[*value_scale])?;
                finite(name, "value_offset", &[*value_offset])?;
                let path = base.join(file);
                if !files.contains_key(&path) {
                    let opened = VdbFile::open(&path)
                        .with_context(|| format!("density node '{name}', key 'file'"))?;
                    files.insert(path.clone(), opened);
                }
                let vdb = &files[&path];
                let scalar = vdb
                    .scalar_grid(grid)
                    .with_context(|| format!("density node '{name}', key 'grid'"))?;
                let info = vdb.grid_info(grid)?;
                let voxel = info
                    .voxel_size
                    .x
                    .min(info.voxel_size.y)
                    .min(info.voxel_size.z) as f32
                    * to_scene
                        .matrix3
                        .to_cols_array()
                        .iter()
                        .fold(0.0f32, |a, v| a.max(v.abs()));
                self.finest_voxel = Some(self.finest_voxel.map_or(voxel, |f| f.min(voxel)));
                let (lo, hi) = info.world_bounds();
                // A trilinear lookup reaches half a voxel beyond the active box's voxel edge.
                let reach = Vec3::new(
                    info.voxel_size.x as f32,
                    info.voxel_size.y as f32,
                    info.voxel_size.z as f32,
                ) * 0.5;
                self.grids.push(scalar);
                let identity = to_scene.abs_diff_eq(Affine3A::IDENTITY, 0.0);
                Op::Vdb {
                    slot: self.grids.len() - 1,
                    to_grid: (!identity).then(|| to_scene.inverse()),
                    grid_bounds: Aabb::new(lo, hi).expand(reach),
                    value_scale: *value_scale,
                    value_offset: *value_offset,
                }
            }
            NodeSpec::Constant { value } => {
                finite(name, "value", &[*value])?;
                Op::Constant(*value)
            }
            NodeSpec::Fbm(n) | NodeSpec::Ridged(n) | NodeSpec::Turbulence(n) => {
                check_noise(name, n)?;
                let fractal = match spec {
                    NodeSpec::Fbm(_) => Fractal::Fbm,
                    NodeSpec::Ridged(_) => Fractal::Ridged,
                    _ => Fractal::Turbulence,
                };
                Op::Noise(Box::new(fractal_noise(fractal, n)))
            }
            NodeSpec::Add { .. } => fold(Fold::Add, 2, usize::MAX)?,
            NodeSpec::Mul { .. } => fold(Fold::Mul, 2, usize::MAX)?,
            NodeSpec::Min { .. } => fold(Fold::Min, 2, usize::MAX)?,
            NodeSpec::Max { .. } => fold(Fold::Max, 2, usize::MAX)?,
            NodeSpec::Sub { .. } => fold(Fold::Sub, 2, 2)?,
            NodeSpec::Clamp { min, max, .. } => {
                finite(name, "min", &[*min, *max])?;
                check(min <= max, name, "max", "at least 'min'", max)?;
                Op::Map {
                    op: Map::Clamp {
                        min: *min,
                        max: *max,
                    },
                    input: inputs[0],
                }
            }
            NodeSpec::Affine { scale, bias, .. } => {
                finite(name, "scale", &[*scale])?;
                finite(name, "bias", &[*bias])?;
                Op::Map {
                    op: Map::Affine {
                        scale: *scale,
                        bias: *bias,
                    },
                    input: inputs[0],
                }
            }
            NodeSpec::Remap { from, to, .. } | NodeSpec::Smoothstep { from, to, .. } => {
                finite(name, "from", from)?;
                finite(name, "to", to)?;
                check(
                    from[0] != from[1],
                    name,
                    "from",
                    "two different values",
                    format!("{from:?}"),
                )?;
                let smooth = matches!(spec, NodeSpec::Smoothstep { .. });
                Op::Map {
                    op: Map::Remap {
                        from: *from,
                        to: *to,
                        smooth,
                    },
                    input: inputs[0],
                }
            }
            NodeSpec::Pow { exponent, .. } => {
                check(
                    *exponent > 0.0 && exponent.is_finite(),
                    name,
                    "exponent",
                    "positive",
                    exponent,
                )?;
                Op::Map {
                    op: Map::Pow {
                        exponent: *exponent,
                    },
                    input: inputs[0],
                }
            }
            NodeSpec::Sphere {
                center,
                radius,
                edge,
            } => {
                finite(name, "center", center)?;
                check(
                    *radius > 0.0 && radius.is_finite(),
                    name,
                    "radius",
                    "positive",
                    radius,
                )?;
                check_edge(name, *edge)?;
                Op::Shape {
                    shape: Shape::Sphere {
                        center: Vec3::from(*center),
                        radius: *radius,
                    },
                    edge: *edge,
                }
            }
            NodeSpec::Box { center, size, edge } => {
                finite(name, "center", center)?;
                for s in size {
                    check(
                        *s > 0.0 && s.is_finite(),
                        name,
                        "size",
                        "positive on every axis",
                        s,
                    )?;
                }
                check_edge(name, *edge)?;
                Op::Shape {
                    shape: Shape::Box {
                        center: Vec3::from(*center),
                        half: Vec3::from(*size) * 0.5,
                    },
                    edge: *edge,
                }
            }
            NodeSpec::Warp {
                amplitude,
                frequency,
                octaves,
                lacunarity,
                gain,
                seed,
                ..
            } => {
                finite(name, "amplitude", &[*amplitude])?;
                let n = NoiseSpec {
                    frequency: *frequency,
                    octaves: *octaves,
                    lacunarity: *lacunarity,
                    gain: *gain,
                    amplitude: 1.0,
                    offset: 0.0,
                    seed: *seed,
                };
                check_noise(name, &n)?;
                let axis = |k: u64| {
                    fractal_noise(
                        Fractal::Fbm,
                        &NoiseSpec {
                            seed: seed.wrapping_mul(3).wrapping_add(k),
                            ..n.clone()
                        },
                    )
                };
                Op::Warp {
                    input: inputs[0],
                    amplitude: *amplitude,
                    noise: Box::new([axis(0), axis(1), axis(2)]),
                }
            }
            NodeSpec::Transform {
                translate,
                rotate,
                scale,
                ..
            } => Op::Transform {
                input: inputs[0],
                to_input: checked_placement(name, *translate, *rotate, *scale)?.inverse(),
            },
        })
    }
}

/// Where a unary op keeps zero at zero, its support is its input's; elsewhere it is unbounded.
fn keeps_zero(support: Aabb, zero_maps_to: f32) -> Aabb {
    if zero_maps_to == 0.0 {
        support
    } else {
        Aabb::EVERYWHERE
    }
}

fn warp_reach(amplitude: f32, noise: &[FractalNoise; 3]) -> Vec3 {
    Vec3::from_array(std::array::from_fn(|a| {
        let b = noise[a].bound();
        amplitude.abs() * b.lo.abs().max(b.hi.abs())
    }))
}

impl Field {
    fn support_of(&self, op: &Op) -> Aabb {
        let s = |i: usize| self.nodes[i].support;
        match op {
            Op::Vdb {
                to_grid,
                grid_bounds,
                value_offset,
                ..
            } => {
                let b = to_grid.map_or(*grid_bounds, |m| grid_bounds.transformed(&m.inverse()));
                keeps_zero(b, *value_offset)
            }
            Op::Constant(v) => keeps_zero(Aabb::EMPTY, *v),
            Op::Noise(n) => {
                let b = n.bound();
                if b.lo == 0.0 && b.hi == 0.0 {
                    Aabb::EMPTY
                } else {
                    Aabb::EVERYWHERE
                }
            }
            Op::Fold {
                op: Fold::Mul,
                inputs,
            } => inputs
                .iter()
                .fold(Aabb::EVERYWHERE, |a, i| a.intersect(&s(*i))),
            Op::Fold { inputs, .. } => inputs.iter().fold(Aabb::EMPTY, |a, i| a.union(&s(*i))),
            Op::Map { op, input } => keeps_zero(s(*input), op.apply(0.0)),
            Op::Shape { shape, .. } => shape.bounds(),
            Op::Warp {
                input,
                amplitude,
                noise,
            } => s(*input).expand(warp_reach(*amplitude, noise)),
            Op::Transform { input, to_input } => s(*input).transformed(&to_input.inverse()),
        }
    }

    fn output(&self) -> usize {
        self.nodes.len() - 1
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The box outside of which the density is zero.
    pub fn support(&self) -> Aabb {
        self.nodes[self.output()].support
    }

    /// The finest voxel size (in scene units) among the VDB inputs, if there are any.
    pub fn finest_voxel(&self) -> Option<f32> {
        self.finest_voxel
    }

    /// Whether the graph is one VDB grid, read as is (its tree maxima are exact majorants).
    pub fn is_pure_vdb(&self) -> bool {
        self.nodes.len() == 1 && matches!(self.nodes[0].op, Op::Vdb { .. })
    }

    pub fn evaluator(&self) -> FieldEval<'_> {
        FieldEval {
            field: self,
            samplers: self.grids.iter().map(ScalarGrid::sampler).collect(),
        }
    }

    /// A conservative range of the density over a box.
    pub fn range(&self, b: &Aabb) -> Result<Interval> {
        self.range_of(self.output(), b)
    }

    fn range_of(&self, i: usize, b: &Aabb) -> Result<Interval> {
        let node = &self.nodes[i];
        if !b.overlaps(&node.support) {
            return Ok(Interval::point(0.0));
        }
        Ok(match &node.op {
            Op::Vdb {
                slot,
                to_grid,
                value_scale,
                value_offset,
                ..
            } => {
                let g = to_grid.map_or(*b, |m| b.transformed(&m));
                let (lo, hi) = self.grids[*slot]
                    .range_over_box(g.min, g.max)
                    .with_context(|| format!("density node '{}'", node.name))?;
                Interval::new(lo, hi).map_monotonic(|v| value_scale * v + value_offset)
            }
            Op::Constant(v) => Interval::point(*v),
            Op::Noise(n) => n.range_over_box(b.center(), b.half_size()),
            Op::Fold { op, inputs } => {
                let mut acc = self.range_of(inputs[0], b)?;
                for i in &inputs[1..] {
                    acc = op.apply(acc, self.range_of(*i, b)?);
                }
                acc
            }
            Op::Map { op, input } => self.range_of(*input, b)?.map_monotonic(|x| op.apply(x)),
            Op::Shape { shape, edge } => shape
                .distance_range(b)
                .map_monotonic(|d| shape_profile(d, *edge)),
            Op::Warp {
                input,
                amplitude,
                noise,
            } => self.range_of(*input, &b.expand(warp_reach(*amplitude, noise)))?,
            Op::Transform { input, to_input } => self.range_of(*input, &b.transformed(to_input))?,
        })
    }
}

impl FieldEval<'_> {
    /// The density at `p`: the hot path (no allocation; one match per node).
    #[inline]
    pub fn eval(&mut self, p: Vec3) -> f32 {
        let out = self.field.output();
        self.eval_node(out, p)
    }

    fn eval_node(&mut self, i: usize, p: Vec3) -> f32 {
        let field = self.field;
        match &field.nodes[i].op {
            Op::Vdb {
                slot,
                to_grid,
                value_scale,
                value_offset,
                ..
            } => {
                let q = to_grid.map_or(p, |m| m.transform_point3(p));
                self.samplers[*slot].sample(q) * value_scale + value_offset
            }
            Op::Constant(v) => *v,
            Op::Noise(n) => n.eval(p),
            Op::Fold { op, inputs } => {
                let mut acc = self.eval_node(inputs[0], p);
                for i in &inputs[1..] {
                    // A product that is zero stays zero: skip the other inputs (the noise
                    // of a masked medium is evaluated only where the mask is not zero).
                    if *op == Fold::Mul && acc == 0.0 {
                        return 0.0;
                    }
                    acc = op.apply(acc, self.eval_node(*i, p));
                }
                acc
            }
            Op::Map { op, input } => op.apply(self.eval_node(*input, p)),
            Op::Shape { shape, edge } => shape_profile(shape.distance(p), *edge),
            Op::Warp {
                input,
                amplitude,
                noise,
            } => {
                let d = Vec3::new(noise[0].eval(p), noise[1].eval(p), noise[2].eval(p));
                self.eval_node(*input, p + *amplitude * d)
            }
            Op::Transform { input, to_input } => {
                self.eval_node(*input, to_input.transform_point3(p))
            }
        }
    }
}
