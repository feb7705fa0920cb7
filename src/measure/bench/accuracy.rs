//! `bench accuracy`: the progressive render's bias at finite samples, and the grids'
//! precisions', against renders under a bounding majorant at full precision.

use crate::measure::compare::agreement;
use crate::measure::converge::Method;
use crate::measure::report::Report;
use crate::render::Renderer;
use crate::scene::Scene;
use crate::vdb::Precision;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// The progressive render against exact-majorant renders of the same scene, at `spp` samples
/// per pixel in passes of each of `pass_sizes` (float grids held as the scene says): mean
/// ratio, block relMSE and block z² against an exact render (the conservative bound grid,
/// seed 1, float grids at full precision), beside the same figures for a second exact render
/// (seed 2), which show what noise alone gives, and for exact renders with the grids held at
/// half and at fp8 precision.
pub fn run(
    path: &Path,
    overrides: &[String],
    spp: u32,
    pass_sizes: &[u32],
    block: u32,
) -> Result<Report> {
    if spp == 0 || block == 0 || pass_sizes.contains(&0) {
        anyhow::bail!("the accuracy benchmark needs spp, block and pass sizes of at least 1");
    }
    let scene = Scene::load_with(path, overrides)?;
    let never = super::never();
    let render = |method: Method, seed: u64, pass_spp: u32, precision: Option<Precision>| {
        let mut s = method.scene(&scene, 0.0, Path::new(""))?;
        s.file.render.seed = seed;
        // Grids held as a render of these samples holds them.
        s.file.render.spp = spp;
        if let Some(p) = precision {
            s.file.render.precision = p;
        }
        let start = Instant::now();
        let mut r = Renderer::new(&s)?;
        let mut first = 0.0;
        r.render(spp, pass_spp, None, &never, |_, _, _| {
            if first == 0.0 {
                first = start.elapsed().as_secs_f64();
            }
            Ok(())
        })?;
        anyhow::Ok((r, first, start.elapsed().as_secs_f64()))
    };
    let full = Some(Precision::Full);
    let (exact, _, _) = render(Method::Bound, 1, spp, full)?;
    let mut report = Report::default();
    report.text(format!(
        "{}: {spp} spp, {}x{}, {block}x{block} blocks, against an exact (bound grid) render at \
         full precision; progressive at precision {}",
        path.display(),
        exact.camera.width,
        exact.camera.height,
        scene.file.render.precision.as_str()
    ));
    report.header(&[
        "render",
        "mean ratio",
        "± se",
        "block relMSE",
        "block z2",
        "1st image s",
        "total s",
    ]);
    let mut row = |name: String, (r, first, total): (Renderer, f64, f64)| {
        let a = agreement(r.film(), exact.film(), block);
        report.row(&[
            name,
            format!("{:.5}", a.mean_ratio),
            format!("{:.5}", a.mean_ratio_se),
            format!("{:.3e}", a.block_rel_mse),
            format!("{:.3}", a.block_z2),
            format!("{first:.3}"),
            format!("{total:.3}"),
        ]);
    };
    row(
        "exact, another seed".into(),
        render(Method::Bound, 2, spp, full)?,
    );
    for p in [Precision::Half, Precision::Fp8] {
        let name = format!("exact, {} precision", p.as_str());
        row(name, render(Method::Bound, 2, spp, Some(p))?);
    }
    for p in pass_sizes {
        row(
            format!("progressive, {p} spp/pass"),
            render(Method::Progressive, 2, *p, None)?,
        );
    }
    report.end_table();
    Ok(report)
}
