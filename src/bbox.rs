//! Axis-aligned boxes and value intervals: the supports and conservative ranges of fields.

use glam::{Affine3A, Vec3};

/// An axis-aligned box; `min > max` on some axis means empty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };
    pub const EVERYWHERE: Aabb = Aabb {
        min: Vec3::NEG_INFINITY,
        max: Vec3::INFINITY,
    };

    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn is_finite(&self) -> bool {
        self.is_empty() || (self.min.is_finite() && self.max.is_finite())
    }

    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb::new(self.min.min(o.min), self.max.max(o.max))
    }

    pub fn intersect(&self, o: &Aabb) -> Aabb {
        let b = Aabb::new(self.min.max(o.min), self.max.min(o.max));
        if b.is_empty() { Aabb::EMPTY } else { b }
    }

    pub fn overlaps(&self, o: &Aabb) -> bool {
        !self.intersect(o).is_empty()
    }

    /// Grown by `d` on every side (per axis).
    pub fn expand(&self, d: Vec3) -> Aabb {
        if self.is_empty() {
            *self
        } else {
            Aabb::new(self.min - d, self.max + d)
        }
    }

    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    pub fn half_size(&self) -> Vec3 {
        0.5 * (self.max - self.min)
    }

    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// The parametric range `[t0, t1]` (with `t0 >= 0`) where the ray `o + t d` is inside.
    pub fn intersect_ray(&self, o: Vec3, d: Vec3) -> Option<(f32, f32)> {
        let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
        for a in 0..3 {
            if d[a] == 0.0 {
                // Parallel to the slab: inside it (faces included) or never.
                if o[a] < self.min[a] || o[a] > self.max[a] {
                    return None;
                }
                continue;
            }
            let (ta, tb) = ((self.min[a] - o[a]) / d[a], (self.max[a] - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        (t0 <= t1 && !self.is_empty()).then_some((t0, t1))
    }

    /// The bounding box of this box mapped by `m`.
    pub fn transformed(&self, m: &Affine3A) -> Aabb {
        if self.is_empty() || !self.is_finite() {
            return if self.is_empty() {
                *self
            } else {
                Aabb::EVERYWHERE
            };
        }
        (0..8).fold(Aabb::EMPTY, |b, n| {
            let c = Vec3::new(
                if n & 4 != 0 { self.max.x } else { self.min.x },
                if n & 2 != 0 { self.max.y } else { self.min.y },
                if n & 1 != 0 { self.max.z } else { self.min.z },
            );
            let p = m.transform_point3(c);
            Aabb::new(b.min.min(p), b.max.max(p))
        })
    }
}

/// A closed interval of values, `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub lo: f32,
    pub hi: f32,
}

impl Interval {
    pub fn new(lo: f32, hi: f32) -> Self {
        Interval { lo, hi }
    }

    pub fn point(v: f32) -> Self {
        Interval { lo: v, hi: v }
    }

    pub fn contains(&self, v: f32) -> bool {
        self.lo <= v && v <= self.hi
    }

    pub fn union(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    pub fn min(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.min(o.hi))
    }

    pub fn max(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.max(o.hi))
    }

    /// The image under a monotonic function (either direction).
    pub fn map_monotonic(self, f: impl Fn(f32) -> f32) -> Interval {
        let (a, b) = (f(self.lo), f(self.hi));
        Interval::new(a.min(b), a.max(b))
    }

    pub fn intersect(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.min(o.hi))
    }
}

impl std::ops::Add for Interval {
    type Output = Interval;
    fn add(self, o: Interval) -> Interval {
        Interval::new(self.lo + o.lo, self.hi + o.hi)
    }
}

impl std::ops::Sub for Interval {
    type Output = Interval;
    fn sub(self, o: Interval) -> Interval {
        Interval::new(self.lo - o.hi, self.hi - o.lo)
    }
}

impl std::ops::Mul for Interval {
    type Output = Interval;
    fn mul(self, o: Interval) -> Interval {
        let p = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        Interval::new(
            p.into_iter().fold(f32::INFINITY, f32::min),
            p.into_iter().fold(f32::NEG_INFINITY, f32::max),
        )
    }
}
