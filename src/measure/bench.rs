//! `nulltrack bench`: timings printed as ratios against a baseline run in the same process.

use crate::rng::Rng;
use crate::vdb::{Sampler, ScalarGrid};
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
fn ns_per_lookup(pts: &[Vec3], reps: usize, mut f: impl FnMut(Vec3) -> f32) -> f64 {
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

pub fn lookups(grid: &ScalarGrid, lo: Vec3, hi: Vec3, voxel: f32, n: usize) -> Result<()> {
    println!(
        "trilinear lookups, {n} points, ns per lookup (best of 5 single-threaded runs; {} threads)",
        rayon::current_num_threads()
    );
    println!(
        "{:<10} {:>14} {:>14} {:>10} {:>14}",
        "points", "BoxSampler", "flat tree", "speed-up", "all threads"
    );
    for coherent in [true, false] {
        let pts = lookup_points(lo, hi, voxel, n, coherent, 7);
        let mut openvdb = grid.box_sampler();
        let base = ns_per_lookup(&pts, 5, |p| openvdb.sample(p));
        let mut ours = grid.sampler();
        let fast = ns_per_lookup(&pts, 5, |p| ours.sample(p));
        let all = ns_all_threads(&pts, grid);
        let label = if coherent { "coherent" } else { "random" };
        println!(
            "{label:<10} {base:>14.1} {fast:>14.1} {:>9.1}x {all:>14.1}",
            base / fast
        );
    }
    Ok(())
}

/// The process's peak resident memory (Linux `VmHWM`), 0 where unknown.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            line.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map_or(0, |kb| kb * 1024)
}

