//! Shapes: masks that bound a medium. Value 1 inside, 0 outside, easing to 0 over the `edge`
//! distance inside the surface.
//!
//! ```toml
//! [density.nodes.ball]
//! kind = "sphere"
//! center = [0.0, 0.0, 0.0]
//! radius = 1.0
//! edge = 0.2
//! ```
//! Kinds: `sphere` and `box` (their keys are [`SphereSpec`]'s and [`BoxSpec`]'s).
//!
//! Ranges: the signed distances reachable from a box, mapped through the (monotonic) profile.

use super::arith::smoothstep;
use super::{Field, FieldEval, Node, check, finite};
use crate::bbox::{Aabb, Interval};
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `kind = "sphere"`: 1 inside a ball, 0 outside.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SphereSpec {
    /// The centre, in world units.
    #[serde(default)]
    pub center: [f32; 3],
    /// The radius, in world units.
    pub radius: f32,
    /// The distance inside the surface over which the value eases from 1 to 0.
    #[serde(default)]
    pub edge: f32,
}

/// `kind = "box"`: 1 inside an axis-aligned box, 0 outside.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// The centre, in world units.
    #[serde(default)]
    pub center: [f32; 3],
    /// The full widths `[x, y, z]`, in world units.
    pub size: [f32; 3],
    /// The distance inside the surface over which the value eases from 1 to 0.
    #[serde(default)]
    pub edge: f32,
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

impl SphereSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "center", &self.center)?;
        check(
            self.radius > 0.0 && self.radius.is_finite(),
            node,
            "radius",
            "positive",
            self.radius,
        )?;
        check_edge(node, self.edge)
    }
    pub fn node(&self) -> ShapeNode {
        ShapeNode {
            shape: Shape::Sphere {
                center: Vec3::from(self.center),
                radius: self.radius,
            },
            edge: self.edge,
        }
    }
}

impl BoxSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        finite(node, "center", &self.center)?;
        for s in self.size {
            check(
                s > 0.0 && s.is_finite(),
                node,
                "size",
                "positive on every axis",
                s,
            )?;
        }
        check_edge(node, self.edge)
    }
    pub fn node(&self) -> ShapeNode {
        ShapeNode {
            shape: Shape::Box {
                center: Vec3::from(self.center),
                half: Vec3::from(self.size) * 0.5,
            },
            edge: self.edge,
        }
    }
}

/// A shape's value as a function of signed distance `d`: 1 inside, easing to 0 at the surface.
fn profile(d: f32, edge: f32) -> f32 {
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
pub struct ShapeNode {
    shape: Shape,
    edge: f32,
}

impl Node for ShapeNode {
    fn support(&self, _: &Field) -> Aabb {
        self.shape.bounds()
    }
    fn eval(&self, _: &mut FieldEval, p: Vec3) -> f32 {
        profile(self.shape.distance(p), self.edge)
    }
    fn range(&self, _: &Field, b: &Aabb) -> Result<Interval> {
        Ok(self
            .shape
            .distance_range(b)
            .map_monotonic(|d| profile(d, self.edge)))
    }
}
