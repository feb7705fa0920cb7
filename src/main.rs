//! The `nulltrack` command line.

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use nulltrack::measure::converge::Method;
use nulltrack::scene::Scene;
use nulltrack::vdb::{Storage, VdbFile};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(
    name = "nulltrack",
    version,
    about = "Volume renderer for OpenVDB grids and procedural noise, by progressive null tracking"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a .vdb file's grids: type, class, voxels, transform, bounds, value range, metadata.
    Info {
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Bake a scene's density graph into a sparse VDB fog volume (its "baked twin").
    Bake {
        scene: PathBuf,
        /// Voxel size in scene units (default: the finest VDB input's voxel size, else 1/256
        /// of the medium's longest side).
        #[arg(long)]
        voxel_size: Option<f32>,
        /// The .vdb file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// How values are stored on disk.
        #[arg(long, value_enum, default_value_t = Storage::Float)]
        storage: Storage,
    },
    /// Render a scene (.toml), or a .vdb file framed and lit automatically.
    Render(RenderArgs),
    /// Merge partial renders (`render --passes`, from any machines) of one render into its
    /// image: the same, to float rounding, as one render of all their passes.
    Merge {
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
    },
    /// Learn a scene's majorant in a few cheap passes and write it: the pilot job whose grid
    /// every farm worker loads (`render --majorant M`), so none averages in unlearned passes.
    Learn {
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
    },
    /// Render with several methods until a time budget runs out; chart error against time
    /// and against density lookups.
    Converge(ConvergeArgs),
    /// Compare an image with a reference: MSE, relMSE, mean squared z-score; an error map.
    Compare {
        image: PathBuf,
        reference: PathBuf,
        /// Write a heat map of the relative squared error here (PNG).
        #[arg(long)]
        heat_map: Option<PathBuf>,
        /// The relative squared error drawn white in the heat map.
        #[arg(long, default_value_t = 0.1)]
        heat_scale: f32,
    },
    /// Export a VDB grid as a dense Mitsuba 3 .vol grid (for cross-checks with Mitsuba).
    ExportVol {
        file: PathBuf,
        #[arg(long, default_value = "density")]
        grid: String,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Read a .vdb file and exit 0, or 1 on an error: run by nulltrack itself in a child
    /// process before it reads a file, so that a file that crashes OpenVDB cannot take the
    /// renderer down.
    #[command(hide = true)]
    CheckVdb {
        file: PathBuf,
        /// Read only these grids (all if none is named).
        #[arg(long = "grid")]
        grids: Vec<String>,
    },
    /// Benchmarks, printed with their baselines from the same run.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(clap::Args)]
struct ConvergeArgs {
    scene: PathBuf,
    /// Comma-separated methods.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "progressive,prototype,baked,exact,bound,global,fixed,unclamped"
    )]
    methods: Vec<Method>,
    /// Seconds per method.
    #[arg(long, default_value_t = 20.0)]
    budget: f64,
    /// A reference image (default: rendered with an exact majorant and cached beside the scene).
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Samples per pixel of a rendered reference.
    #[arg(long, default_value_t = 1024)]
    reference_spp: u32,
    #[arg(long, default_value_t = 1)]
    pass_spp: u32,
    /// Directory for the CSV and charts.
    #[arg(short, long, default_value = "converge")]
    output: PathBuf,
    /// Resolution as WxH (camera.resolution).
    #[arg(long, value_parser = parse_res)]
    res: Option<[u32; 2]>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

#[derive(clap::Args)]
struct RenderArgs {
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
    /// Override any scene value: --set medium.density_scale=20 --set camera.fov=30.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// For a .vdb input: the grid to render (default: density, else the first fog volume).
    #[arg(long)]
    grid: Option<String>,
    /// For a .vdb input: the up axis (Blender's files are Z-up).
    #[arg(long, value_enum, default_value_t = nulltrack::scene::Up::Y)]
    up: nulltrack::scene::Up,
    /// Write per-pass statistics (lookups, collisions, majorant learning) as CSV.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// Write the effective scene as TOML (a starting point for a real scene).
    #[arg(long)]
    scene_out: Option<PathBuf>,
    /// Render only passes A to B (1-based, inclusive) of the whole render, with the same
    /// seeds, the majorant frozen as it starts: a partial render for `merge` (farm work).
    #[arg(long, value_parser = parse_range, value_name = "A..B")]
    passes: Option<(u32, u32)>,
    /// Render the K-th of N contiguous shares of the passes (as --passes): what a farm's
    /// K-th task of N renders.
    #[arg(long, value_parser = parse_part, value_name = "K/N", conflicts_with = "passes")]
    part: Option<(u32, u32)>,
    /// Continue the render a partial EXR holds (an interrupted or shorter render of this
    /// scene): its passes are kept, the rest rendered.
    #[arg(long, value_name = "PARTIAL.exr")]
    resume: Option<PathBuf>,
    /// Render frames A to B of a sequence (vdb files named with #### or {frame:04}), into
    /// numbered images; each frame's majorant starts from the previous frame's learned one.
    #[arg(long, value_parser = parse_range, value_name = "A-B")]
    frames: Option<(u32, u32)>,
    /// Start from this majorant grid (a pilot's, from `nulltrack learn`): render.majorant.load.
    #[arg(long, value_name = "M.ntmaj")]
    majorant: Option<PathBuf>,
}

fn parse_part(s: &str) -> Result<(u32, u32), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 2/4")?;
    let num = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("'{t}' is not a number"))
    };
    let (k, n) = (num(k)?, num(n)?);
    if !(1..=n).contains(&k) {
        return Err(format!("{k}/{n}: expected 1 <= K <= N"));
    }
    Ok((k, n))
}

