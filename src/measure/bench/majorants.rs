//! `bench majorants`: each majorant kind on one scene against bake-then-render.

use crate::measure::converge::Method;
use crate::measure::report::Report;
use crate::render::Renderer;
use crate::scene::Scene;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// One method's timings in the majorant benchmark.
struct MethodRun {
    name: String,
    build: f64,
    first_image: f64,
    pass_first: f64,
    pass_converged: f64,
    lookups_per_path: f64,
}

fn time_method(
    name: String,
    scene: &Scene,
    passes: u32,
    pass_spp: u32,
    extra_build: f64,
) -> Result<MethodRun> {
    let start = Instant::now();
    let mut r = Renderer::new(scene)?;
    let build = start.elapsed().as_secs_f64() + extra_build;
    let mut times = Vec::new();
    let mut lookups = 0.0;
    let never = super::never();
    r.render(passes * pass_spp, pass_spp, None, &never, |_, report, _| {
        times.push(report.seconds);
        lookups = report.stats.lookups as f64 / report.stats.paths.max(1) as f64;
        Ok(())
    })?;
    let tail = &times[times.len() / 2..];
    Ok(MethodRun {
        name,
        build,
        first_image: build + times[0],
        pass_first: times[0],
        pass_converged: tail.iter().sum::<f64>() / tail.len() as f64,
        lookups_per_path: lookups,
    })
}

/// Each majorant on one scene, in this process: build time (bakes included), time to the
/// first image, time per pass (first, and averaged over the second half of the passes), and
/// density lookups per path in the last pass; then the ratios the targets are stated in.
pub fn run(path: &Path, overrides: &[String], passes: u32, pass_spp: u32) -> Result<Report> {
    if passes == 0 || pass_spp == 0 {
        anyhow::bail!(
            "the majorant benchmark needs at least one pass of at least 1 spp (got {passes} passes of {pass_spp})"
        );
    }
    let scene = Scene::load_with(path, overrides)?;
    let methods = [
        Method::Global,
        Method::BakeMajorant,
        Method::Bound,
        Method::Progressive,
    ];
    let mut runs = Vec::new();
    for m in methods {
        runs.push(time_method(
            m.name().to_string(),
            &m.scene(&scene, 0.0, Path::new(""))?,
            passes,
            pass_spp,
            0.0,
        )?);
    }
    // Bake-then-render: the production baseline, baked at the default bake voxel size and
    // rendered with its exact (tree) majorant grid; loading its inputs is timed too.
    let t = Instant::now();
    let dir = crate::files::TempDir::new("bench")?;
    let twin = Method::BakedGrid.scene(&scene, 0.0, dir.path())?;
    let bake_seconds = t.elapsed().as_secs_f64();
    runs.push(time_method(
        "bake-then-render".into(),
        &twin,
        passes,
        pass_spp,
        bake_seconds,
    )?);
    let mut report = Report::default();
    report.text(format!(
        "{}: {passes} passes of {pass_spp} spp; bake of the twin at voxel size {}: \
         {bake_seconds:.3} s",
        path.display(),
        scene.field()?.bake_voxel()
    ));
    report.header(&[
        "method",
        "build s",
        "1st image s",
        "1st pass s",
        "later pass s",
        "lookups/path",
    ]);
    for r in &runs {
        report.row(&[
            r.name.clone(),
            format!("{:.3}", r.build),
            format!("{:.3}", r.first_image),
            format!("{:.3}", r.pass_first),
            format!("{:.3}", r.pass_converged),
            format!("{:.2}", r.lookups_per_path),
        ]);
    }
    report.end_table();
    let (exact, bound, prog, baked) = (&runs[1], &runs[2], &runs[3], &runs[4]);
    report.text(format!(
        "Converged progressive pass / bound pass: {:.3}. Converged progressive pass / exact \
         pass: {:.3}. Bake-then-render's first image / the progressive one's: {:.1}x.",
        prog.pass_converged / bound.pass_converged,
        prog.pass_converged / exact.pass_converged,
        baked.first_image / prog.first_image
    ));
    Ok(report)
}
