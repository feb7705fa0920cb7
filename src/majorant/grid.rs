//! The cell grid: a uniform grid of cells over the medium's bounds, built in parallel from a
//! per-cell function, and walked along a ray by 3D DDA (Amanatides and Woo 1987), yielding
//! one segment per non-zero cell, with no allocation per step; and the one rule for its
//! resolution where none is given, which majorants and the emission light share.

use super::Segment;
use crate::bbox::Aabb;
use glam::{UVec3, Vec3};
use rayon::prelude::*;

/// Voxels of the finest VDB input a cell spans where a grid's resolution is not given.
pub const VOXELS_PER_CELL: f32 = 4.0;
/// Cells along the longest axis where a grid's resolution is not given: at most this many
/// with VDB inputs, exactly this many without. Past it a cell's DDA step costs more than the
/// tighter majorant saves (`nulltrack bench majorants`, docs/measurements.md).
pub const DEFAULT_CELLS: u32 = 64;

/// The one rule for a cell grid over a box of `extent` whose resolution is not given (every
/// majorant grid, the emission light's): cells of `VOXELS_PER_CELL` of the finest VDB input's
/// voxels, at most `DEFAULT_CELLS` along an axis; `DEFAULT_CELLS` along the longest axis
/// without VDB inputs.
pub fn default_resolution(extent: Vec3, finest_voxel: Option<f32>) -> UVec3 {
    match finest_voxel {
        Some(v) => {
            let cell = (VOXELS_PER_CELL * v).max(extent.max_element() / DEFAULT_CELLS as f32);
            (extent / cell).ceil().max(Vec3::ONE).as_uvec3()
        }
        None => along_longest(extent, DEFAULT_CELLS),
    }
}

/// Cubic cells, `n` along the longest axis of `extent`.
pub fn along_longest(extent: Vec3, n: u32) -> UVec3 {
    let cell = extent.max_element() / n as f32;
    (extent / cell).ceil().max(Vec3::ONE).as_uvec3()
}

/// A uniform grid of per-cell values over a box: the majorants' (one majorant of sigma_t a
/// cell) and the emission light's (one bound of the emission a cell).
#[derive(Clone, Debug)]
pub struct CellGrid {
    pub bounds: Aabb,
    pub res: UVec3,
    cell_size: Vec3,
    /// One value per cell, x fastest.
    pub values: Vec<f32>,
}

impl CellGrid {
    /// A grid whose cell `c` holds `f(state, c, box of c)`, evaluated in parallel with one
    /// `init()` state per worker.
    pub fn from_fn<S>(
        bounds: Aabb,
        res: UVec3,
        init: impl Fn() -> S + Sync + Send,
        f: impl Fn(&mut S, u32, Aabb) -> f32 + Sync + Send,
    ) -> CellGrid {
        let mut g = CellGrid::constant(bounds, res, 0.0);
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
    ) -> anyhow::Result<CellGrid> {
        let failed = std::sync::Mutex::new(None);
        let g = CellGrid::from_fn(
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

    pub fn constant(bounds: Aabb, res: UVec3, value: f32) -> CellGrid {
        let n = (res.x * res.y * res.z) as usize;
        CellGrid {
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
        let strides = [1, self.res.x as i64, (self.res.x * self.res.y) as i64];
        let (mut stride, mut left) = ([0i64; 3], [0u32; 3]);
        for a in 0..3 {
            (stride[a], left[a]) = if d[a] > 0.0 {
                (strides[a], self.res[a] - 1 - cell[a])
            } else {
                (-strides[a], cell[a])
            };
        }
        Dda {
            values: &self.values,
            index: self.index(cell) as i64,
            stride,
            left,
            t: t0,
            t1,
            t_next: t_next.to_array(),
            delta: delta.to_array(),
        }
    }
}

/// The state of one DDA walk: the cell's index, stepped by each axis's stride, and the cells
/// left along each axis before the walk leaves the grid.
pub struct Dda<'a> {
    values: &'a [f32],
    index: i64,
    stride: [i64; 3],
    left: [u32; 3],
    t: f32,
    t1: f32,
    t_next: [f32; 3],
    delta: [f32; 3],
}

impl Iterator for Dda<'_> {
    type Item = Segment;

    #[inline]
    fn next(&mut self) -> Option<Segment> {
        while self.t < self.t1 {
            let [x, y, z] = self.t_next;
            let axis = if x < y {
                if x < z { 0 } else { 2 }
            } else if y < z {
                1
            } else {
                2
            };
            let (t0, exit) = (self.t, self.t_next[axis]);
            let (maj, cell) = (self.values[self.index as usize], self.index as u32);
            if self.left[axis] == 0 {
                // The last cell along this axis: the walk ends with it.
                self.t = f32::INFINITY;
            } else {
                self.t = exit;
                self.t_next[axis] += self.delta[axis];
                self.left[axis] -= 1;
                self.index += self.stride[axis];
            }
            // (Not `min`, whose NaN rule cost a spill a cell: where a distance is NaN, a
            // subnormal direction from a cell's face, `<` picks `t1` as `min` would.)
            let t1 = if exit < self.t1 { exit } else { self.t1 };
            if maj > 0.0 && t1 > t0 {
                return Some(Segment { t0, t1, maj, cell });
            }
        }
        None
    }
}