fn parse_range(s: &str) -> Result<(u32, u32), String> {
    let (a, b) = s
        .split_once("..")
        .or_else(|| s.split_once('-'))
        .ok_or("expected A..B, e.g. 1..4")?;
    let n = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("'{t}' is not a pass number"))
    };
    Ok((n(a)?, n(b)?))
}

fn parse_res(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or("expected WxH, e.g. 640x480")?;
    Ok([
        w.trim().parse().map_err(|_| "width is not a number")?,
        h.trim().parse().map_err(|_| "height is not a number")?,
    ])
}

#[derive(Subcommand)]
enum BenchWhat {
    /// ns per trilinear lookup: OpenVDB's BoxSampler against the flat index's sampler.
    Lookups {
        /// A .vdb file (default: the shipped Blender smoke plume).
        file: Option<PathBuf>,
        #[arg(long, default_value = "density")]
        grid: String,
        #[arg(long, default_value_t = 4_000_000)]
        lookups: usize,
    },
    /// Each majorant kind on one scene: build time, time to first image, time per pass,
    /// lookups per path; against bake-then-render.
    Majorants {
        /// A scene (default: scenes/plume_detail.toml).
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 8)]
        passes: u32,
        #[arg(long, default_value_t = 1)]
        pass_spp: u32,
        /// Override scene values (e.g. camera.resolution=[240,270]).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// The bake ladder: bake-then-render at ever finer voxel sizes against the progressive
    /// render: bake time, file size, peak memory, time to the first image, error; a chart.
    Ladder {
        /// A scene (default: scenes/plume_detail.toml).
        scene: Option<PathBuf>,
        /// Voxel sizes: the default bake size, then halved, this many in all.
        #[arg(long, default_value_t = 4)]
        levels: u32,
        #[arg(long, default_value_t = 64)]
        spp: u32,
        #[arg(long, default_value_t = 512)]
        reference_spp: u32,
        /// Where the chart goes.
        #[arg(short, long, default_value = ".")]
        output: PathBuf,
        /// Override scene values (e.g. camera.resolution=[240,270]).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// How a render's cost grows with image size, samples, voxel count and threads, one
    /// row each.
    Scaling {
        /// A scene (default: scenes/cloud_vdb.toml).
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 4)]
        passes: u32,
        #[arg(long, default_value_t = 4)]
        pass_spp: u32,
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Override scene values (e.g. camera.resolution=[256,160]).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Ratio tracking against importance-sampled ratio tracking on 1D extinctions: variance
    /// x lookups, and a chart of relMSE against lookups.
    Transmittance {
        /// Directory for the chart.
        #[arg(short, long, default_value = "bench")]
        output: PathBuf,
        /// Repetitions per sample count.
        #[arg(long, default_value_t = 64)]
        runs: usize,
    },
    /// The progressive render's bias at finite samples: against exact-majorant renders.
    Accuracy {
        /// A scene (default: scenes/plume_detail.toml).
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 64)]
        spp: u32,
        /// Comma-separated pass sizes (samples per pixel per pass).
        #[arg(long, value_delimiter = ',', default_value = "4,64")]
        pass_spp: Vec<u32>,
        /// Block size in pixels for the block-averaged errors.
        #[arg(long, default_value_t = 16)]
        block: u32,
        /// Override scene values (e.g. camera.resolution=[256,256]).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// ns per density-graph evaluation, and bake time and memory at two voxel sizes.
    Graph {
        /// A scene (default: scenes/plume_detail.toml, two VDB grids and a 5-octave fbm).
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 2_000_000)]
        evals: usize,
    },
}

