//! `bench scaling`: how a render's cost grows with image size, samples, voxel count and
//! threads.

use super::{peak_rss_bytes, reset_peak_rss};
use crate::measure::report::Report;
use crate::render::Renderer;
use crate::scene::Scene;
use crate::vdb::Precision;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// How a render's cost grows, in this process: one row per setting, changing one thing at a
/// time from the scene as given (`passes` passes of `pass_spp`, all threads): image size (1/4
/// and 4x the pixels), samples (half, twice), the asset's voxel count (its density baked at
/// its own voxel size and at 1/2, 1/4 and 1/128^(1/3) of it: 8x, 64x and 128x the voxels; with
/// `big`, at 1/10 of it, 1000x: the Blender cloud's 436M voxels; the 128x and 1000x at full
/// precision too), and threads (1 and all). Set-up is loading and the majorant; first image is
/// set-up and the first pass; render is the passes; peak is the process's resident memory
/// over the row; cpu ns per sample (render time x threads / samples) stays flat where cost
/// is linear in samples. Medians of `runs` runs.
pub fn run(
    path: &Path,
    overrides: &[String],
    passes: u32,
    pass_spp: u32,
    runs: usize,
    big: bool,
) -> Result<Report> {
    if passes == 0 || pass_spp == 0 || runs == 0 {
        anyhow::bail!("the scaling benchmark needs at least one run of one pass of at least 1 spp");
    }
    let base = Scene::load_with(path, overrides)?;
    let all = rayon::current_num_threads();
    let h = base.field()?.bake_voxel();
    let dir = crate::files::TempDir::new("bench")?;
    let [w, hgt] = base.file.camera.resolution;
    let with_res = |f: u32, d: u32| {
        let mut s = base.clone();
        s.file.camera.resolution = [w * f / d, hgt * f / d];
        s
    };
    // (label, scene, voxels, threads, passes)
    let mut rows: Vec<(String, Scene, Option<u64>, usize, u32)> = vec![
        ("as given".into(), base.clone(), None, all, passes),
        ("1/4 the pixels".into(), with_res(1, 2), None, all, passes),
        ("4x the pixels".into(), with_res(2, 1), None, all, passes),
        (
            "half the samples".into(),
            base.clone(),
            None,
            all,
            (passes / 2).max(1),
        ),
        (
            "twice the samples".into(),
            base.clone(),
            None,
            all,
            passes * 2,
        ),
        ("one thread".into(), base.clone(), None, 1, passes),
    ];
    // (voxel size over the scene's, label, also at full precision)
    let mut ladder = vec![
        (1.0, "baked at its voxel size", false),
        (0.5, "baked at 1/2 (8x voxels)", false),
        (0.25, "baked at 1/4 (64x voxels)", false),
        (128f32.cbrt().recip(), "baked at 1/5.04 (128x voxels)", true),
    ];
    if big {
        ladder.push((0.1, "baked at 1/10 (1000x voxels)", true));
    }
    for (f, label, full) in ladder {
        let (twin, report) = base.baked_twin_at(dir.path(), h * f)?;
        let voxels = Some(report.active_voxels);
        if full {
            let mut s = twin.clone();
            s.file.render.precision = Precision::Full;
            rows.push((format!("{label}, full"), s, voxels, all, passes));
        }
        rows.push((label.into(), twin, voxels, all, passes));
    }
    let mut report = Report::default();
    report.text(format!(
        "{} at {w}x{hgt}, {passes} passes of {pass_spp} spp, {all} threads, precision {}; \
         medians of {runs} runs",
        path.display(),
        base.file.render.precision.as_str()
    ));
    report.header(&[
        "setting",
        "pixels",
        "spp",
        "voxels",
        "threads",
        "set-up s",
        "first s",
        "render s",
        "peak MiB",
        "cpu ns/sample",
    ]);
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (label, scene, voxels, threads, n) in rows {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let (mut setup, mut first, mut render) = (Vec::new(), Vec::new(), Vec::new());
        reset_peak_rss();
        for _ in 0..runs {
            let (s, f, r) = pool.install(|| -> Result<(f64, f64, f64)> {
                let t = Instant::now();
                let mut renderer = Renderer::new(&scene)?;
                let s = t.elapsed().as_secs_f64();
                let never = super::never();
                let mut f = None;
                let t0 = Instant::now();
                renderer.render(n * pass_spp, pass_spp, None, &never, |_, _, _| {
                    f.get_or_insert(t.elapsed().as_secs_f64());
                    Ok(())
                })?;
                Ok((s, f.unwrap_or(s), t0.elapsed().as_secs_f64()))
            })?;
            setup.push(s);
            first.push(f);
            render.push(r);
        }
        let peak = peak_rss_bytes() as f64 / (1 << 20) as f64;
        let [pw, ph] = scene.file.camera.resolution;
        let pixels = pw as u64 * ph as u64;
        let spp = n * pass_spp;
        let render = median(render);
        let voxels = voxels.map_or("the asset's".into(), |v| v.to_string());
        report.row(&[
            label,
            pixels.to_string(),
            spp.to_string(),
            voxels,
            threads.to_string(),
            format!("{:.3}", median(setup)),
            format!("{:.3}", median(first)),
            format!("{render:.3}"),
            format!("{peak:.0}"),
            format!(
                "{:.0}",
                render * threads as f64 * 1e9 / (pixels * spp as u64) as f64
            ),
        ]);
    }
    report.end_table();
    Ok(report)
}
