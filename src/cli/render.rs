//! `render`, `learn` and `merge`: flags into a job, a pilot or a merge, and what they print.

use super::{load_scene, parse_res, rendering};
use anyhow::{Result, bail};
use nulltrack::job::output::OutputSpec;
use nulltrack::job::{Event, Job, Passes};
use nulltrack::scene::{Edits, Framing, Scene, Up};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct RenderArgs {
    /// A scene file (.toml) or a .vdb file.
    input: PathBuf,
    /// Samples per pixel in all (render.spp).
    #[arg(long)]
    spp: Option<u32>,
    /// Samples per pixel per pass (render.pass_spp).
    #[arg(long)]
    pass_spp: Option<u32>,
    /// Resolution as WxH (camera.resolution).
    #[arg(long, value_parser = parse_res)]
    res: Option<[u32; 2]>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Random seed (render.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Scattering events per path (render.max_depth).
    #[arg(long)]
    max_depth: Option<u32>,
    /// The EXR to write (default: render.output, or the input's name with .exr).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Write the images every N passes, not only at the end.
    #[arg(long)]
    write_every: Option<u32>,
    /// PNG preview exposure, in stops.
    #[arg(long, default_value_t = 0.0)]
    exposure: f32,
    /// Do not write the PNG preview.
    #[arg(long)]
    no_png: bool,
    /// Write no partial render (NAME.partial.exr, the exact sums) beside the image: a final
    /// frame that `merge` and `--resume` cannot take.
    #[arg(long, conflicts_with_all = ["passes", "part"])]
    no_partial: bool,
    /// Stream each pass to a running tev at HOST:PORT (tev's default: 127.0.0.1:14158); the
    /// render goes on without it if it is not there or goes away.
    #[arg(long, value_name = "HOST:PORT", value_parser = nulltrack::job::display::parse_address)]
    display_server: Option<String>,
    /// Override any scene value: --set medium.density_scale=20 --set camera.fov=30.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// For a .vdb input: the grid to render (default: density, else the first fog volume).
    #[arg(long)]
    grid: Option<String>,
    /// For a .vdb input: the up axis, y or z [z for a file Blender wrote (Blender is Z-up),
    /// else y].
    #[arg(long)]
    up: Option<Up>,
    /// For a .vdb input: blur its motion over Blender's default shutter (half a frame,
    /// centred, 24 fps) with its velocity grid (velocity, vel or v). A scene file blurs with
    /// its [motion] table.
    #[arg(long)]
    motion_blur: bool,
    /// Write per-pass statistics (lookups, collisions, majorant learning) as CSV.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Write the effective scene as TOML (a starting point for a real scene).
    #[arg(long)]
    scene_out: Option<PathBuf>,
    /// Render only passes A to B (1-based, inclusive) of the whole render, with the same
    /// seeds, the majorant frozen as it starts: a partial render for `merge` (farm work).
    #[arg(long, value_parser = parse_range, value_name = "A..B", allow_hyphen_values = true)]
    passes: Option<(u32, u32)>,
    /// Render the K-th of N contiguous shares of the passes (as --passes): what a farm's
    /// K-th task of N renders.
    #[arg(
        long,
        value_parser = parse_part,
        value_name = "K/N",
        conflicts_with = "passes",
        allow_hyphen_values = true
    )]
    part: Option<(u32, u32)>,
    /// Continue the render a partial EXR holds (an interrupted or shorter render of this
    /// scene): its passes are kept, the rest rendered.
    #[arg(long, value_name = "PARTIAL.exr")]
    resume: Option<PathBuf>,
    /// Render frames A to B of a sequence (vdb files named with #### or {frame:04}), into
    /// numbered images; each frame's majorant starts from the previous frame's learned one.
    #[arg(long, value_parser = parse_range, value_name = "A-B", allow_hyphen_values = true)]
    frames: Option<(u32, u32)>,
    /// Start from this majorant grid (a pilot's, from `nulltrack learn`): render.majorant.load.
    #[arg(long, value_name = "M.ntmaj")]
    majorant: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The partial EXRs, in any order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// The merged EXR (itself a partial: it can be merged again).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write the workers' learned majorants, merged by cell-wise maximum.
    #[arg(long, value_name = "M.ntmaj")]
    majorant_out: Option<PathBuf>,
    /// Do not write the PNG preview.
    #[arg(long)]
    no_png: bool,
    /// Write no partial render (NAME.partial.exr) beside the merged image: a final frame
    /// that `merge` and `--resume` cannot take again.
    #[arg(long)]
    no_partial: bool,
}

