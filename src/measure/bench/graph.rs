//! `bench graph`: ns per octave of fractal noise (the octave kernel against the one-octave
//! reference), ns per density-graph evaluation, and bake time and memory at two voxel sizes.

use super::lookups::{lookup_points, ns_per_lookup};
use crate::field::Field;
use crate::field::noise::{Fractal, FractalNoise};
use crate::scene::Scene;
use anyhow::Result;
use glam::Vec3;
use std::path::Path;
use std::time::Instant;

/// The graph of the scene at `path`: `n` evaluations, then bakes at its default voxel size
/// and half of it.
pub fn run(path: &Path, n: usize) -> Result<()> {
    let field = Scene::load(path)?.field_at(crate::vdb::Precision::Full)?;
    octaves(n);
    eval(&field, n)?;
    let h = field.bake_voxel();
    bake(&field, &[h, h / 2.0])
}

/// ns per density-graph evaluation at points along rays through the medium, and the same
/// points' lookups in the first VDB input alone (the baseline), on one thread.
fn eval(field: &Field, n: usize) -> Result<()> {
    let s = field.support();
    let voxel = field
        .finest_voxel()
        .unwrap_or((s.max - s.min).max_element() / 100.0);
    let pts = lookup_points(s.min, s.max, voxel, n, true, 8);
    let mut best = f64::INFINITY;
    let mut e = field.evaluator();
    for _ in 0..5 {
        let t = Instant::now();
        let sum: f32 = pts.iter().map(|p| e.eval(*p)).sum();
        std::hint::black_box(sum);
        best = best.min(t.elapsed().as_nanos() as f64 / n as f64);
    }
    println!(
        "density graph eval: {best:.1} ns per eval ({} nodes, {n} points along rays, best of 5)",
        field.node_count()
    );
    Ok(())
}

/// ns per octave of fbm at 3, 5, 8 and 12 octaves, the kernel against the reference, at
/// points along rays through a box 64 noise cells wide, on one thread.
fn octaves(n: usize) {
    let pts = lookup_points(Vec3::splat(-32.0), Vec3::splat(32.0), 0.05, n, true, 9);
    for octaves in [3, 5, 8, 12] {
        let noise = FractalNoise::new(Fractal::Fbm, 1.0, octaves, 2.0, 0.5, 1.0, 0.0, 1);
        let per_octave = |f: &dyn Fn(Vec3) -> f32| ns_per_lookup(&pts, 5, f) / octaves as f64;
        let kernel = per_octave(&|p| noise.eval(p));
        let reference = per_octave(&|p| noise.eval_reference(p));
        println!(
            "fbm, {octaves} octaves: {kernel:.1} ns per octave, reference {reference:.1} ({:.2}x)",
            reference / kernel
        );
    }
}

/// Bake time and memory at each voxel size.
fn bake(field: &Field, voxel_sizes: &[f32]) -> Result<()> {
    let dir = crate::files::TempDir::new("bench")?;
    for h in voxel_sizes {
        let path = dir.path().join("bake.vdb");
        let r = crate::field::bake::bake(field, *h, &path, crate::vdb::Storage::Float)?;
        println!(
            "bake at voxel size {h}: {:.3} s, {} active voxels, {:.1} MiB voxel data, {:.1} MiB file, {:.0} ns per active voxel",
            r.seconds,
            r.active_voxels,
            r.voxel_bytes as f64 / 1048576.0,
            r.file_bytes as f64 / 1048576.0,
            r.seconds * 1e9 / r.active_voxels.max(1) as f64
        );
    }
    Ok(())
}
