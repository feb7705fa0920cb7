//! The majorant as written in a scene (`[render.majorant]`): its keys, their defaults, and
//! the checks that need nothing but the values (run when the scene is parsed).
//!
//! ```toml
//! [render.majorant]
//! kind = "grid"               # "global" | "grid" ["global"]
//! source = "progressive"      # grid only: "bound" | "bake" | "progressive" | "fixed" ["bound"]
//! ```
//! Keys (defaults in brackets):
//! - `kind`: `global` (one value) or `grid` (cells over the medium's bounds);
//! - `value`: global only: a fixed majorant of sigma_t [the graph's bound: exact for VDBs];
//! - `source`: grid only: `bound` (interval bound per cell), `bake` (per-cell maxima of
//!   the density baked at `voxel_size`, widened by one voxel), `progressive` (learned),
//!   `fixed` (every cell at `initial`, never learned: a baseline);
//! - `resolution`: cells along the longest axis, or [x, y, z] [4 voxels of the finest VDB
//!   input per cell, at most 128; 64 without VDB inputs];
//! - `voxel_size`: for `bake` [the field's default bake voxel size, `Field::bake_voxel`];
//! - `initial`: `fixed`: every cell's sigma_t; `progressive`: the start of a cell where the
//!   pilot finds nothing (> 0: a cell at 0 is never sampled and never learns) [0.01];
//! - `pilot`: `progressive`: density lookups per cell at random points before the first
//!   pass, whose maximum, raised by the rule and capped, is the cell's start; 0: every cell
//!   starts at `initial`, as in the paper [a pure VDB medium starts from its tree's range
//!   (exact); a graph with an axis-aligned VDB input from its maxima at that grid's voxel
//!   lattice and the cells' faces, if that takes at most about 4M lookups in all; otherwise
//!   64 random lookups per cell, fewer within that budget, at least 4];
//! - `rule`: `relative` (`observed * (1 + eps)`) or `margin` (`observed + margin`)
//!   [`relative`]; `eps` [0.1]; `margin` [0.2];
//! - `learn_rate`: probability of a learning lookup per traversed cell still at its
//!   initial guess [0.25];
//! - `grow`: raised cells raise their neighbours [false];
//! - `cap`: learning never exceeds the bound [true]; `snap`: a raised value within this
//!   factor of the cap goes to the cap (1: never) [0.25 for a pure VDB medium, whose bound
//!   is tight; 1 otherwise, where a loose bound would cost null collisions];
//! - `reference`: the majorant the statistics compare with: `exact` (the supremum per cell
//!   of the density sampled at the finest VDB voxel size: exact for VDB inputs on that
//!   lattice, the baked twin's for graphs), `bound`, `none`, or `auto` (`exact` for a pure
//!   VDB medium whose majorant can fall short of it, else `none`: a majorant that starts at
//!   its bound, as the default one of a pure VDB does, bounds every cell by construction)
//!   [`auto`];
//! - `load`, `save`: a learned grid to start from / to write after the render.

use crate::check::check;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    #[default]
    Global,
    Grid,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    #[default]
    Bound,
    Bake,
    Progressive,
    Fixed,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RuleKind {
    #[default]
    Relative,
    Margin,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Reference {
    #[default]
    Auto,
    Exact,
    Bound,
    None,
}

/// A grid resolution: cells along the longest axis, or per axis.
#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ResolutionSpec {
    Longest(u32),
    Axes([u32; 3]),
}

/// Cells per axis are refused past this.
pub const MAX_CELLS_PER_AXIS: u32 = 1024;

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MajorantSpec {
    #[serde(default)]
    pub kind: Kind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f32>,
    #[serde(default)]
    pub source: Source,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution: Option<ResolutionSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voxel_size: Option<f32>,
    #[serde(default = "initial")]
    pub initial: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pilot: Option<u32>,
    #[serde(default)]
    pub rule: RuleKind,
    #[serde(default = "eps")]
    pub eps: f32,
    #[serde(default = "margin")]
    pub margin: f32,
    #[serde(default = "learn_rate")]
    pub learn_rate: f32,
    #[serde(default)]
    pub grow: bool,
    #[serde(default = "yes")]
    pub cap: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub snap: Option<f32>,
    #[serde(default)]
    pub reference: Reference,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub save: Option<PathBuf>,
}

fn initial() -> f32 {
    0.01
}
fn eps() -> f32 {
    0.1
}
fn margin() -> f32 {
    0.2
}
fn learn_rate() -> f32 {
    0.25
}
fn yes() -> bool {
    true
}

impl Default for MajorantSpec {
    fn default() -> Self {
        toml::from_str("").expect("every key has a default")
    }
}

impl MajorantSpec {
    /// A grid majorant from `source`, every other key at its default.
    pub fn grid(source: Source) -> MajorantSpec {
        MajorantSpec {
            kind: Kind::Grid,
            source,
            ..Default::default()
        }
    }

    /// Checks every key's value on its own (what depends on the medium is checked when the
    /// majorant is built).
    pub fn validate(&self) -> Result<()> {
        const K: &str = "render.majorant";
        if let Some(v) = self.value {
            check(
                v.is_finite() && v >= 0.0,
                &format!("{K}.value"),
                "finite and non-negative",
                v,
            )?;
        }
        if let Some(r) = self.resolution {
            let axes = match r {
                ResolutionSpec::Longest(n) => [n; 3],
                ResolutionSpec::Axes(a) => a,
            };
            check(
                axes.iter().all(|n| (1..=MAX_CELLS_PER_AXIS).contains(n)),
                &format!("{K}.resolution"),
                "between 1 and 1024 cells per axis",
                r,
            )?;
        }
        if let Some(h) = self.voxel_size {
            check(
                h > 0.0 && h.is_finite(),
                &format!("{K}.voxel_size"),
                "positive",
                h,
            )?;
        }
        check(
            self.initial > 0.0 && self.initial.is_finite(),
            &format!("{K}.initial"),
            "positive (a cell at 0 is never sampled and never learns)",
            self.initial,
        )?;
        if let Some(p) = self.pilot {
            check(
                p <= 4096,
                &format!("{K}.pilot"),
                "at most 4096 lookups per cell",
                p,
            )?;
        }
        for (key, v) in [("eps", self.eps), ("margin", self.margin)] {
            check(
                v >= 0.0 && v.is_finite(),
                &format!("{K}.{key}"),
                "finite and non-negative",
                v,
            )?;
        }
        check(
            (0.0..=1.0).contains(&self.learn_rate),
            &format!("{K}.learn_rate"),
            "within [0, 1]",
            self.learn_rate,
        )?;
        if let Some(s) = self.snap {
            check(
                s > 0.0 && s <= 1.0,
                &format!("{K}.snap"),
                "within (0, 1]",
                s,
            )?;
        }
        Ok(())
    }
}
