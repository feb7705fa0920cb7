//! `nulltrack export-vol`: a VDB grid as a dense Mitsuba 3 `.vol` grid, for cross-checks
//! against Mitsuba's `gridvolume` (which maps the grid onto its box with cell-centred voxels
//! and clamps at the border, so the export pads the active box with one voxel of zeros).

use crate::files::atomic::write_atomic;
use crate::vdb::VdbFile;
use anyhow::{Result, bail};
use glam::{DVec3, IVec3, Vec3};
use std::io::Write;
use std::path::Path;

/// What was exported: the resolution and the world box the voxels' cells fill.
pub struct VolExport {
    pub resolution: IVec3,
    pub world_min: Vec3,
    pub world_max: Vec3,
}

pub fn export_vol(file: &Path, grid: &str, out: &Path) -> Result<VolExport> {
    let vdb = VdbFile::open(file)?;
    let scalar = vdb.scalar_grid(grid)?;
    let info = vdb.grid_info(grid)?;
    let m = info.index_to_world();
    let axis_aligned = m.x_axis.y == 0.0
        && m.x_axis.z == 0.0
        && m.y_axis.x == 0.0
        && m.y_axis.z == 0.0
        && m.z_axis.x == 0.0
        && m.z_axis.y == 0.0;
    if info.empty || !axis_aligned {
        bail!(
            "{}: grid '{grid}' must be non-empty with an axis-aligned transform to export as .vol",
            file.display()
        );
    }
    let lo = IVec3::new(info.index_min.x, info.index_min.y, info.index_min.z) - 1;
    let hi = IVec3::new(info.index_max.x, info.index_max.y, info.index_max.z) + 1;
    let res = hi - lo + 1;
    let mut sampler = scalar.sampler();
    let mut data = Vec::with_capacity((res.x * res.y * res.z) as usize);
    // x varies fastest in .vol files.
    for z in lo.z..=hi.z {
        for y in lo.y..=hi.y {
            for x in lo.x..=hi.x {
                let p = m
                    .transform_point3(DVec3::new(x as f64, y as f64, z as f64))
                    .as_vec3();
                data.push(sampler.sample(p));
            }
        }
    }
    let world_min = m.transform_point3(lo.as_dvec3() - 0.5).as_vec3();
    let world_max = m.transform_point3(hi.as_dvec3() + 0.5).as_vec3();
    let (wmin, wmax) = (world_min.min(world_max), world_min.max(world_max));
    write_atomic(out, |tmp| {
        let mut f = std::io::BufWriter::new(std::fs::File::create(tmp)?);
        f.write_all(b"VOL\x03")?;
        for v in [1, res.x, res.y, res.z, 1] {
            f.write_all(&v.to_le_bytes())?;
        }
        for v in [wmin.x, wmin.y, wmin.z, wmax.x, wmax.y, wmax.z] {
            f.write_all(&v.to_le_bytes())?;
        }
        for v in &data {
            f.write_all(&v.to_le_bytes())?;
        }
        Ok(f.flush()?)
    })?;
    Ok(VolExport {
        resolution: res,
        world_min: wmin,
        world_max: wmax,
    })
}
