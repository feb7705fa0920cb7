//! The medium's emission as a light: a grid of per-cell bounds of `sigma_a * Le` over the
//! medium's bounds (interval arithmetic on the density graph, `Medium::emission_bound`),
//! sampled in proportion to each cell's bound times its volume, uniformly within the cell.
//! Next-event estimation at a scattering event picks a point by it; the integrator weighs it
//! against the emission tracking collects (`render::integrator`). The grid steers sampling
//! only: where a bound is loose or missing (0, or not finite: counted as 0) the estimate
//! stays unbiased, tracking then carries the weight there.

use crate::majorant::grid::{self, CellGrid};
use crate::medium::Medium;
use anyhow::{Context, Result};
use glam::Vec3;

pub struct VolumeLight {
    /// Each cell's bound of `sigma_a * Le` (0 where it emits nothing).
    grid: CellGrid,
    /// The cells that emit, and the running sum of their bounds (the last is the total).
    cells: Vec<u32>,
    cdf: Vec<f64>,
    /// Each cell's density of a point per unit volume: its bound / (total bound x cell
    /// volume), computed in double precision.
    density: Vec<f32>,
}

impl VolumeLight {
    /// The medium's emission as a light; `None` where nothing emits.
    pub fn new(medium: &Medium) -> Result<Option<VolumeLight>> {
        if medium.emission.is_none() || medium.bounds.is_empty() {
            return Ok(None);
        }
        let extent = medium.bounds.max - medium.bounds.min;
        let res = grid::default_resolution(extent, medium.field.finest_voxel());
        let grid = CellGrid::try_from_fn(medium.bounds, res, |b| {
            let v = medium.emission_bound(&b)?;
            Ok(if v.is_finite() && v > 0.0 { v } else { 0.0 })
        })
        .context("bounding the emission for sampling it as a light")?;
        let (mut cells, mut cdf, mut total) = (Vec::new(), Vec::new(), 0.0f64);
        for (i, v) in grid.values.iter().enumerate() {
            if *v > 0.0 {
                total += *v as f64;
                cells.push(i as u32);
                cdf.push(total);
            }
        }
        if cells.is_empty() {
            return Ok(None);
        }
        let b = grid.cell_box(0);
        let volume = (b.max - b.min).element_product() as f64;
        let density = grid
            .values
            .iter()
            .map(|v| (*v as f64 / (total * volume)) as f32)
            .collect();
        Ok(Some(VolumeLight {
            density,
            grid,
            cells,
            cdf,
        }))
    }

    /// A point, with its density per unit volume, from `u` and `v` uniform in [0, 1).
    pub fn sample(&self, u: f32, v: Vec3) -> (Vec3, f32) {
        let total = self.cdf[self.cdf.len() - 1];
        let target = u as f64 * total;
        let k = self
            .cdf
            .partition_point(|c| *c <= target)
            .min(self.cells.len() - 1);
        let b = self.grid.cell_box(self.cells[k]);
        let p = b.min + v * (b.max - b.min);
        // The density of the cell `p` lies in (a point rounded onto a face belongs to one).
        (p, self.pdf(p))
    }

    /// The density [`VolumeLight::sample`] picks `p` with, per unit volume.
    pub fn pdf(&self, p: Vec3) -> f32 {
        if !self.grid.bounds.contains(p) {
            return 0.0;
        }
        let c = self.grid.index(self.grid.cell_of(p));
        self.density[c as usize]
    }

    /// The grid of per-cell bounds.
    pub fn grid(&self) -> &CellGrid {
        &self.grid
    }
}
