//! The majorant grid on disk (`NTMAJ001`: what `render.majorant.save` and `nulltrack learn`
//! write and partial renders carry), loading it, a frame's warm start from the previous
//! frame's, and the farm's merge of workers' grids by cell-wise maximum.

use super::grid::CellGrid;
use super::{MAX_STEPS_PER_CELL, Majorant, absurd, learn};
use crate::bbox::Aabb;
use anyhow::{Context, Result, bail};
use glam::{UVec3, Vec3};
use std::path::Path;

impl Majorant {
    /// The grid as bytes: `NTMAJ001`, its resolution, bounds and values (what `save` writes
    /// and partial renders carry).
    pub fn to_bytes(&self) -> Vec<u8> {
        let g = &self.grid;
        let mut bytes = b"NTMAJ001".to_vec();
        for v in g.res.to_array() {
            bytes.extend(v.to_le_bytes());
        }
        for v in g
            .bounds
            .min
            .to_array()
            .into_iter()
            .chain(g.bounds.max.to_array())
        {
            bytes.extend(v.to_le_bytes());
        }
        for v in &g.values {
            bytes.extend(v.to_le_bytes());
        }
        bytes
    }

    /// Writes the grid (to resume a render, or to start another one warm).
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes = self.to_bytes();
        crate::files::atomic::write_atomic(path, |tmp| Ok(std::fs::write(tmp, &bytes)?))
    }

    /// Replaces the values with a saved grid's (same resolution and bounds).
    pub fn load(&mut self, path: &Path) -> Result<()> {
        crate::files::check_input(path, "a majorant grid (`nulltrack learn` writes one)")?;
        let bytes = std::fs::read(path)
            .with_context(|| format!("cannot read majorant grid {}", path.display()))?;
        self.load_bytes(&bytes, &path.display().to_string())?;
        self.label += &format!(", loaded from {}", path.display());
        Ok(())
    }

    /// Replaces the values with those of a grid's bytes (`to_bytes`); `what` names them.
    pub fn load_bytes(&mut self, bytes: &[u8], what: &str) -> Result<()> {
        let (res, bounds, mut values) = parse_grid(bytes, what)?;
        if res != self.grid.res
            || !bounds.min.abs_diff_eq(self.grid.bounds.min, 1e-5)
            || !bounds.max.abs_diff_eq(self.grid.bounds.max, 1e-5)
        {
            bail!(
                "{what}: majorant grid of resolution {res} over {:?}..{:?} does not match this scene's {} over {:?}",
                bounds.min,
                bounds.max,
                self.grid.res,
                self.grid.bounds
            );
        }
        if let Some(v) = values.iter().find(|v| !v.is_finite() || **v < 0.0) {
            bail!("{what}: its majorant grid holds {v} (values must be finite and non-negative)");
        }
        // A learned grid never exceeds its cap (the bound): neither does a loaded one, so a
        // file of huge values costs no more than the bound.
        if let Some(l) = &self.learner {
            for (v, c) in values.iter_mut().zip(l.caps()) {
                *v = v.min(*c);
            }
        }
        if let Some((v, n)) = absurd(res, &bounds, values.iter().copied()) {
            bail!(
                "{what}: its majorant grid holds {v} (sigma_t), about {n:.0e} tentative \
                 collisions per cell: not a majorant of this scene (values must be finite, \
                 non-negative and below {MAX_STEPS_PER_CELL:.0e} steps per cell)"
            );
        }
        // Below the grid it replaces somewhere, it may no longer bound every voxel there.
        self.bounds_voxels &= values.iter().zip(&self.grid.values).all(|(v, o)| v >= o);
        self.grid.values = values;
        Ok(())
    }

    /// Starts a learning majorant warm from another one's grid bytes (the previous frame's,
    /// whose medium moved a little): each cell takes the previous grid's value at its centre
    /// where that is above its own start, capped by its bound. A guess, not a bound (the
    /// clamped estimator and learning take care of the rest), so it is not widened to the
    /// neighbours: that would make every cell looser. Returns how many cells it raised;
    /// nothing for a majorant that does not learn.
    pub fn warm_start(&mut self, prev: &[u8], what: &str) -> Result<u64> {
        let Some(learner) = &self.learner else {
            return Ok(0);
        };
        let (res, bounds, values) = parse_grid(prev, what)?;
        let mut old = CellGrid::constant(bounds, res, 0.0);
        old.values = values;
        let mut raised = 0;
        for (i, cap) in learner.caps().iter().enumerate() {
            let b = self.grid.cell_box(i as u32);
            let centre = (b.min + b.max) * 0.5;
            let warm = if old.bounds.contains(centre) {
                old.values[old.index(old.cell_of(centre)) as usize]
            } else {
                0.0
            };
            // What the previous frame settled may hold this frame's density: a guess again.
            let warm = if warm <= learn::settled(learner.initial) {
                0.0
            } else {
                warm
            };
            if warm.min(*cap) > self.grid.values[i] {
                self.grid.values[i] = warm.min(*cap);
                raised += 1;
            }
        }
        self.label += &format!(", warm-started from {what} ({raised} cells raised)");
        Ok(raised)
    }
}

