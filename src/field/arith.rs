//! Arithmetic and maps: constants, folds over several inputs, monotonic maps of one input.
//!
//! ```toml
//! [density.nodes.cloud]
//! kind = "mul"
//! inputs = ["smoke", "detail"]
//! ```
//! Kinds: `constant`; the folds `add`, `sub`, `mul`, `min`, `max` (folded left to right; a
//! product that is zero skips its other inputs); the maps `clamp`, `affine`, `remap`,
//! `smoothstep` (`3t^2 - 2t^3` eased) and `pow` (negative inputs count as 0). Their keys are
//! the spec types' below.
//!
//! Ranges: folds combine their inputs' intervals; maps are monotonic, so they map the ends.

use super::{Field, FieldEval, Node, Op, check, finite};
use crate::bbox::{Aabb, Interval};
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `kind = "constant"`: one value everywhere.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConstantSpec {
    /// The value everywhere.
    pub value: f32,
}

impl ConstantSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "value", &[self.value])
    }
}

#[derive(Clone, Debug)]
pub struct Constant(pub f32);

impl Node for Constant {
    fn support(&self, _: &Field) -> Aabb {
        keeps_zero(Aabb::EMPTY, self.0)
    }
    fn eval(&self, _: &mut FieldEval, _: Vec3) -> f32 {
        self.0
    }
    fn range(&self, _: &Field, _: &Aabb) -> Result<Interval> {
        Ok(Interval::point(self.0))
    }
}

/// Where a node keeps zero at zero, its support is its input's; elsewhere it is unbounded.
pub(super) fn keeps_zero(support: Aabb, zero_maps_to: f32) -> Aabb {
    if zero_maps_to == 0.0 {
        support
    } else {
        Aabb::EVERYWHERE
    }
}

/// `kind = "add"`, `"sub"`, `"mul"`, `"min"`, `"max"`: inputs folded left to right.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FoldSpec {
    /// The nodes it folds, 2 to 64 (`sub`: exactly 2, `a - b`).
    pub inputs: Vec<String>,
}

/// Binary operators over two or more inputs, folded left to right.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FoldOp {
    Add,
    Sub,
    Mul,
    Min,
    Max,
}

/// The most inputs a fold takes: every lookup evaluates each (a fold of 10,000 made a 16x16
/// render take minutes); more terms are a chain of folds, which is what they cost.
const MAX_INPUTS: usize = 64;

impl FoldSpec {
    pub fn validate(&self, node: &str, op: FoldOp) -> Result<()> {
        let (n, exact) = (self.inputs.len(), op == FoldOp::Sub);
        let ok = if exact {
            n == 2
        } else {
            (2..=MAX_INPUTS).contains(&n)
        };
        let expected = if exact {
            "a list of 2 node names"
        } else {
            "a list of 2 to 64 node names (chain folds for more)"
        };
        check(ok, node, "inputs", expected, n)
    }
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

impl FoldOp {
    fn apply<T: Arith>(self, a: T, b: T) -> T {
        match self {
            FoldOp::Add => a + b,
            FoldOp::Sub => a - b,
            FoldOp::Mul => a * b,
            FoldOp::Min => a.min(b),
            FoldOp::Max => a.max(b),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Fold {
    pub op: FoldOp,
    pub inputs: Vec<usize>,
    /// For a sum or a difference: a box and the range there of what the inputs after the
    /// first add (or subtract), set once the graph is built (`Field::compile_with`), so that
    /// a map the first input alone already pins to a constant skips the others ([`Map`]).
    pub(super) rest: Option<(Aabb, Interval)>,
}

/// A fold's value, or the interval it is known to lie in (see [`Fold::eval_or_settle`]).
enum Partial {
    Value(f32),
    Within(Interval),
}

impl Fold {
    /// The range over `b` of the inputs after the first, for a sum or a difference.
    pub(super) fn rest_range(&self, f: &Field, b: &Aabb) -> Option<Interval> {
        if !matches!(self.op, FoldOp::Add | FoldOp::Sub) {
            return None;
        }
        let mut ranges = self.inputs[1..].iter().map(|i| f.range_of(*i, b).ok());
        let first = ranges.next()??;
        ranges.try_fold(first, |acc, r| Some(acc + r?))
    }

    /// The value at `p`; or, where the first input's value and the others' range put it in
    /// an interval that `settled` accepts, that interval, without evaluating the others.
    /// The interval is widened by a relative 1e-5 (far more than the rounding of the sum in
    /// another order), so the value lies in it.
    fn eval_or_settle(
        &self,
        ev: &mut FieldEval,
        p: Vec3,
        settled: impl Fn(Interval) -> bool,
    ) -> Partial {
        let mut acc = ev.node(self.inputs[0], p);
        if let Some((b, rest)) = self.rest
            && b.contains(p)
        {
            let within = self.op.apply(Interval::point(acc), rest);
            let slack = 1e-5 * (within.lo.abs().max(within.hi.abs()) + f32::MIN_POSITIVE);
            let within = Interval::new(within.lo - slack, within.hi + slack);
            if settled(within) {
                return Partial::Within(within);
            }
        }
        for i in &self.inputs[1..] {
            // A product that is zero stays zero: skip the other inputs (the noise of a
            // masked medium is evaluated only where the mask is not zero).
            if self.op == FoldOp::Mul && acc == 0.0 {
                return Partial::Value(0.0);
            }
            acc = self.op.apply(acc, ev.node(*i, p));
        }
        Partial::Value(acc)
    }
}

impl Node for Fold {
    fn inputs(&self) -> Vec<usize> {
        self.inputs.clone()
    }
    fn support(&self, f: &Field) -> Aabb {
        let s = |i: &usize| f.support_of(*i);
        match self.op {
            FoldOp::Mul => self
                .inputs
                .iter()
                .fold(Aabb::EVERYWHERE, |a, i| a.intersect(&s(i))),
            _ => self.inputs.iter().fold(Aabb::EMPTY, |a, i| a.union(&s(i))),
        }
    }
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32 {
        match self.eval_or_settle(ev, p, |_| false) {
            Partial::Value(v) => v,
            Partial::Within(_) => unreachable!("nothing settles"),
        }
    }
    fn range(&self, f: &Field, b: &Aabb) -> Result<Interval> {
        let mut acc = f.range_of(self.inputs[0], b)?;
        for i in &self.inputs[1..] {
            acc = self.op.apply(acc, f.range_of(*i, b)?);
        }
        Ok(acc)
    }
}

defaults! {
    CLAMP_MAX: f32 = 1.0;
    AFFINE_SCALE: f32 = 1.0;
    REMAP_TO: [f32; 2] = [0.0, 1.0];
}

/// `kind = "clamp"`: `input` clamped to [`min`, `max`].
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ClampSpec {
    /// The node it maps.
    pub input: String,
    /// The least value.
    #[serde(default)]
    pub min: f32,
    /// The largest value (at least `min`).
    #[serde(default = "default::CLAMP_MAX")]
    pub max: f32,
}

/// `kind = "affine"`: `scale * input + bias`.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AffineSpec {
    /// The node it maps.
    pub input: String,
    /// The factor.
    #[serde(default = "default::AFFINE_SCALE")]
    pub scale: f32,
    /// Added after the factor.
    #[serde(default)]
    pub bias: f32,
}

/// `kind = "remap"` and `kind = "smoothstep"`: `from` mapped onto `to`, clamped at both ends.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RemapSpec {
    /// The node it maps.
    pub input: String,
    /// The input's interval `[lo, hi]`.
    pub from: [f32; 2],
    /// The interval `[lo, hi]` it maps onto.
    #[serde(default = "default::REMAP_TO")]
    pub to: [f32; 2],
}

/// `kind = "pow"`: `input^exponent`; negative inputs count as 0.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PowSpec {
    /// The node it maps.
    pub input: String,
    /// The exponent (positive).
    pub exponent: f32,
}

impl ClampSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "min", &[self.min, self.max])?;
        check(
            self.min <= self.max,
            node,
            "max",
            "at least 'min'",
            self.max,
        )
    }
    pub fn map(&self) -> MapOp {
        MapOp::Clamp {
            min: self.min,
            max: self.max,
        }
    }
}

