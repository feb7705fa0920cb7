//! `bench graph`: ns per octave of fractal noise (the octave kernel against the one-octave
//! reference), ns per density-graph evaluation, and bake time and memory at two voxel sizes.

use super::lookups::{lookup_points, ns_per_lookup};
use crate::field::Field;
use crate::field::noise::{Fractal, FractalNoise};
use crate::measure::report::Report;
use crate::scene::Scene;
use anyhow::Result;
use glam::Vec3;
use std::path::Path;
use std::time::Instant;

/// The graph of the scene at `path`: `n` evaluations, then bakes at its default voxel size
/// and half of it.
pub fn run(path: &Path, n: usize) -> Result<Report> {
    let field = Scene::load(path)?.field_at(crate::vdb::Precision::Full)?;
    let mut r = Report::default();
    octaves(n, &mut r);
    eval(&field, path, n, &mut r);
    let h = field.bake_voxel();
    bake(&field, &[h, h / 2.0], &mut r)?;
    Ok(r)
}

/// ns per density-graph evaluation at points along rays through the medium, and the same
/// points' lookups in the first VDB input alone (the baseline), on one thread.
fn eval(field: &Field, path: &Path, n: usize, r: &mut Report) {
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
    r.text(format!(
        "{}'s density graph: {best:.1} ns per eval ({} nodes, {n} points along rays, best of 5).",
        path.display(),
        field.node_count()
    ));
}

/// ns per octave of fbm at 3, 5, 8 and 12 octaves, the kernel against the reference, at
/// points along rays through a box 64 noise cells wide, on one thread.
fn octaves(n: usize, r: &mut Report) {
    let pts = lookup_points(Vec3::splat(-32.0), Vec3::splat(32.0), 0.05, n, true, 9);
    r.text(format!(
        "fbm, ns per octave, {n} points along rays (best of 5, one thread):"
    ));
    r.header(&["octaves", "kernel", "reference", "speed-up"]);
    for octaves in [3, 5, 8, 12] {
        let noise = FractalNoise::new(Fractal::Fbm, 1.0, octaves, 2.0, 0.5, 1.0, 0.0, 1);
        let per_octave = |f: &dyn Fn(Vec3) -> f32| ns_per_lookup(&pts, 5, f) / octaves as f64;
        let kernel = per_octave(&|p| noise.eval(p));
        let reference = per_octave(&|p| noise.eval_reference(p));
        r.row(&[
            octaves.to_string(),
            format!("{kernel:.1}"),
            format!("{reference:.1}"),
            format!("{:.2}x", reference / kernel),
        ]);
    }
    r.end_table();
}

/// Bake time and memory at each voxel size.
fn bake(field: &Field, voxel_sizes: &[f32], report: &mut Report) -> Result<()> {
    let dir = crate::files::TempDir::new("bench")?;
    report.header(&[
        "bake voxel size",
        "s",
        "active voxels",
        "voxel data MiB",
        "file MiB",
        "ns per active voxel",
    ]);
    for h in voxel_sizes {
        let path = dir.path().join("bake.vdb");
        let r = crate::field::bake::bake(field, *h, &path, crate::vdb::Storage::Float)?;
        report.row(&[
            h.to_string(),
            format!("{:.3}", r.seconds),
            r.active_voxels.to_string(),
            format!("{:.1}", r.voxel_bytes as f64 / 1048576.0),
            format!("{:.1}", r.file_bytes as f64 / 1048576.0),
            format!("{:.0}", r.seconds * 1e9 / r.active_voxels.max(1) as f64),
        ]);
    }
    report.end_table();
    Ok(())
}