#[derive(clap::Args)]
pub struct LearnArgs {
    scene: PathBuf,
    /// The majorant grid to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Passes of 1 sample per pixel.
    #[arg(long, default_value_t = 8)]
    passes: u32,
    /// The pilot's image size (the majorant does not depend on it) [a quarter of the
    /// scene's pixels].
    #[arg(long, value_parser = parse_res)]
    res: Option<[u32; 2]>,
    /// For a sequence: the frame to learn.
    #[arg(long)]
    frame: Option<u32>,
    /// Override scene values, as for render.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

fn parse_part(s: &str) -> Result<(u32, u32), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 2/4")?;
    let num = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("'{s}': '{t}' is not a number from 1 up"))
    };
    let (k, n) = (num(k)?, num(n)?);
    if !(1..=n).contains(&k) {
        return Err(format!("{k}/{n}: expected 1 <= K <= N"));
    }
    Ok((k, n))
}

/// A..B or A-B (passes or frames), each a number from 0.
fn parse_range(s: &str) -> Result<(u32, u32), String> {
    let (a, b) = s
        .split_once("..")
        .or_else(|| s.split_once('-').filter(|(a, _)| !a.is_empty()))
        .ok_or_else(|| format!("'{s}': expected A..B (or A-B), e.g. 1..4"))?;
    let n = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("'{s}': '{t}' is not a number from 0 up"))
    };
    Ok((n(a)?, n(b)?))
}

/// The scene the flags describe: the file (or a bare VDB's scene) with `--set`, then the
/// flags as typed edits, checked again.
fn scene(args: &RenderArgs) -> Result<Scene> {
    let framing = Framing {
        grid: args.grid.clone(),
        up: args.up,
        motion_blur: args.motion_blur,
    };
    let (mut scene, chose) = Scene::open(&args.input, &framing, &args.overrides)?;
    if let Some(chose) = chose {
        eprintln!("{}: {chose}", args.input.display());
    }
    if let Some(m) = &args.majorant {
        scene.file.render.majorant.load =
            Some(std::path::absolute(m).unwrap_or_else(|_| m.clone()));
    }
    scene.edit(&Edits {
        spp: args.spp,
        pass_spp: args.pass_spp,
        seed: args.seed,
        max_depth: args.max_depth,
        resolution: args.res,
    })?;
    Ok(scene)
}