impl AffineSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "scale", &[self.scale])?;
        finite(node, "bias", &[self.bias])
    }
    pub fn map(&self) -> MapOp {
        MapOp::Affine {
            scale: self.scale,
            bias: self.bias,
        }
    }
}

impl RemapSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "from", &self.from)?;
        finite(node, "to", &self.to)?;
        check(
            self.from[0] != self.from[1],
            node,
            "from",
            "two different values",
            format!("{:?}", self.from),
        )
    }
    pub fn map(&self, smooth: bool) -> MapOp {
        MapOp::Remap {
            from: self.from,
            to: self.to,
            smooth,
        }
    }
}

impl PowSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        check(
            self.exponent > 0.0 && self.exponent.is_finite(),
            node,
            "exponent",
            "positive",
            self.exponent,
        )
    }
    pub fn map(&self) -> MapOp {
        MapOp::Pow {
            exponent: self.exponent,
        }
    }
}

/// Monotonic maps of one input.
#[derive(Clone, Copy, Debug)]
pub enum MapOp {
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

pub(super) fn smoothstep(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

impl MapOp {
    fn apply(self, x: f32) -> f32 {
        match self {
            MapOp::Clamp { min, max } => x.clamp(min, max),
            MapOp::Affine { scale, bias } => scale * x + bias,
            MapOp::Remap { from, to, smooth } => {
                let t = ((x - from[0]) / (from[1] - from[0])).clamp(0.0, 1.0);
                let t = if smooth { smoothstep(t) } else { t };
                to[0] + t * (to[1] - to[0])
            }
            MapOp::Pow { exponent } => x.max(0.0).powf(exponent),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Map {
    pub op: MapOp,
    pub input: usize,
}

impl Map {
    /// The value where the input is 0 (a map that keeps 0 at 0 keeps its input's support).
    pub fn zero_maps_to(&self) -> f32 {
        self.op.apply(0.0)
    }
}

impl Node for Map {
    fn inputs(&self) -> Vec<usize> {
        vec![self.input]
    }
    fn support(&self, f: &Field) -> Aabb {
        keeps_zero(f.support_of(self.input), self.zero_maps_to())
    }
    /// Over a sum or a difference, the first term alone may decide the value: where the
    /// others' range cannot move the sum out of a flat part of the map (a clamp's or remap's
    /// ends), they are not evaluated (erosion subtracted from coverage that is already below
    /// a smoothstep's lower edge). The map is monotonic, so it is constant on an interval
    /// exactly when its ends map to one value; the result is the same, bit for bit.
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32 {
        if let Op::Fold(f) = &ev.field.nodes[self.input].op
            && f.rest.is_some()
        {
            let flat = |r: Interval| self.op.apply(r.lo) == self.op.apply(r.hi);
            return match f.eval_or_settle(ev, p, flat) {
                Partial::Value(v) => self.op.apply(v),
                Partial::Within(r) => self.op.apply(r.lo),
            };
        }
        self.op.apply(ev.node(self.input, p))
    }
    fn range(&self, f: &Field, b: &Aabb) -> Result<Interval> {
        Ok(f.range_of(self.input, b)?
            .map_monotonic(|x| self.op.apply(x)))
    }
}
