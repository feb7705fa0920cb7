//! `bench scaling`: how a render's cost grows with image size, samples, voxel count and
//! threads.

use crate::render::Renderer;
use crate::scene::Scene;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// How a render's cost grows, in this process: one row per setting, changing one thing at a
/// time from the scene as given (`passes` passes of `pass_spp`, all threads): image size (1/4
/// and 4x the pixels), samples (half, twice), the asset's voxel count (its density baked at
/// its own voxel size and at 1/2 and 1/4 of it, 8x and 64x the voxels), and threads (1 and
/// all). Set-up is loading and the majorant; render is the passes; the last column, cpu ns
/// per sample (render time x threads / samples), stays flat where cost is linear in samples.
/// Medians of `runs` runs.
pub fn run(
    path: &Path,
    overrides: &[String],
    passes: u32,
    pass_spp: u32,
    runs: usize,
) -> Result<()> {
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
    for (f, label) in [
        (1.0, "baked at its voxel size"),
        (0.5, "baked at 1/2 (8x voxels)"),
        (0.25, "baked at 1/4 (64x voxels)"),
    ] {
        let (twin, report) = base.baked_twin_at(dir.path(), h * f)?;
        rows.push((label.into(), twin, Some(report.active_voxels), all, passes));
    }
    println!(
        "{} at {w}x{hgt}, {passes} passes of {pass_spp} spp, {all} threads; medians of {runs} runs",
        path.display()
    );
    println!(
        "{:<27} {:>9} {:>5} {:>11} {:>7} {:>9} {:>9} {:>12}",
        "setting", "pixels", "spp", "voxels", "threads", "set-up s", "render s", "cpu ns/sample"
    );
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (label, scene, voxels, threads, n) in rows {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let (mut setup, mut render) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            let (s, r) = pool.install(|| -> Result<(f64, f64)> {
                let t = Instant::now();
                let mut renderer = Renderer::new(&scene)?;
                let s = t.elapsed().as_secs_f64();
                let never = super::never();
                let t = Instant::now();
                renderer.render(n * pass_spp, pass_spp, None, &never, |_, _, _| Ok(()))?;
                Ok((s, t.elapsed().as_secs_f64()))
            })?;
            setup.push(s);
            render.push(r);
        }
        let [pw, ph] = scene.file.camera.resolution;
        let pixels = pw as u64 * ph as u64;
        let spp = n * pass_spp;
        let render = median(render);
        let voxels = voxels.map_or("the asset's".into(), |v| v.to_string());
        println!(
            "{label:<27} {pixels:>9} {spp:>5} {voxels:>11} {threads:>7} {:>9.3} {render:>9.3} {:>12.0}",
            median(setup),
            render * threads as f64 * 1e9 / (pixels * spp as u64) as f64
        );
    }
    Ok(())
}
