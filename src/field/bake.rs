//! Baking: the density graph evaluated at the voxel centres of a sparse grid (8^3 blocks,
//! skipping those whose conservative range is exactly zero) and written as a VDB fog volume.
//! A baked file is usable as a `vdb` node: every scene has a baked twin.

use super::Field;
use crate::bbox::{Aabb, Interval};
use crate::vdb::{Storage, VdbWriter};
use anyhow::{Result, bail};
use glam::{DMat4, DVec3, IVec3, Vec3};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

const BLOCK: i32 = 8;

/// What a bake did.
#[derive(Clone, Debug)]
pub struct BakeReport {
    pub voxel_size: f32,
    pub blocks_total: usize,
    pub blocks_skipped_by_range: usize,
    pub leaves: usize,
    pub active_voxels: u64,
    pub seconds: f64,
    /// Memory of the baked voxel data (leaf buffers), the grid's resident size.
    pub voxel_bytes: u64,
    pub file_bytes: u64,
}

/// A density value as stored: densities are non-negative and finite.
pub fn sanitize(v: f32) -> f32 {
    if v > 0.0 && v.is_finite() { v } else { 0.0 }
}

/// The world position of voxel `i` in a bake of voxel size `h` (voxel centres at i * h).
pub fn voxel_center(i: IVec3, h: f32) -> Vec3 {
    i.as_vec3() * h
}

/// Evaluates one 8^3 block (z fastest), or `None` where it is all zero.
fn bake_block(
    field: &Field,
    eval: &mut super::FieldEval,
    origin: IVec3,
    h: f32,
) -> (bool, Option<Vec<f32>>) {
    let b = Aabb::new(
        voxel_center(origin, h),
        voxel_center(origin + (BLOCK - 1), h),
    );
    if field
        .range(&b)
        .map(|r| r == Interval::point(0.0))
        .unwrap_or(false)
    {
        return (true, None);
    }
    let mut values = Vec::with_capacity((BLOCK * BLOCK * BLOCK) as usize);
    for x in 0..BLOCK {
        for y in 0..BLOCK {
            for z in 0..BLOCK {
                values.push(sanitize(
                    eval.eval(voxel_center(origin + IVec3::new(x, y, z), h)),
                ));
            }
        }
    }
    (false, values.iter().any(|v| *v != 0.0).then_some(values))
}

/// Bakes `field` at voxel size `h` into `path` (grid name "density").
pub fn bake(field: &Field, h: f32, path: &Path, storage: Storage) -> Result<BakeReport> {
    if !(h > 0.0 && h.is_finite()) {
        bail!("the bake voxel size must be positive and finite (got {h})");
    }
    let start = Instant::now();
    let support = field.support();
    let mut writer = VdbWriter::default();
    writer.add_grid(
        "density",
        DMat4::from_scale(DVec3::splat(h as f64)),
        storage,
    )?;
    writer.set_metadata("creator", "nulltrack bake");
    let mut origins = Vec::new();
    if !support.is_empty() {
        let lo = (support.min / h).floor().as_ivec3();
        let hi = (support.max / h).ceil().as_ivec3();
        let count = (hi - lo).as_dvec3() / BLOCK as f64;
        if count.x * count.y * count.z > 1e8 {
            bail!(
                "the bake voxel size {h} is too fine for a medium of size {}: over 5e10 voxels",
                support.max - support.min
            );
        }
        let first = lo.div_euclid(IVec3::splat(BLOCK)) * BLOCK;
        for x in (first.x..=hi.x).step_by(BLOCK as usize) {
            for y in (first.y..=hi.y).step_by(BLOCK as usize) {
                for z in (first.z..=hi.z).step_by(BLOCK as usize) {
                    origins.push(IVec3::new(x, y, z));
                }
            }
        }
    }
    let (mut skipped, mut leaves, mut active) = (0, 0, 0u64);
    // Bounded memory: evaluate a chunk of blocks in parallel, then hand it to the writer.
    for chunk in origins.chunks(4096) {
        let baked: Vec<(IVec3, bool, Option<Vec<f32>>)> = chunk
            .par_iter()
            .map_init(
                || field.evaluator(),
                |e, o| {
                    let (skip, v) = bake_block(field, e, *o, h);
                    (*o, skip, v)
                },
            )
            .collect();
        for (origin, skip, values) in baked {
            skipped += skip as usize;
            if let Some(values) = values {
                leaves += 1;
                active += values.iter().filter(|v| **v != 0.0).count() as u64;
                writer.set_block(origin, IVec3::splat(BLOCK), &values)?;
            }
        }
    }
    writer.write(path)?;
    Ok(BakeReport {
        voxel_size: h,
        blocks_total: origins.len(),
        blocks_skipped_by_range: skipped,
        leaves,
        active_voxels: active,
        seconds: start.elapsed().as_secs_f64(),
        voxel_bytes: leaves as u64 * (BLOCK * BLOCK * BLOCK) as u64 * 4,
        file_bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    })
}
