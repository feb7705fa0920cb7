//! The density graph as written in a scene file: a table of named nodes and an output.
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
//! Every kind and its keys (defaults in brackets). Inputs name other nodes.
//! - `vdb`: `file`, `grid` ["density"], `translate` [0,0,0], `rotate` (degrees about x, then
//!   y, then z) [0,0,0], `scale` (number or [x,y,z]) [1] — placing the grid in the scene;
//!   `value_scale` [1], `value_offset` [0] — applied to the values read.
//! - `constant`: `value`.
//! - `fbm`, `ridged`, `turbulence` (gradient noise over octaves): `frequency` [1],
//!   `octaves` [5], `lacunarity` [2], `gain` [0.5], `amplitude` [1], `offset` [0], `seed` [0].
//!   fbm sums `n` (values in offset ± A), ridged `(1-|n|)^2` and turbulence `|n|` (values in
//!   offset + [0, A]), with `A = sum amplitude gain^o`.
//! - `add`, `mul`, `min`, `max`: `inputs` (two or more); `sub`: `inputs = [a, b]` is `a - b`.
//! - `clamp`: `input`, `min` [0], `max` [1]. `affine`: `input`, `scale` [1], `bias` [0].
//! - `remap`, `smoothstep`: `input`, `from = [lo, hi]`, `to = [lo, hi]` [[0,1]]: maps `from`
//!   onto `to`, clamped at both ends; `smoothstep` eases with `3t^2 - 2t^3`.
//! - `pow`: `input`, `exponent` (> 0); negative inputs count as 0.
//! - `sphere`: `center` [0,0,0], `radius`, `edge` [0]; `box`: `center` [0,0,0], `size`
//!   ([x,y,z], full widths), `edge` [0]. Value 1 inside, 0 outside, easing to 0 over the
//!   `edge` distance inside the surface.
//! - `warp`: `input`, `amplitude` [0.1] (world units), `frequency` [1], `octaves` [3],
//!   `lacunarity` [2], `gain` [0.5], `seed` [0]: evaluates `input` at `p + amplitude * v(p)`,
//!   `v` a vector of three fbm noises.
//! - `transform`: `input`, `translate`, `rotate`, `scale` as for `vdb`: moves `input`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    pub output: String,
    pub nodes: BTreeMap<String, NodeSpec>,
}

/// A uniform scale or one per axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ScaleSpec {
    Uniform(f32),
    Axes([f32; 3]),
}

impl Default for ScaleSpec {
    fn default() -> Self {
        ScaleSpec::Uniform(1.0)
    }
}

fn one() -> f32 {
    1.0
}
fn density() -> String {
    "density".into()
}
fn five() -> u32 {
    5
}
fn three() -> u32 {
    3
}
fn two() -> f32 {
    2.0
}
fn half() -> f32 {
    0.5
}
fn tenth() -> f32 {
    0.1
}
fn unit() -> [f32; 2] {
    [0.0, 1.0]
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    #[serde(default = "one")]
    pub frequency: f32,
    #[serde(default = "five")]
    pub octaves: u32,
    #[serde(default = "two")]
    pub lacunarity: f32,
    #[serde(default = "half")]
    pub gain: f32,
    #[serde(default = "one")]
    pub amplitude: f32,
    #[serde(default)]
    pub offset: f32,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum NodeSpec {
    Vdb {
        file: PathBuf,
        #[serde(default = "density")]
        grid: String,
        #[serde(default)]
        translate: [f32; 3],
        #[serde(default)]
        rotate: [f32; 3],
        #[serde(default)]
        scale: ScaleSpec,
        #[serde(default = "one")]
        value_scale: f32,
        #[serde(default)]
        value_offset: f32,
    },
    Constant {
        value: f32,
    },
    Fbm(NoiseSpec),
    Ridged(NoiseSpec),
    Turbulence(NoiseSpec),
    Add {
        inputs: Vec<String>,
    },
    Sub {
        inputs: Vec<String>,
    },
    Mul {
        inputs: Vec<String>,
    },
    Min {
        inputs: Vec<String>,
    },
    Max {
        inputs: Vec<String>,
    },
    Clamp {
        input: String,
        #[serde(default)]
        min: f32,
        #[serde(default = "one")]
        max: f32,
    },
    Affine {
        input: String,
        #[serde(default = "one")]
        scale: f32,
        #[serde(default)]
        bias: f32,
    },
    Remap {
        input: String,
        from: [f32; 2],
        #[serde(default = "unit")]
        to: [f32; 2],
    },
    Smoothstep {
        input: String,
        from: [f32; 2],
        #[serde(default = "unit")]
        to: [f32; 2],
    },
    Pow {
        input: String,
        exponent: f32,
    },
    Sphere {
        #[serde(default)]
        center: [f32; 3],
        radius: f32,
        #[serde(default)]
        edge: f32,
    },
    Box {
        #[serde(default)]
        center: [f32; 3],
        size: [f32; 3],
        #[serde(default)]
        edge: f32,
    },
    Warp {
        input: String,
        #[serde(default = "tenth")]
        amplitude: f32,
        #[serde(default = "one")]
        frequency: f32,
        #[serde(default = "three")]
        octaves: u32,
        #[serde(default = "two")]
        lacunarity: f32,
        #[serde(default = "half")]
        gain: f32,
        #[serde(default)]
        seed: u64,
    },
    Transform {
        input: String,
        #[serde(default)]
        translate: [f32; 3],
        #[serde(default)]
        rotate: [f32; 3],
        #[serde(default)]
        scale: ScaleSpec,
    },
}

impl GraphSpec {
    /// Checks the graph's shape (the output exists, every input names a node, no cycles).
    pub fn validate(&self) -> anyhow::Result<()> {
        super::topological_order(self).map(drop)
    }
}

impl NodeSpec {
    /// The nodes this one reads, in order.
    pub fn inputs(&self) -> Vec<&str> {
        use NodeSpec::*;
        match self {
            Add { inputs } | Sub { inputs } | Mul { inputs } | Min { inputs } | Max { inputs } => {
                inputs.iter().map(String::as_str).collect()
            }
            Clamp { input, .. }
            | Affine { input, .. }
            | Remap { input, .. }
            | Smoothstep { input, .. }
            | Pow { input, .. }
            | Warp { input, .. }
            | Transform { input, .. } => vec![input.as_str()],
            Vdb { .. }
            | Constant { .. }
            | Fbm(_)
            | Ridged(_)
            | Turbulence(_)
            | Sphere { .. }
            | Box { .. } => vec![],
        }
    }
}
