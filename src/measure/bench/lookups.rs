//! `bench lookups`: ns per trilinear lookup, OpenVDB's BoxSampler against the flat index's
//! sampler, on coherent and random points.

use crate::measure::report::Report;
use crate::rng::Rng;
use crate::vdb::{Sampler, ScalarGrid, VdbFile};
use anyhow::Result;
use glam::Vec3;
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// Lookup points: along random rays at half-voxel steps (coherent) or uniform (random).
pub fn lookup_points(
    lo: Vec3,
    hi: Vec3,
    voxel: f32,
    n: usize,
    coherent: bool,
    seed: u64,
) -> Vec<Vec3> {
    let mut rng = Rng::new(seed, coherent as u64);
    let mut pts = Vec::with_capacity(n);
    while pts.len() < n {
        if !coherent {
            pts.push(rng.in_box(lo, hi));
            continue;
        }
        let (a, b) = (rng.in_box(lo, hi), rng.in_box(lo, hi));
        let steps = ((b - a).length() / (0.5 * voxel)).ceil().max(1.0) as usize;
        pts.extend((0..steps).map(|s| a.lerp(b, s as f32 / steps as f32)));
    }
    pts.truncate(n);
    pts
}

/// Nanoseconds per lookup of `f` over `pts`, best of `reps` runs, on the calling thread.
pub fn ns_per_lookup(pts: &[Vec3], reps: usize, mut f: impl FnMut(Vec3) -> f32) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        let mut sum = 0.0f32;
        for p in pts {
            sum += f(*p);
        }
        std::hint::black_box(sum);
        best = best.min(t.elapsed().as_nanos() as f64 / pts.len() as f64);
    }
    best
}

/// Wall nanoseconds per lookup with every rayon thread sampling its share.
fn ns_all_threads(pts: &[Vec3], grid: &ScalarGrid) -> f64 {
    let chunk = pts.len().div_ceil(rayon::current_num_threads() * 8).max(1);
    let t = Instant::now();
    let sum: f32 = pts
        .par_chunks(chunk)
        .map_init(
            || grid.sampler(),
            |s: &mut Sampler, c| c.iter().map(|p| s.sample(*p)).sum::<f32>(),
        )
        .sum();
    std::hint::black_box(sum);
    t.elapsed().as_nanos() as f64 / pts.len() as f64
}

/// `n` lookups in grid `grid` of `file`.
pub fn run(file: &Path, grid: &str, n: usize) -> Result<Report> {
    let mut r = Report::default();
    let vdb = VdbFile::open(file)?;
    let info = vdb.grid_info(grid)?;
    let (lo, hi) = info.world_bounds();
    let voxel = info.voxel_size.x as f32;
    let name = grid;
    let grid = &vdb.scalar_grid(grid)?;
    r.text(format!(
        "{}, grid {name}: trilinear lookups, {n} points, ns per lookup (best of 5 \
         single-threaded runs; all threads: {})",
        file.display(),
        rayon::current_num_threads()
    ));
    r.header(&[
        "points",
        "BoxSampler",
        "flat tree",
        "speed-up",
        "all threads",
    ]);
    for coherent in [true, false] {
        let pts = lookup_points(lo, hi, voxel, n, coherent, 7);
        let mut openvdb = grid.box_sampler()?;
        let base = ns_per_lookup(&pts, 5, |p| openvdb.sample(p));
        let mut ours = grid.sampler();
        let fast = ns_per_lookup(&pts, 5, |p| ours.sample(p));
        let all = ns_all_threads(&pts, grid);
        let label = if coherent { "coherent" } else { "random" };
        r.row(&[
            label.into(),
            format!("{base:.1}"),
            format!("{fast:.1}"),
            format!("{:.1}x", base / fast),
            format!("{all:.1}"),
        ]);
    }
    r.end_table();
    Ok(r)
}