/// ns per density-graph evaluation at points along rays through the medium, and the same
/// points' lookups in the first VDB input alone (the baseline), on one thread.
pub fn eval(field: &crate::field::Field, n: usize) -> Result<()> {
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

/// Bake time and memory at each voxel size.
pub fn bake(field: &crate::field::Field, voxel_sizes: &[f32]) -> Result<()> {
    let dir = tempfile::Builder::new()
        .prefix("nulltrack-bench-")
        .tempdir()?;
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
    scene: &crate::scene::Scene,
    passes: u32,
    pass_spp: u32,
    extra_build: f64,
) -> Result<MethodRun> {
    let start = Instant::now();
    let mut r = crate::render::Renderer::new(scene)?;
    let build = start.elapsed().as_secs_f64() + extra_build;
    let mut times = Vec::new();
    let mut lookups = 0.0;
    let never = std::sync::atomic::AtomicBool::new(false);
    r.render(passes * pass_spp, pass_spp, &never, |_, report, _| {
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

/// How a render's cost grows, in this process: one row per setting, changing one thing at a
/// time from the scene as given (`passes` passes of `pass_spp`, all threads): image size (1/4
/// and 4x the pixels), samples (half, twice), the asset's voxel count (its density baked at
/// its own voxel size and at 1/2 and 1/4 of it, 8x and 64x the voxels), and threads (1 and
/// all). Set-up is loading and the majorant; render is the passes; the last column, cpu ns
/// per sample (render time x threads / samples), stays flat where cost is linear in samples.
/// Medians of `runs` runs.
pub fn scaling(
    path: &Path,
    overrides: &[String],
    passes: u32,
    pass_spp: u32,
    runs: usize,
) -> Result<()> {
    use crate::scene::Scene;
    if passes == 0 || pass_spp == 0 || runs == 0 {
        anyhow::bail!("the scaling benchmark needs at least one run of one pass of at least 1 spp");
    }
    let base = Scene::load_with(path, overrides)?;
    let all = rayon::current_num_threads();
    let h = base.field()?.bake_voxel();
    let dir = tempfile::Builder::new()
        .prefix("nulltrack-bench-")
        .tempdir()?;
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
                let mut renderer = crate::render::Renderer::new(&scene)?;
                let s = t.elapsed().as_secs_f64();
                let never = std::sync::atomic::AtomicBool::new(false);
                let t = Instant::now();
                renderer.render(n * pass_spp, pass_spp, &never, |_, _, _| Ok(()))?;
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

/// Resets the process's peak resident memory (Linux `clear_refs`), so that [`peak_rss_bytes`]
/// reads the peak from here on.
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The bake ladder: bake-then-render at voxel sizes from the scene's default bake size down
/// by halves (`levels` of them), against the progressive render of the unbaked graph, all at
/// `spp` in passes of 1: bake time, file size, peak memory, time to the first image (bake
/// included), total time, and the error against an unbaked `ref_spp` reference: relMSE, and
/// the part of it that both renders' noise does not explain (the squared bias: the bake's
/// lost detail). Charted into `out` as `ladder.{svg,png}`: relMSE (at equal spp, so its
/// differences are bias) against time to the first image.
pub fn ladder(
    path: &Path,
    overrides: &[String],
    levels: u32,
    spp: u32,
    ref_spp: u32,
    out: &Path,
) -> Result<()> {
    use crate::measure::chart::Series;
    use crate::measure::converge::Method;
    use crate::scene::Scene;
    if levels == 0 || spp == 0 || ref_spp == 0 {
        anyhow::bail!("the bake ladder needs at least one level and one sample per pixel");
    }
    let base = Scene::load_with(path, overrides)?;
    let never = std::sync::atomic::AtomicBool::new(false);
    let render = |scene: &Scene, spp: u32| -> Result<(crate::render::Renderer, f64, f64)> {
        let t = Instant::now();
        let mut r = crate::render::Renderer::new(scene)?;
        let mut first = None;
        r.render(spp, 1, &never, |_, _, _| {
            first.get_or_insert(t.elapsed().as_secs_f64());
            Ok(())
        })?;
        Ok((r, first.unwrap_or(0.0), t.elapsed().as_secs_f64()))
    };
    // The reference with other random numbers than the renders it judges.
    let mut other = base.clone();
    other.file.render.seed = base.file.render.seed.wrapping_add(1);
    let (reference, ..) = render(&other, ref_spp)?;
    let error = |r: &crate::render::Renderer| {
        let (a, b) = (r.film(), reference.film());
        (
            crate::measure::compare::errors(&a.mean(), &b.mean()).1,
            crate::measure::compare::excess_rel_mse(a, b),
        )
    };
    println!(
        "{}: {spp} spp in passes of 1 against an unbaked {ref_spp}-spp reference; bias^2 is the \
         relMSE beyond both renders' noise",
        path.display()
    );
    println!(
        "{:<24} {:>11} {:>8} {:>9} {:>9} {:>12} {:>8} {:>10} {:>10}",
        "render",
        "voxels",
        "bake s",
        "file MiB",
        "peak MiB",
        "1st image s",
        "total s",
        "relMSE",
        "bias^2"
    );
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    reset_peak_rss();
    let (r, first, total) = render(&base, spp)?;
    let (rel, bias) = error(&r);
    let progressive = (first, rel);
    println!(
        "{:<24} {:>11} {:>8} {:>9} {:>9.0} {first:>12.3} {total:>8.3} {rel:>10.3e} {bias:>10.2e}",
        "progressive, unbaked",
        "-",
        "-",
        "-",
        mib(peak_rss_bytes())
    );
    drop(r);
    let dir = tempfile::Builder::new()
        .prefix("nulltrack-bench-")
        .tempdir()?;
    let h = base.field()?.bake_voxel();
    let mut baked = Vec::new();
    for k in 0..levels {
        let hk = h / (1u32 << k) as f32;
        reset_peak_rss();
        let t = Instant::now();
        let (mut twin, report) = base.baked_twin_at(dir.path(), hk)?;
        let bake = t.elapsed().as_secs_f64();
        Method::Baked.configure(&mut twin.file, 0.0);
        let (r, first, total) = render(&twin, spp)?;
        let (rel, bias) = error(&r);
        println!(
            "{:<24} {:>11} {bake:>8.3} {:>9.1} {:>9.0} {:>12.3} {:>8.3} {rel:>10.3e} {bias:>10.2e}",
            format!("baked at {hk}"),
            report.active_voxels,
            mib(report.file_bytes),
            mib(peak_rss_bytes()),
            bake + first,
            bake + total
        );
        baked.push((bake + first, rel));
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
    println!("wrote {}", out.join("ladder.png").display());
    Ok(())
}

/// Each majorant on one scene, in this process: build time (bakes included), time to the
/// first image, time per pass (first, and averaged over the second half of the passes), and
/// density lookups per path in the last pass; then the ratios the targets are stated in.
pub fn majorants(
    path: &std::path::Path,
    overrides: &[String],
    passes: u32,
    pass_spp: u32,
) -> Result<()> {
    use crate::measure::converge::Method;
    if passes == 0 || pass_spp == 0 {
        anyhow::bail!(
            "the majorant benchmark needs at least one pass of at least 1 spp (got {passes} passes of {pass_spp})"
        );
    }
    let scene = crate::scene::Scene::load_with(path, overrides)?;
    let methods = [
        Method::Global,
        Method::Exact,
        Method::Bound,
        Method::Progressive,
    ];
    let mut runs = Vec::new();
    for m in methods {
        let name = m.name();
        runs.push(time_method(
            name,
            &m.scene(&scene, 0.0, Path::new(""))?,
            passes,
            pass_spp,
            0.0,
        )?);
    }
    // Bake-then-render: the production baseline, baked at the default bake voxel size and
    // rendered with its exact (tree) majorant grid; loading its inputs is timed too.
    let t = Instant::now();
    let dir = tempfile::Builder::new()
        .prefix("nulltrack-bench-")
        .tempdir()?;
    let twin = Method::Baked.scene(&scene, 0.0, dir.path())?;
    let bake_seconds = t.elapsed().as_secs_f64();
    runs.push(time_method(
        "bake-then-render".into(),
        &twin,
        passes,
        pass_spp,
        bake_seconds,
    )?);
    println!(
        "{passes} passes of {pass_spp} spp; bake of the twin at voxel size {}: {bake_seconds:.3} s",
        scene.field()?.bake_voxel()
    );
    println!(
        "{:<34} {:>9} {:>12} {:>11} {:>14} {:>13}",
        "method", "build s", "1st image s", "1st pass s", "later pass s", "lookups/path"
    );
    for r in &runs {
        println!(
            "{:<34} {:>9.3} {:>12.3} {:>11.3} {:>14.3} {:>13.2}",
            r.name, r.build, r.first_image, r.pass_first, r.pass_converged, r.lookups_per_path
        );
    }
    let (exact, bound, prog, baked) = (&runs[1], &runs[2], &runs[3], &runs[4]);
    println!(
        "converged progressive pass / bound pass: {:.3}",
        prog.pass_converged / bound.pass_converged
    );
    println!(
        "converged progressive pass / exact pass: {:.3}",
        prog.pass_converged / exact.pass_converged
    );
    println!(
        "bake-then-render first image / progressive first image: {:.1}x",
        baked.first_image / prog.first_image
    );
    Ok(())
}

/// The progressive render against exact-majorant renders of the same scene, at `spp` samples
/// per pixel in passes of each of `pass_sizes`: mean ratio, block relMSE and block z² against
/// an exact render (the conservative bound grid, seed 1), beside the same figures for a
/// second exact render (seed 2), which show what noise alone gives.
pub fn accuracy(
    path: &std::path::Path,
    overrides: &[String],
    spp: u32,
    pass_sizes: &[u32],
    block: u32,
) -> Result<()> {
    use crate::measure::compare::agreement;
    use crate::measure::converge::Method;
    use crate::render::Renderer;
    if spp == 0 || block == 0 || pass_sizes.contains(&0) {
        anyhow::bail!("the accuracy benchmark needs spp, block and pass sizes of at least 1");
    }
    let scene = crate::scene::Scene::load_with(path, overrides)?;
    let never = std::sync::atomic::AtomicBool::new(false);
    let render = |method: Method, seed: u64, pass_spp: u32| -> Result<(Renderer, f64, f64)> {
        let mut s = method.scene(&scene, 0.0, Path::new(""))?;
        s.file.render.seed = seed;
        let start = Instant::now();
        let mut r = Renderer::new(&s)?;
        let mut first = 0.0;
        r.render(spp, pass_spp, &never, |_, _, _| {
            if first == 0.0 {
                first = start.elapsed().as_secs_f64();
            }
            Ok(())
        })?;
        Ok((r, first, start.elapsed().as_secs_f64()))
    };
    let (exact, _, _) = render(Method::Bound, 1, spp)?;
    println!(
        "{spp} spp, {}x{}, {block}x{block} blocks, against an exact (bound grid) render",
        exact.camera.width, exact.camera.height
    );
    println!(
        "{:<26} {:>11} {:>9} {:>14} {:>9} {:>12} {:>9}",
        "render", "mean ratio", "± se", "block relMSE", "block z2", "1st image s", "total s"
    );
    let row = |name: String, (r, first, total): (Renderer, f64, f64)| {
        let a = agreement(r.film(), exact.film(), block);
        println!(
            "{name:<26} {:>11.5} {:>9.5} {:>14.3e} {:>9.3} {first:>12.3} {total:>9.3}",
            a.mean_ratio, a.mean_ratio_se, a.block_rel_mse, a.block_z2
        );
    };
    row("exact, another seed".into(), render(Method::Bound, 2, spp)?);
    for p in pass_sizes {
        row(
            format!("progressive, {p} spp/pass"),
            render(Method::Progressive, 2, *p)?,
        );
    }
    Ok(())
}

/// A 1D extinction for [`transmittance`]: sigma(t) on [0, 1], lookups counted.
struct Line {
    sigma: fn(f32) -> f32,
    lookups: u64,
}

impl crate::tracking::Extinction for Line {
    fn sigma(&mut self, t: f32, _: &crate::tracking::Segment) -> f32 {
        self.lookups += 1;
        (self.sigma)(t)
    }
}

/// Ratio tracking against importance-sampled ratio tracking on 1D extinctions over [0, 1]
/// with the majorant at 1.5x the maximum: the relMSE of the mean of N estimates (N from 8 to
/// 65,536; `runs` repetitions each) against the lookups spent, charted into `out` as
/// `transmittance.{svg,png}`, and each estimator's variance x lookups per estimate.
pub fn transmittance(out: &Path, runs: usize) -> Result<()> {
    use crate::measure::chart::Series;
    use crate::tracking::Transmittance;
    type Profile = (&'static str, fn(f32) -> f32);
    let extinctions: [Profile; 4] = [
        ("constant", |_| 2.0),
        ("linear", |t| 4.0 * t),
        ("gaussian", |t| 6.0 * (-((t - 0.5) / 0.12).powi(2)).exp()),
        ("sines", |t| {
            use std::f32::consts::TAU;
            2.0 + (3.0 * TAU * t).sin() + 0.5 * (7.0 * TAU * t).sin()
        }),
    ];
    std::fs::create_dir_all(out)?;
    println!(
        "{:<10} {:>9} {:<11} {:>12} {:>14} {:>16} {:>8}",
        "extinction", "T", "estimator", "variance", "lookups/est.", "variance x cost", "gain"
    );
    let mut series = Vec::new();
    for (name, sigma) in extinctions {
        let tau = crate::measure::quadrature::adaptive_simpson(
            &mut |t| sigma(t as f32) as f64,
            0.0,
            1.0,
            1e-10,
        );
        let t_exact = (-tau).exp();
        let max = (0..=10_000)
            .map(|i| sigma(i as f32 / 1e4))
            .fold(0.0f32, f32::max);
        let seg = crate::tracking::Segment {
            t0: 0.0,
            t1: 1.0,
            maj: 1.5 * max,
            cell: 0,
        };
        let mut baseline = 0.0;
        for (k, estimator) in Transmittance::ALL.into_iter().enumerate() {
            let est_name = estimator.name();
            let mut line = Line { sigma, lookups: 0 };
            let mut rng = Rng::new(2026, k as u64);
            let (mut sum, mut sum_sq, mut count) = (0.0f64, 0.0f64, 0u64);
            let mut points = Vec::new();
            let mut n = 8;
            while n <= 65_536 {
                let before = line.lookups;
                let mse = (0..runs)
                    .map(|_| {
                        let mean = (0..n)
                            .map(|_| {
                                let once = std::iter::once(seg);
                                let tr = estimator.estimate(once, &mut rng, &mut line, Vec3::ONE);
                                let x = tr.x as f64;
                                (sum, sum_sq, count) = (sum + x, sum_sq + x * x, count + 1);
                                x
                            })
                            .sum::<f64>()
                            / n as f64;
                        (mean - t_exact).powi(2)
                    })
                    .sum::<f64>()
                    / runs as f64;
                let cost = (line.lookups - before) as f64 / runs as f64;
                points.push((cost, mse / (t_exact * t_exact)));
                n *= 2;
            }
            let mean = sum / count as f64;
            let variance = sum_sq / count as f64 - mean * mean;
            let per_estimate = line.lookups as f64 / count as f64;
            let product = variance * per_estimate;
            if k == 0 {
                baseline = product;
            }
            println!(
                "{name:<10} {t_exact:>9.5} {est_name:<11} {variance:>12.4e} {per_estimate:>14.3} {product:>16.4e} {:>7.2}x",
                baseline / product
            );
            series.push(Series {
                name: format!("{name}, {est_name}"),
                points,
            });
        }
    }
    let stem = out.join("transmittance");
    crate::measure::chart::write(
        &stem,
        "Transmittance on [0, 1], majorant 1.5x the maximum: mean of N estimates",
        "density lookups",
        &series,
        None,
    )?;
    println!("wrote {}.svg and .png", stem.display());
    Ok(())
}
