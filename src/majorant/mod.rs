//! Majorants: what tracking may assume is an upper bound of sigma_t, as segments along a ray
//! `(t0, t1, majorant)`. Tracking walks the segments; it never sees how they were built.

use crate::scene::{MajorantSpec, check};
use anyhow::{Result, bail};

/// One stretch of a ray with a constant majorant; `cell` names the majorant cell it lies in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub t0: f32,
    pub t1: f32,
    pub maj: f32,
    pub cell: u32,
}

#[derive(Clone, Debug)]
pub enum Majorant {
    /// One value for the whole medium.
    Global(f32),
}

/// The segments of one ray (an enum, so the tracking loop stays monomorphic).
pub enum Segments {
    Single(Option<Segment>),
}

impl Iterator for Segments {
    type Item = Segment;
    #[inline]
    fn next(&mut self) -> Option<Segment> {
        match self {
            Segments::Single(s) => s.take(),
        }
    }
}

impl Majorant {
    /// Builds the majorant a scene asks for; `bound` is the conservative bound of sigma_t
    /// over the medium (exact for a pure VDB medium).
    pub fn new(spec: &MajorantSpec, bound: f32) -> Result<Majorant> {
        match spec.kind.as_str() {
            "global" => {
                let v = spec.value.unwrap_or(bound);
                check(
                    v.is_finite() && v >= 0.0,
                    "render.majorant.value",
                    "finite and non-negative",
                    v,
                )?;
                Ok(Majorant::Global(v))
            }
            other => bail!("scene key 'render.majorant.kind' must be \"global\" (got {other:?})"),
        }
    }

    /// The segments of the ray between `t0` and `t1` (the medium's bounds).
    #[inline]
    pub fn segments(&self, t0: f32, t1: f32) -> Segments {
        match self {
            Majorant::Global(maj) => Segments::Single(Some(Segment {
                t0,
                t1,
                maj: *maj,
                cell: 0,
            })),
        }
    }

    pub fn describe(&self) -> String {
        match self {
            Majorant::Global(v) => format!("global {v}"),
        }
    }
}
