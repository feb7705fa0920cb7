//! A uniform grid of majorant cells over the medium's bounds, built in parallel from a
//! per-cell function, and walked along a ray by 3D DDA (Amanatides and Woo 1987), yielding
//! one segment per non-zero cell, with no allocation per step.

use super::Segment;
use crate::bbox::Aabb;
use glam::{UVec3, Vec3};
use rayon::prelude::*;

#[derive(Clone, Debug)]
pub struct MajorantGrid {
    pub bounds: Aabb,
    pub res: UVec3,
    cell_size: Vec3,
    /// One majorant of sigma_t per cell, x fastest.
    pub values: Vec<f32>,
}

impl MajorantGrid {
    /// A grid whose cell `c` holds `f(state, c, box of c)`, evaluated in parallel with one
    /// `init()` state per worker.
    pub fn from_fn<S>(
        bounds: Aabb,
        res: UVec3,
        init: impl Fn() -> S + Sync + Send,
        f: impl Fn(&mut S, u32, Aabb) -> f32 + Sync + Send,
    ) -> MajorantGrid {
        let mut g = MajorantGrid::constant(bounds, res, 0.0);
        g.values = (0..g.len() as u32)
            .into_par_iter()
            .map_init(&init, |s, c| f(s, c, g.cell_box(c)))
            .collect();
        g
    }

    /// A grid whose cell holds `f(box of the cell)`, evaluated in parallel; the first error
    /// any cell meets.
    pub fn try_from_fn(
        bounds: Aabb,
        res: UVec3,
        f: impl Fn(Aabb) -> anyhow::Result<f32> + Sync + Send,
    ) -> anyhow::Result<MajorantGrid> {
        let failed = std::sync::Mutex::new(None);
        let g = MajorantGrid::from_fn(
            bounds,
            res,
            || (),
            |_, _, b| {
                f(b).unwrap_or_else(|e| {
                    failed.lock().expect("not poisoned").get_or_insert(e);
                    f32::NAN
                })
            },
        );
        match failed.into_inner().expect("not poisoned") {
            Some(e) => Err(e),
            None => Ok(g),
        }
    }

    pub fn constant(bounds: Aabb, res: UVec3, value: f32) -> MajorantGrid {
        let n = (res.x * res.y * res.z) as usize;
        MajorantGrid {
            bounds,
            res,
            cell_size: (bounds.max - bounds.min) / res.as_vec3(),
            values: vec![value; n],
        }
    }

    pub fn len(&self) -> usize {
        (self.res.x * self.res.y * self.res.z) as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn index(&self, c: UVec3) -> u32 {
        (c.z * self.res.y + c.y) * self.res.x + c.x
    }

    pub fn coords(&self, i: u32) -> UVec3 {
        UVec3::new(
            i % self.res.x,
            (i / self.res.x) % self.res.y,
            i / (self.res.x * self.res.y),
        )
    }

    pub fn cell_box(&self, i: u32) -> Aabb {
        let c = self.coords(i).as_vec3();
        Aabb::new(
            self.bounds.min + c * self.cell_size,
            self.bounds.min + (c + 1.0) * self.cell_size,
        )
    }

    /// The cell containing `p` (clamped into the grid).
    pub fn cell_of(&self, p: Vec3) -> UVec3 {
        let c = ((p - self.bounds.min) / self.cell_size).floor();
        c.max(Vec3::ZERO).min((self.res - 1).as_vec3()).as_uvec3()
    }

    /// The non-zero cells crossed by `o + t d` for t in [t0, t1] (inside the bounds), in order.
    pub fn walk(&self, o: Vec3, d: Vec3, t0: f32, t1: f32) -> Dda<'_> {
        let cell = self.cell_of(o + t0 * d);
        let inv = d.recip();
        let step = d.signum().as_ivec3();
        // Distance along the ray to the next boundary on each axis, and between boundaries.
        let next_edge = self.bounds.min
            + (cell.as_vec3() + Vec3::select(d.cmpgt(Vec3::ZERO), Vec3::ONE, Vec3::ZERO))
                * self.cell_size;
        let t_next = Vec3::select(d.cmpeq(Vec3::ZERO), Vec3::INFINITY, (next_edge - o) * inv);
        let delta = Vec3::select(
            d.cmpeq(Vec3::ZERO),
            Vec3::INFINITY,
            (self.cell_size * inv).abs(),
        );
        Dda {
            grid: self,
            cell: cell.as_ivec3(),
            step,
            t: t0,
            t1,
            t_next,
            delta,
        }
    }
}

/// The state of one DDA walk.
pub struct Dda<'a> {
    grid: &'a MajorantGrid,
    cell: glam::IVec3,
    step: glam::IVec3,
    t: f32,
    t1: f32,
    t_next: Vec3,
    delta: Vec3,
}

impl Iterator for Dda<'_> {
    type Item = Segment;

    #[inline]
    fn next(&mut self) -> Option<Segment> {
        let res = self.grid.res.as_ivec3();
        while self.t < self.t1
            && self.cell.cmpge(glam::IVec3::ZERO).all()
            && self.cell.cmplt(res).all()
        {
            let axis = if self.t_next.x < self.t_next.y {
                if self.t_next.x < self.t_next.z { 0 } else { 2 }
            } else if self.t_next.y < self.t_next.z {
                1
            } else {
                2
            };
            let index = self.grid.index(self.cell.as_uvec3());
            let seg = Segment {
                t0: self.t,
                t1: self.t_next[axis].min(self.t1),
                maj: self.grid.values[index as usize],
                cell: index,
            };
            self.t = self.t_next[axis];
            self.t_next[axis] += self.delta[axis];
            self.cell[axis] += self.step[axis];
            if seg.maj > 0.0 && seg.t1 > seg.t0 {
                return Some(seg);
            }
        }
        None
    }
}