/// Fails unless `bytes` are a majorant grid whose values tracking can take (a partial's saved
/// grid, before it is merged); `what` names them.
pub fn check_grid(bytes: &[u8], what: &str) -> Result<()> {
    let (res, bounds, values) = parse_grid(bytes, what)?;
    if !bounds.min.is_finite() || !bounds.max.is_finite() {
        bail!("{what}: its majorant grid's bounds are not finite");
    }
    if let Some((v, n)) = absurd(res, &bounds, values.into_iter()) {
        bail!(
            "{what}: its majorant grid holds {v} (sigma_t), about {n:.0e} tentative collisions \
             per cell (values must be finite, non-negative and below {MAX_STEPS_PER_CELL:.0e} \
             steps per cell)"
        );
    }
    Ok(())
}

/// A grid's bytes (`Majorant::to_bytes`): resolution, bounds, values; `what` names them.
fn parse_grid(bytes: &[u8], what: &str) -> Result<(UVec3, Aabb, Vec<f32>)> {
    let header = 8 + 12 + 24;
    if bytes.len() < header
        || &bytes[..8] != b"NTMAJ001"
        || !(bytes.len() - header).is_multiple_of(4)
    {
        bail!("{what}: not a majorant grid (a file `render.majorant.save` writes)");
    }
    let words: Vec<[u8; 4]> = bytes[8..]
        .chunks(4)
        .map(|c| c.try_into().expect("4 bytes"))
        .collect();
    let res = UVec3::new(
        u32::from_le_bytes(words[0]),
        u32::from_le_bytes(words[1]),
        u32::from_le_bytes(words[2]),
    );
    let f: Vec<f32> = words[3..].iter().map(|w| f32::from_le_bytes(*w)).collect();
    if res.as_u64vec3().element_product() != (f.len() - 6) as u64 {
        bail!(
            "{what}: a majorant grid of resolution {res} should hold {} cells, it holds {}",
            res.as_u64vec3().element_product(),
            f.len() - 6
        );
    }
    let bounds = Aabb::new(Vec3::from_slice(&f[0..3]), Vec3::from_slice(&f[3..6]));
    Ok((res, bounds, f[6..].to_vec()))
}

/// The cell-wise maximum of two grids' bytes (workers' learned majorants), which must share
/// resolution and bounds; `what` names the second.
pub fn merge_grids(a: &[u8], b: &[u8], what: &str) -> Result<Vec<u8>> {
    let (ra, ba, va) = parse_grid(a, "the merged majorant")?;
    let (rb, bb, vb) = parse_grid(b, what)?;
    if ra != rb || !ba.min.abs_diff_eq(bb.min, 1e-5) || !ba.max.abs_diff_eq(bb.max, 1e-5) {
        bail!(
            "{what}: its majorant grid ({rb} cells over {bb:?}) differs from the others' ({ra} over {ba:?})"
        );
    }
    let mut out = a[..8 + 12 + 24].to_vec();
    for (x, y) in va.iter().zip(&vb) {
        out.extend(x.max(*y).to_le_bytes());
    }
    Ok(out)
}
