//! Sockets: a medium or emission key that takes a number or the name of a density graph node
//! (read at each point), like a Principled Volume input that may be linked. The nodes become
//! extra outputs of the compiled field (`Field::compile_with`), numbered from 1 in the order
//! the scene lists them.

use super::{Field, FieldEval};
use crate::bbox::Aabb;
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A number, or the name of a density graph node read at each point.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Input {
    /// A constant.
    Value(f32),
    /// The name of a node of `[density.nodes]`.
    Node(String),
}

/// An input bound to the field: a constant, or output `k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Source {
    Value(f32),
    Output(usize),
}

impl Input {
    /// The node it names, if any.
    pub fn node(&self) -> Option<&str> {
        match self {
            Input::Node(n) => Some(n),
            Input::Value(_) => None,
        }
    }

    /// Binds it: a node takes the output number `*next`, which then moves on.
    pub fn bind(&self, next: &mut usize) -> Source {
        match self {
            Input::Value(v) => Source::Value(*v),
            Input::Node(_) => {
                let k = *next;
                *next += 1;
                Source::Output(k)
            }
        }
    }
}

impl Source {
    /// The value at `p`, and whether it was negative or not finite (then read as 0).
    #[inline]
    pub fn read(self, ev: &mut FieldEval, p: Vec3) -> (f32, bool) {
        let v = match self {
            Source::Value(v) => v,
            Source::Output(k) => ev.output(k, p),
        };
        if v >= 0.0 && v.is_finite() {
            (v, false)
        } else {
            (0.0, true)
        }
    }

    /// The largest value it can read over a box (0 where it reads only negative values, which
    /// count as 0).
    pub fn upper_bound(self, field: &Field, b: &Aabb) -> Result<f32> {
        let hi = match self {
            Source::Value(v) => v,
            Source::Output(k) => field.output_range(k, b)?.hi,
        };
        Ok(hi.max(0.0))
    }
}