/// A file shipped in the repository.
fn shipped(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn bake(scene: PathBuf, voxel_size: Option<f32>, output: PathBuf, storage: Storage) -> Result<()> {
    let scene = Scene::load(&scene)?;
    let field = scene.field()?;
    let h = voxel_size.unwrap_or(field.bake_voxel());
    let r = nulltrack::field::bake::bake(&field, h, &output, storage)?;
    println!(
        "baked {} at voxel size {}: {} active voxels in {} leaves ({} of {} blocks skipped by range), {:.3} s",
        output.display(),
        r.voxel_size,
        r.active_voxels,
        r.leaves,
        r.blocks_skipped_by_range,
        r.blocks_total,
        r.seconds
    );
    println!(
        "memory: {:.1} MiB of voxel data, file {:.1} MiB, process peak {:.1} MiB",
        r.voxel_bytes as f64 / 1048576.0,
        r.file_bytes as f64 / 1048576.0,
        nulltrack::measure::bench::peak_rss_bytes() as f64 / 1048576.0
    );
    Ok(())
}

/// Set by Ctrl-C once passes render: the pass in flight finishes, what is rendered is
/// written, the command stops.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// Whether passes have started. Before that (loading, baking, building majorants, the
/// pilot) nothing is rendered yet, and Ctrl-C ends the process at once, removing the
/// temporary file of a write in progress (a bake's).
static RENDERING: AtomicBool = AtomicBool::new(false);

fn on_interrupt() {
    if RENDERING.load(Ordering::SeqCst) {
        INTERRUPTED.store(true, Ordering::SeqCst);
    } else {
        nulltrack::files::atomic::remove_unfinished();
        eprintln!(
            "error: interrupted before the first pass or the end of a bake; nothing was written"
        );
        std::process::exit(1);
    }
}

fn render(args: RenderArgs) -> Result<()> {
    let mut overrides = args.overrides.clone();
    let mut set = |key: &str, v: Option<String>| {
        if let Some(v) = v {
            overrides.push(format!("{key}={v}"));
        }
    };
    set("render.spp", args.spp.map(|v| v.to_string()));
    set("render.pass_spp", args.pass_spp.map(|v| v.to_string()));
    set("render.seed", args.seed.map(|v| v.to_string()));
    set("render.max_depth", args.max_depth.map(|v| v.to_string()));
    set(
        "camera.resolution",
        args.res.map(|[w, h]| format!("[{w}, {h}]")),
    );
    set(
        "render.majorant.load",
        args.majorant.as_ref().map(|m| {
            let m = std::path::absolute(m).unwrap_or_else(|_| m.clone());
            toml::Value::String(m.display().to_string()).to_string()
        }),
    );
    let scene = if args.input.extension().is_some_and(|e| e == "vdb") {
        let (scene, chose) =
            Scene::for_vdb(&args.input, args.grid.as_deref(), args.up, &overrides)?;
        eprintln!("{}: {chose}", args.input.display());
        scene
    } else {
        Scene::load_with(&args.input, &overrides)?
    };
    if let Some(out) = &args.scene_out {
        nulltrack::files::atomic::write_atomic(out, |tmp| {
            Ok(std::fs::write(tmp, scene.to_toml()?)?)
        })?;
        println!("wrote the scene to {}", out.display());
    }
    // A range of passes goes beside the whole render's image, named by its passes or part.
    let exr = args.output.clone().or_else(|| {
        let tag = match (args.passes, args.part) {
            (Some((a, b)), _) => format!("passes-{a}-{b}"),
            (_, Some((k, n))) => format!("part-{k}-of-{n}"),
            _ => return None,
        };
        Some(scene.output_path().with_extension(format!("{tag}.exr")))
    });
    let Some((first, last)) = args.frames else {
        render_scene(&args, &scene, exr, None)?;
        return Ok(());
    };
    if first > last {
        bail!("--frames {first}-{last}: expected A-B with A <= B");
    }
    // A sequence: numbered images, each frame's majorant starting from the previous one's.
    let mut warm: Option<(u32, Vec<u8>)> = None;
    for frame in first..=last {
        let at = scene.at_frame(frame)?;
        let base = exr.clone().unwrap_or_else(|| at.output_path());
        let numbered = nulltrack::scene::frame_path(&base, frame)
            .unwrap_or_else(|| base.with_extension(format!("{frame:04}.exr")));
        let prev = warm
            .as_ref()
            .map(|(f, m)| (format!("frame {f}"), m.as_slice()));
        let learned = render_scene(&args, &at, Some(numbered), prev)?;
        warm = Some((frame, learned));
    }
    Ok(())
}

/// Renders one scene (a frame of a sequence: `warm` is the previous frame's name and learned
/// majorant) as the flags ask; returns the majorant grid it ends with.
fn render_scene(
    args: &RenderArgs,
    scene: &Scene,
    exr: Option<PathBuf>,
    warm: Option<(String, &[u8])>,
) -> Result<Vec<u8>> {
    use nulltrack::render::{Output, Renderer, run};
    let output = Output {
        exposure: args.exposure,
        write_every: args.write_every,
        stats_csv: args.stats.clone(),
        ..Output::for_scene(scene, exr.as_deref(), !args.no_png)?
    };
    output.check_writable()?;
    if let Some(n) = args.threads.filter(|n| *n > 1024) {
        bail!("--threads {n}: at most 1024");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()?;
    let mut renderer = Renderer::new(scene)?;
    if let Some((what, grid)) = warm {
        renderer.majorant.warm_start(grid, &what)?;
    }
    let passes = scene.file.render.passes();
    let range = args.passes.or(args
        .part
        .map(|(k, n)| ((k - 1) * passes / n + 1, k * passes / n)));
    if let Some((a, b)) = range {
        if a > passes {
            bail!("--passes {a}..{b}: the render has only {passes} passes");
        }
        if b < a {
            bail!(
                "--part {}/{}: the render has only {passes} passes, none for this part",
                args.part.map_or(0, |p| p.0),
                args.part.map_or(0, |p| p.1)
            );
        }
        renderer.only_passes(a, b)?;
    }
    if let Some(p) = &args.resume {
        let what = p.display().to_string();
        renderer.resume(nulltrack::job::partial::Partial::read(p)?, &what)?;
        eprintln!("resuming {what} after {} passes", renderer.passes_done());
    }
    let r = &scene.file.render;
    eprintln!(
        "rendering {} at {}x{}, {} spp in passes of {}, majorant {}, {} threads",
        args.input.display(),
        renderer.camera.width,
        renderer.camera.height,
        r.spp,
        r.pass_spp(),
        renderer.majorant.label,
        pool.current_num_threads()
    );
    let bar = indicatif::ProgressBar::new(r.passes() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{bar:30} pass {pos}/{len} {msg} ETA {eta}",
    )?);
    RENDERING.store(true, Ordering::SeqCst);
    let outcome = pool.install(|| {
        run(
            scene,
            &mut renderer,
            &output,
            &INTERRUPTED,
            |report, passes| {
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
            },
        )
    })?;
    bar.finish_and_clear();
    let total: f64 = outcome.passes.iter().map(|p| p.seconds).sum();
    let pngs = output
        .png
        .map(|p| format!(" and {}", p.display()))
        .unwrap_or_default();
    println!(
        "wrote {}{pngs}: {} spp in {:.2} s (majorant built in {:.3} s), peak memory {:.0} MiB",
        output.exr.display(),
        renderer.film().samples_per_pixel(),
        total,
        renderer.majorant.build_seconds,
        nulltrack::measure::bench::peak_rss_bytes() as f64 / 1048576.0
    );
    if let Some(path) = &outcome.majorant_saved {
        println!("wrote the majorant grid to {}", path.display());
    }
    if outcome.interrupted {
        bail!(
            "interrupted after {} passes; the image holds the finished passes",
            outcome.passes.len()
        );
    }
    Ok(renderer.majorant.to_bytes())
}

fn merge(
    parts: &[PathBuf],
    output: &std::path::Path,
    majorant_out: Option<&std::path::Path>,
    png: bool,
) -> Result<()> {
    use nulltrack::job::partial::{Partial, merge};
    let read: Vec<(String, Partial)> = parts
        .iter()
        .map(|p| Ok((p.display().to_string(), Partial::read(p)?)))
        .collect::<Result<_>>()?;
    let merged = merge(&read)?;
    let image = merged.image(&[]);
    image.write_exr(output)?;
    if png {
        image.write_png(&output.with_extension("png"), 0.0)?;
    }
    println!(
        "wrote {}: {} partials, passes {:?}, {} spp",
        output.display(),
        parts.len(),
        merged.passes,
        merged.film.samples_per_pixel()
    );
    if let Some(m) = majorant_out {
        let Some(bytes) = &merged.majorant else {
            bail!("the partials carry no majorant grid to merge");
        };
        nulltrack::files::atomic::write_atomic(m, |tmp| Ok(std::fs::write(tmp, bytes)?))?;
        println!("wrote the merged majorant to {}", m.display());
    }
    Ok(())
}

fn learn(
    scene: &std::path::Path,
    output: &std::path::Path,
    passes: u32,
    res: Option<[u32; 2]>,
    frame: Option<u32>,
    mut overrides: Vec<String>,
) -> Result<()> {
    let base = Scene::load_with(scene, &overrides)?;
    let [w, h] = res.unwrap_or_else(|| {
        let [w, h] = base.file.camera.resolution;
        [w.div_ceil(2), h.div_ceil(2)]
    });
    overrides.push(format!("camera.resolution=[{w}, {h}]"));
    let mut scene_obj = Scene::load_with(scene, &overrides)?;
    if let Some(f) = frame {
        scene_obj = scene_obj.at_frame(f)?;
    }
    let mut renderer = nulltrack::render::Renderer::new(&scene_obj)?;
    let cancel = AtomicBool::new(false);
    let start = std::time::Instant::now();
    renderer.render(passes.max(1), 1, &cancel, |_, _, _| Ok(()))?;
    renderer.majorant.save(output)?;
    println!(
        "learned the majorant of {} in {passes} passes of 1 spp at {w}x{h} ({:.2} s); wrote {}",
        scene.display(),
        start.elapsed().as_secs_f64(),
        output.display()
    );
    Ok(())
}

fn converge(args: ConvergeArgs) -> Result<()> {
    let ConvergeArgs {
        scene,
        methods,
        budget,
        reference,
        reference_spp,
        pass_spp,
        output,
        res,
        mut overrides,
    } = args;
    use nulltrack::measure::converge::{
        ConvergeOptions, reference as make_reference, run, time_to, write,
    };
    if let Some([w, h]) = res {
        overrides.push(format!("camera.resolution=[{w}, {h}]"));
    }
    let opts = ConvergeOptions {
        methods: methods.clone(),
        budget,
        pass_spp,
        overrides,
    };
    opts.validate()?;
    std::fs::create_dir_all(&output)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", output.display()))?;
    // From here on Ctrl-C stops after the pass in flight (an interrupted reference is not
    // cached).
    RENDERING.store(true, Ordering::SeqCst);
    let reference = make_reference(
        &scene,
        &opts.overrides,
        reference.as_deref(),
        reference_spp,
        &INTERRUPTED,
    )?;
    let (rows, error_seconds) = run(&scene, &reference, &opts, &INTERRUPTED)?;
    let title = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    write(&output, &title, &rows, &methods, &reference)?;
    println!(
        "{:<12} {:>14} {:>8} {:>6} {:>13} {:>14} {:>16}",
        "method",
        "first image s",
        "passes",
        "spp",
        "final relMSE",
        "s to relMSE 1%",
        "s to relMSE 0.2%"
    );
    for m in methods.iter().map(|m| m.name()) {
        let mine: Vec<_> = rows.iter().filter(|r| r.method == m).collect();
        let (first, last) = (mine[0], mine[mine.len() - 1]);
        let to = |target| time_to(&rows, &m, target).map_or("-".to_string(), |t| format!("{t:.2}"));
        println!(
            "{m:<12} {:>14.3} {:>8} {:>6} {:>13.3e} {:>14} {:>16}",
            first.seconds,
            last.pass,
            last.spp,
            last.rel_mse,
            to(0.01),
            to(0.002)
        );
    }
    let wall: f64 = methods
        .iter()
        .map(|m| {
            rows.iter()
                .rfind(|r| r.method == m.name())
                .map_or(0.0, |r| r.seconds)
        })
        .sum();
    println!(
        "error computation: {:.3} s in all, {:.2}% of the timed {wall:.1} s (excluded from the times)",
        error_seconds,
        100.0 * error_seconds / wall.max(1e-9)
    );
    println!(
        "wrote {}/converge.csv, converge_time.png/svg, converge_lookups.png/svg",
        output.display()
    );
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    let _ = ctrlc::set_handler(on_interrupt);
    if !matches!(cli.command, Command::CheckVdb { .. }) {
        match std::env::current_exe() {
            Ok(exe) => nulltrack::vdb::check_files_with(exe),
            Err(e) => bail!("cannot find this program's own file, to read VDB files safely: {e}"),
        }
    }
    match cli.command {
        Command::CheckVdb { file, grids } => {
            if grids.is_empty() {
                VdbFile::open(&file)?;
            } else {
                VdbFile::open_grids(&file, &grids)?;
            }
        }
        Command::Info { file, json } => {
            let info = VdbFile::open(&file)?.info()?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&nulltrack::vdb::info::json(&info))?
                );
            } else {
                print!("{}", nulltrack::vdb::info::table(&info));
            }
        }
        Command::Bake {
            scene,
            voxel_size,
            output,
            storage,
        } => bake(scene, voxel_size, output, storage)?,
        Command::Render(args) => render(args)?,
        Command::Merge {
            parts,
            output,
            majorant_out,
            no_png,
        } => merge(&parts, &output, majorant_out.as_deref(), !no_png)?,
        Command::Learn {
            scene,
            output,
            passes,
            res,
            frame,
            overrides,
        } => learn(&scene, &output, passes, res, frame, overrides)?,
        Command::Converge(args) => converge(args)?,
        Command::Compare {
            image,
            reference,
            heat_map,
            heat_scale,
        } => {
            let (a, b) = (
                nulltrack::files::image::RgbImage::read_exr(&image)?,
                nulltrack::files::image::RgbImage::read_exr(&reference)?,
            );
            let e = nulltrack::measure::compare::image_error(&a, &b)?;
            print!("MSE {:.6e}  relMSE {:.6e}", e.mse, e.rel_mse);
            match e.mean_z2 {
                Some(z2) => println!(
                    "  mean z^2 {z2:.3} (about 1 when the images agree within their noise)"
                ),
                None => println!("  (no variance channels: no z-score)"),
            }
            if let Some(path) = heat_map {
                nulltrack::measure::compare::heat_map(&a, &b, heat_scale).write_png(&path, 0.0)?;
                println!("wrote {}", path.display());
            }
        }
        Command::ExportVol { file, grid, output } => {
            let e = nulltrack::vdb::export::export_vol(&file, &grid, &output)?;
            println!(
                "{}: {}x{}x{} voxels filling the box {} .. {}",
                output.display(),
                e.resolution.x,
                e.resolution.y,
                e.resolution.z,
                e.world_min,
                e.world_max
            );
        }
        Command::Bench {
            what:
                BenchWhat::Lookups {
                    file,
                    grid,
                    lookups,
                },
        } => {
            let file =
                file.unwrap_or_else(|| shipped("scenes/assets/smoke_plume_res64_f60_full.vdb"));
            let vdb = VdbFile::open(&file)?;
            let scalar = vdb.scalar_grid(&grid)?;
            let info = vdb.grid_info(&grid)?;
            let (lo, hi) = info.world_bounds();
            nulltrack::measure::bench::lookups(&scalar, lo, hi, info.voxel_size.x as f32, lookups)?;
        }
        Command::Bench {
            what:
                BenchWhat::Majorants {
                    scene,
                    passes,
                    pass_spp,
                    overrides,
                },
        } => {
            let scene = scene.unwrap_or_else(|| shipped("scenes/plume_detail.toml"));
            nulltrack::measure::bench::majorants(&scene, &overrides, passes, pass_spp)?;
        }
        Command::Bench {
            what:
                BenchWhat::Ladder {
                    scene,
                    levels,
                    spp,
                    reference_spp,
                    output,
                    overrides,
                },
        } => {
            let scene = scene.unwrap_or_else(|| shipped("scenes/plume_detail.toml"));
            std::fs::create_dir_all(&output)?;
            nulltrack::measure::bench::ladder(
                &scene,
                &overrides,
                levels,
                spp,
                reference_spp,
                &output,
            )?;
        }
        Command::Bench {
            what:
                BenchWhat::Scaling {
                    scene,
                    passes,
                    pass_spp,
                    runs,
                    overrides,
                },
        } => {
            let scene = scene.unwrap_or_else(|| shipped("scenes/cloud_vdb.toml"));
            nulltrack::measure::bench::scaling(&scene, &overrides, passes, pass_spp, runs)?;
        }
        Command::Bench {
            what:
                BenchWhat::Accuracy {
                    scene,
                    spp,
                    pass_spp,
                    block,
                    overrides,
                },
        } => {
            let scene = scene.unwrap_or_else(|| shipped("scenes/plume_detail.toml"));
            nulltrack::measure::bench::accuracy(&scene, &overrides, spp, &pass_spp, block)?;
        }
        Command::Bench {
            what: BenchWhat::Transmittance { output, runs },
        } => nulltrack::measure::bench::transmittance(&output, runs)?,
        Command::Bench {
            what: BenchWhat::Graph { scene, evals },
        } => {
            let scene = Scene::load(&scene.unwrap_or_else(|| shipped("scenes/plume_detail.toml")))?;
            let field = scene.field()?;
            nulltrack::measure::bench::eval(&field, evals)?;
            let h = field.bake_voxel();
            nulltrack::measure::bench::bake(&field, &[h, h / 2.0])?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // Output piped into `head` and closed: end quietly like other command-line tools,
    // rather than panic on the failed write.
    // SAFETY: restoring the default action of a signal, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