pub fn render(args: RenderArgs) -> Result<()> {
    let scene = scene(&args)?;
    if let Some(out) = &args.scene_out {
        nulltrack::files::refuse_overwriting_inputs([out.as_path()], &scene.inputs())?;
        nulltrack::files::atomic::write_atomic(out, |tmp| {
            Ok(std::fs::write(tmp, scene.to_toml()?)?)
        })?;
        println!("wrote the scene to {}", out.display());
    }
    let passes = match (args.passes, args.part) {
        (Some((first, last)), _) => Passes::Range { first, last },
        (_, Some((k, n))) => Passes::Part { k, n },
        _ => Passes::All,
    };
    let job = Job {
        passes,
        resume: args.resume.clone(),
        frames: args.frames,
        output: OutputSpec {
            write: true,
            exr: args.output.clone(),
            png: !args.no_png,
            exposure: args.exposure,
            write_every: args.write_every,
            stats_csv: args.stats.clone(),
            partial: !args.no_partial,
            display: args.display_server.clone(),
        },
        threads: args.threads,
        ..Job::new(scene)
    };
    let spp = job.scene.file.render.spp;
    let pass_spp = job.scene.file.render.pass_spp();
    let bar = indicatif::ProgressBar::new(job.scene.file.render.passes() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{bar:30} pass {pos}/{len} {msg} ETA {eta}",
    )?);
    let rendered = job.run(&super::INTERRUPTED, |event| match event {
        Event::Start {
            renderer,
            resumed,
            threads,
            ..
        } => {
            rendering();
            if let Some(p) = args.resume.as_ref().filter(|_| resumed > 0) {
                eprintln!("resuming {} after {resumed} passes", p.display());
            }
            bar.reset();
            let mut reads = match renderer.medium.field.precisions() {
                p if p.is_empty() => p,
                p => format!(", {p}"),
            };
            if renderer.one_tap() {
                reads += ", one-voxel (stochastic) lookups";
            }
            eprintln!(
                "rendering {} at {}x{}, {spp} spp in passes of {pass_spp}, majorant {}{reads}, {threads} threads",
                args.input.display(),
                renderer.camera.width,
                renderer.camera.height,
                renderer.majorant.label,
            );
            if let Some(s) = &renderer.shutter {
                eprintln!("{}", renderer.motion_summary(s));
            }
        }
        Event::Pass { report, passes } => {
            let line = report.summary(passes);
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
                bar.set_message(format!(
                    "{:.0} samples/s",
                    report.stats.paths as f64 / report.seconds.max(1e-9)
                ));
                bar.inc(1);
            }
        }
        Event::Note(said) => {
            if bar.is_hidden() {
                eprintln!("{said}");
            } else {
                bar.println(said);
            }
        }
        Event::Finished { rendered: r } => {
            bar.finish_and_clear();
            let total: f64 = r.passes.iter().map(|p| p.seconds).sum();
            let Some(out) = &r.output else { return };
            let pngs = out
                .png
                .as_ref()
                .map(|p| format!(" and {}", p.display()))
                .unwrap_or_default();
            println!(
                "wrote {}{pngs}: {} spp in {total:.2} s (majorant built in {:.3} s), peak memory {:.0} MiB",
                out.exr.display(),
                r.spp,
                r.majorant_seconds,
                nulltrack::measure::bench::peak_rss_bytes() as f64 / 1048576.0
            );
            if let Some(path) = &r.majorant_saved {
                println!("wrote the majorant grid to {}", path.display());
            }
        }
    })?;
    if let Some(r) = rendered.last().filter(|r| r.interrupted) {
        bail!(
            "interrupted after {} passes; the image holds the finished passes",
            r.passes.len()
        );
    }
    Ok(())
}

pub fn merge(args: MergeArgs) -> Result<()> {
    let merged = nulltrack::job::merge_files(
        &args.parts,
        &args.output,
        args.majorant_out.as_deref(),
        !args.no_png,
        !args.no_partial,
    )?;
    let beside = nulltrack::job::partial::beside(&args.output);
    println!(
        "wrote {}{}: {} partials, passes {:?}, {} spp",
        args.output.display(),
        if args.no_partial {
            String::new()
        } else {
            format!(" and {}", beside.display())
        },
        args.parts.len(),
        merged.passes,
        merged.film.samples_per_pixel()
    );
    if let Some(m) = &args.majorant_out {
        println!("wrote the merged majorant to {}", m.display());
    }
    Ok(())
}

pub fn learn(args: LearnArgs) -> Result<()> {
    let mut scene = load_scene(&args.scene, &args.overrides, None)?;
    if let Some(f) = args.frame {
        scene = scene.at_frame(f)?;
    }
    let start = std::time::Instant::now();
    let [w, h] = nulltrack::job::learn_into(
        &scene,
        args.passes,
        args.res,
        &args.output,
        &Default::default(),
    )?;
    println!(
        "learned the majorant of {} in {} passes of 1 spp at {w}x{h} ({:.2} s); wrote {}",
        args.scene.display(),
        args.passes,
        start.elapsed().as_secs_f64(),
        args.output.display()
    );
    Ok(())
}
