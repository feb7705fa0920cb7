//! `bench ladder`: bake-then-render at ever finer voxel sizes against the unbaked
//! progressive render.

use super::{peak_rss_bytes, reset_peak_rss};
use crate::measure::chart::Series;
use crate::measure::converge::Method;
use crate::measure::report::Report;
use crate::render::Renderer;
use crate::rng::Sampler;
use crate::scene::Scene;
use anyhow::{Context, Result};
use std::path::Path;
use std::time::Instant;

/// The bake ladder: bake-then-render at voxel sizes from the scene's default bake size down
/// by halves (`levels` of them), against the progressive render of the unbaked graph, all at
/// `spp` in passes of 1: bake time, file size, peak memory, time to the first image (bake
/// included), total time, and the error against an unbaked `ref_spp` reference: relMSE, and
/// the part of it that both renders' noise does not explain (the squared bias: the bake's
/// lost detail). Charted into `out` as `ladder.{svg,png}`: relMSE (at equal spp, so its
/// differences are bias) against time to the first image.
pub fn run(
    path: &Path,
    overrides: &[String],
    levels: u32,
    spp: u32,
    ref_spp: u32,
    out: &Path,
) -> Result<Report> {
    if levels == 0 || spp == 0 || ref_spp == 0 {
        anyhow::bail!("the bake ladder needs at least one level and one sample per pixel");
    }
    let mut base = Scene::load_with(path, overrides)?;
    // Grids held as renders of these samples hold them.
    base.file.render.spp = spp;
    // Independent numbers: bias^2 subtracts the films' per-pixel variances, which are those
    // of independent samples; a Sobol-stratified pixel's mean is less noisy than they say,
    // and bias^2 came out about -1e-4 on the default scene, below every bake's true bias.
    base.file.render.sampler = Sampler::Independent;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot make the output directory {}", out.display()))?;
    let never = super::never();
    let render = |scene: &Scene, spp: u32| -> Result<(Renderer, f64, f64)> {
        let t = Instant::now();
        let mut r = Renderer::new(scene)?;
        let mut first = None;
        r.render(spp, 1, None, &never, |_, _, _| {
            first.get_or_insert(t.elapsed().as_secs_f64());
            Ok(())
        })?;
        Ok((r, first.unwrap_or(0.0), t.elapsed().as_secs_f64()))
    };
    // The reference with other random numbers than the renders it judges.
    let mut other = base.clone();
    other.file.render.seed = base.file.render.seed.wrapping_add(1);
    other.file.render.spp = ref_spp;
    let (reference, ..) = render(&other, ref_spp)?;
    let error = |r: &Renderer| {
        let (a, b) = (r.film(), reference.film());
        (
            crate::measure::compare::errors(&a.mean(), &b.mean()).1,
            crate::measure::compare::excess_rel_mse(a, b),
        )
    };
    let mut out_report = Report::default();
    out_report.text(format!(
        "{}: {spp} spp in passes of 1 against an unbaked {ref_spp}-spp reference; bias^2 is the \
         relMSE beyond both renders' noise",
        path.display()
    ));
    out_report.header(&[
        "render",
        "voxels",
        "bake s",
        "file MiB",
        "peak MiB",
        "1st image s",
        "total s",
        "relMSE",
        "bias^2",
    ]);
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    reset_peak_rss();
    let (r, first, total) = render(&base, spp)?;
    let (rel, bias) = error(&r);
    let progressive = (first, rel);
    out_report.row(&[
        "progressive, unbaked".into(),
        "-".into(),
        "-".into(),
        "-".into(),
        format!("{:.0}", mib(peak_rss_bytes())),
        format!("{first:.3}"),
        format!("{total:.3}"),
        format!("{rel:.3e}"),
        format!("{bias:.2e}"),
    ]);
    drop(r);
    let dir = crate::files::TempDir::new("bench")?;
    let field = base.field()?;
    let h = field.bake_voxel();
    let mut baked = Vec::new();
    let mut finest = None;
    for k in 0..levels {
        let hk = h / (1u32 << k) as f32;
        reset_peak_rss();
        let t = Instant::now();
        let (mut twin, report) = base.baked_twin_at(dir.path(), hk)?;
        let bake = t.elapsed().as_secs_f64();
        Method::BakedGrid.configure(&mut twin.file, 0.0);
        let (r, first, total) = render(&twin, spp)?;
        let (rel, bias) = error(&r);
        out_report.row(&[
            format!("baked at {hk}"),
            report.active_voxels.to_string(),
            format!("{bake:.3}"),
            format!("{:.1}", mib(report.file_bytes)),
            format!("{:.0}", mib(peak_rss_bytes())),
            format!("{:.3}", bake + first),
            format!("{:.3}", bake + total),
            format!("{rel:.3e}"),
            format!("{bias:.2e}"),
        ]);
        baked.push((bake + first, rel));
        finest = Some((hk, report));
    }
    out_report.end_table();
    if let (Some(lambda), Some((hk, report))) = (field.finest_wavelength(), finest) {
        // Active voxels grow as the inverse cube of the voxel size where the medium is
        // resolved already; the bytes per voxel are the last bake's.
        let h_equal = lambda / 2.0;
        let n = report.active_voxels as f64 * (hk as f64 / h_equal as f64).powi(3);
        let bytes = report.voxel_bytes as f64 / report.active_voxels.max(1) as f64;
        let how = if h_equal >= hk {
            "the ladder reached it".to_string()
        } else {
            format!("scaled from the bake at {hk}: not attempted")
        };
        out_report.text(format!(
            "A bake resolving the finest noise octave (wavelength {lambda}, 2 voxels per \
             wavelength: voxel size {h_equal}) holds about {n:.2e} voxels, {:.0} MiB of voxel \
             data ({how}).",
            n * bytes / (1u64 << 20) as f64,
        ));
    }
    crate::measure::chart::write(
        &out.join("ladder"),
        "the bake ladder: relMSE at equal spp against time to the first image",
        "time to the first image (s)",
        &[
            Series {
                name: "bake-then-render (voxel size halved at each point)".into(),
                points: baked,
            },
            Series {
                name: "progressive, unbaked".into(),
                points: vec![progressive],
            },
        ],
        None,
    )?;
    out_report.text(format!("The chart: {}.", out.join("ladder.png").display()));
    Ok(out_report)
}
