//! The density graph as written in a scene file, and the registry of node kinds: a table of
//! named nodes and an output.
//!
//! ```toml
//! [density]
//! output = "cloud"                # the node whose value is the medium's density
//!
//! [density.nodes.smoke]
//! kind = "vdb"
//! file = "assets/smoke_plume_res64_f60_full.vdb"   # relative to the scene file
//! grid = "density"
//!
//! [density.nodes.detail]
//! kind = "fbm"
//! frequency = 4.0
//!
//! [density.nodes.cloud]
//! kind = "mul"
//! inputs = ["smoke", "detail"]
//! ```
//!
//! Each family of kinds documents its keys on its spec type, where it is defined: `vdb` in
//! [`super::vdb`]; `constant`, `add`, `sub`, `mul`, `min`, `max`, `clamp`, `affine`, `remap`,
//! `smoothstep`, `pow` in [`super::arith`]; `fbm`, `ridged`, `turbulence` in
//! [`super::noise`]; `sphere`, `box` in [`super::shapes`]; `warp`, `transform` in
//! [`super::warp`]. A new kind is a documented variant here and a line in each match below. A graph may be at most 256 nodes deep (the
//! longest chain of inputs; `compile::MAX_DEPTH`).

use super::Op;
use super::arith::{
    AffineSpec, ClampSpec, ConstantSpec, Fold, FoldOp, FoldSpec, Map, PowSpec, RemapSpec,
};
use super::noise::{Fractal, NoiseNode, NoiseSpec};
use super::shapes::{BoxSpec, SphereSpec};
use super::vdb::{Loader, VdbSpec};
use super::warp::{TransformSpec, WarpSpec};
use anyhow::Result;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `[density]`: a table of named nodes, and the one whose value is the medium's density.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// The node whose value is the density.
    pub output: String,
    /// The nodes by name (`[density.nodes.NAME]`), each with its `kind`; at most 256 deep.
    pub nodes: BTreeMap<String, NodeSpec>,
}

#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum NodeSpec {
    /// A grid of a VDB file.
    Vdb(VdbSpec),
    /// One value everywhere.
    Constant(ConstantSpec),
    /// Fractal Brownian motion: the octaves' sum, in `offset ± A` (`A`: the amplitudes' sum).
    Fbm(NoiseSpec),
    /// Ridged noise: the octaves' `(1 - |n|)^2` summed, sharp crests, in `offset + [0, A]`.
    Ridged(NoiseSpec),
    /// Turbulence: the octaves' `|n|` summed, in `offset + [0, A]`.
    Turbulence(NoiseSpec),
    /// The sum of the inputs.
    Add(FoldSpec),
    /// The first input minus the second.
    Sub(FoldSpec),
    /// The product of the inputs (a zero skips the rest).
    Mul(FoldSpec),
    /// The least of the inputs.
    Min(FoldSpec),
    /// The largest of the inputs.
    Max(FoldSpec),
    /// The input clamped to an interval.
    Clamp(ClampSpec),
    /// The input times a scale plus a bias.
    Affine(AffineSpec),
    /// The input's interval mapped linearly onto another, clamped.
    Remap(RemapSpec),
    /// As `remap`, eased with `3t^2 - 2t^3`.
    Smoothstep(RemapSpec),
    /// The input to a power.
    Pow(PowSpec),
    /// A ball mask.
    Sphere(SphereSpec),
    /// A box mask.
    Box(BoxSpec),
    /// The input displaced by noise.
    Warp(WarpSpec),
    /// The input moved by a placement.
    Transform(TransformSpec),
}

impl NodeSpec {
    /// The nodes this one reads, in order.
    pub fn inputs(&self) -> Vec<&str> {
        use NodeSpec::*;
        match self {
            Add(f) | Sub(f) | Mul(f) | Min(f) | Max(f) => {
                f.inputs.iter().map(String::as_str).collect()
            }
            Clamp(ClampSpec { input, .. })
            | Affine(AffineSpec { input, .. })
            | Remap(RemapSpec { input, .. })
            | Smoothstep(RemapSpec { input, .. })
            | Pow(PowSpec { input, .. })
            | Warp(WarpSpec { input, .. })
            | Transform(TransformSpec { input, .. }) => vec![input.as_str()],
            Vdb(_) | Constant(_) | Fbm(_) | Ridged(_) | Turbulence(_) | Sphere(_) | Box(_) => {
                vec![]
            }
        }
    }

    /// A fold's operator.
    fn fold(&self) -> Option<(FoldOp, &FoldSpec)> {
        use NodeSpec::*;
        Some(match self {
            Add(f) => (FoldOp::Add, f),
            Sub(f) => (FoldOp::Sub, f),
            Mul(f) => (FoldOp::Mul, f),
            Min(f) => (FoldOp::Min, f),
            Max(f) => (FoldOp::Max, f),
            _ => return None,
        })
    }

    /// Checks the node's keys; `name` is the node's name, for the message.
    pub fn validate(&self, name: &str) -> Result<()> {
        use NodeSpec::*;
        match self {
            Vdb(s) => s.validate(name),
            Constant(s) => s.validate(name),
            Fbm(s) | Ridged(s) | Turbulence(s) => s.validate(name),
            Add(_) | Sub(_) | Mul(_) | Min(_) | Max(_) => {
                let (op, f) = self.fold().expect("a fold");
                f.validate(name, op)
            }
            Clamp(s) => s.validate(name),
            Affine(s) => s.validate(name),
            Remap(s) | Smoothstep(s) => s.validate(name),
            Pow(s) => s.validate(name),
            Sphere(s) => s.validate(name),
            Box(s) => s.validate(name),
            Warp(s) => s.validate(name),
            Transform(s) => s.validate(name),
        }
    }

    /// The compiled node, its inputs already compiled at `inputs` (its keys validated).
    pub(super) fn compile(&self, name: &str, inputs: &[usize], loader: &mut Loader) -> Result<Op> {
        use NodeSpec::*;
        let map = |op| {
            Op::Map(Map {
                op,
                input: inputs[0],
            })
        };
        Ok(match self {
            Vdb(s) => Op::Vdb(s.node(name, loader)?),
            Constant(s) => Op::Constant(super::arith::Constant(s.value)),
            Fbm(s) => Op::Noise(NoiseNode::new(s.noise(Fractal::Fbm))),
            Ridged(s) => Op::Noise(NoiseNode::new(s.noise(Fractal::Ridged))),
            Turbulence(s) => Op::Noise(NoiseNode::new(s.noise(Fractal::Turbulence))),
            Add(_) | Sub(_) | Mul(_) | Min(_) | Max(_) => Op::Fold(Fold {
                op: self.fold().expect("a fold").0,
                inputs: inputs.to_vec(),
                rest: None,
            }),
            Clamp(s) => map(s.map()),
            Affine(s) => map(s.map()),
            Remap(s) => map(s.map(false)),
            Smoothstep(s) => map(s.map(true)),
            Pow(s) => map(s.map()),
            Sphere(s) => Op::Shape(s.node()),
            Box(s) => Op::Shape(s.node()),
            Warp(s) => Op::Warp(s.node(inputs[0])),
            Transform(s) => Op::Transform(s.node(inputs[0])),
        })
    }
}
