//! `bench` and `converge`: flags into the measurements of `nulltrack::measure`.

use super::{parse_res, rendering};
use anyhow::Result;
use clap::Subcommand;
use nulltrack::measure::converge::Method;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct ConvergeArgs {
    scene: PathBuf,
    /// Comma-separated methods: progressive, prototype, baked-grid, bake-majorant, bound,
    /// global, fixed, unclamped.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "progressive,prototype,baked-grid,bake-majorant,bound,global,fixed,unclamped"
    )]
    methods: Vec<Method>,
    /// Seconds per method.
    #[arg(long, default_value_t = 20.0)]
    budget: f64,
    /// A reference image (default: rendered with a bounding majorant and cached beside the
    /// scene).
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

#[derive(Subcommand)]
pub enum BenchWhat {
    /// ns per trilinear lookup: OpenVDB's BoxSampler against the flat index's sampler.
    Lookups {
        /// A .vdb file (default: scenes/assets/smoke_plume_res64_f60_full.vdb, from a checkout).
        file: Option<PathBuf>,
        #[arg(long, default_value = "density")]
        grid: String,
        #[arg(long, default_value_t = 4_000_000)]
        lookups: usize,
    },
    /// What opening a file costs: the checking child's work, nulltrack's read and OpenVDB's
    /// own read of the same grids, with peak memory.
    Load {
        /// A .vdb file (default: scenes/assets/cloud_geonodes_vox0.02.vdb, from a checkout).
        file: Option<PathBuf>,
        /// The grids to read (default: every grid).
        #[arg(long)]
        grid: Vec<String>,
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// Each majorant kind on one scene: build time, time to first image, time per pass,
    /// lookups per path; against bake-then-render.
    Majorants {
        /// A scene (default: scenes/plume_detail.toml, from a checkout).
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
        /// A scene (default: scenes/plume_detail.toml, from a checkout).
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
        /// A scene (default: scenes/cloud_vdb.toml, from a checkout).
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
        /// Add the asset baked at 1/10 of its voxel size (1000x the voxels: the Blender
        /// cloud's 436M, 1.35 GB on disk, in a temporary folder), at auto and full precision.
        #[arg(long)]
        big: bool,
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
        /// A scene (default: scenes/plume_detail.toml, from a checkout).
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
        /// A scene (default: scenes/plume_detail.toml from a checkout: two VDB grids and a 5-octave fbm).
        scene: Option<PathBuf>,
        #[arg(long, default_value_t = 2_000_000)]
        evals: usize,
    },
}

/// A benchmark's input where none is given: the shipped file, relative to a checkout.
fn shipped(given: Option<PathBuf>, path: &str) -> PathBuf {
    given.unwrap_or_else(|| PathBuf::from(path))
}

pub fn bench(what: BenchWhat, report: Option<&Path>) -> Result<()> {
    use nulltrack::measure::bench;
    let title = format!("nulltrack bench {}", what.name());
    let written = match what {
        BenchWhat::Lookups {
            file,
            grid,
            lookups,
        } => bench::lookups::run(
            &shipped(file, "scenes/assets/smoke_plume_res64_f60_full.vdb"),
            &grid,
            lookups,
        ),
        BenchWhat::Load { file, grid, runs } => bench::load::run(
            &shipped(file, "scenes/assets/cloud_geonodes_vox0.02.vdb"),
            &grid,
            runs,
        ),
        BenchWhat::Majorants {
            scene,
            passes,
            pass_spp,
            overrides,
        } => bench::majorants::run(
            &shipped(scene, "scenes/plume_detail.toml"),
            &overrides,
            passes,
            pass_spp,
        ),
        BenchWhat::Ladder {
            scene,
            levels,
            spp,
            reference_spp,
            output,
            overrides,
        } => bench::ladder::run(
            &shipped(scene, "scenes/plume_detail.toml"),
            &overrides,
            levels,
            spp,
            reference_spp,
            &output,
        ),
        BenchWhat::Scaling {
            scene,
            passes,
            pass_spp,
            runs,
            overrides,
            big,
        } => bench::scaling::run(
            &shipped(scene, "scenes/cloud_vdb.toml"),
            &overrides,
            passes,
            pass_spp,
            runs,
            big,
        ),
        BenchWhat::Accuracy {
            scene,
            spp,
            pass_spp,
            block,
            overrides,
        } => bench::accuracy::run(
            &shipped(scene, "scenes/plume_detail.toml"),
            &overrides,
            spp,
            &pass_spp,
            block,
        ),
        BenchWhat::Transmittance { output, runs } => bench::transmittance::run(&output, runs),
        BenchWhat::Graph { scene, evals } => {
            bench::graph::run(&shipped(scene, "scenes/plume_detail.toml"), evals)
        }
    }?;
    match report {
        Some(path) => written.write(path, &title),
        None => Ok(()),
    }
}

impl BenchWhat {
    /// The benchmark's name on the command line.
    fn name(&self) -> &'static str {
        match self {
            BenchWhat::Lookups { .. } => "lookups",
            BenchWhat::Load { .. } => "load",
            BenchWhat::Majorants { .. } => "majorants",
            BenchWhat::Ladder { .. } => "ladder",
            BenchWhat::Scaling { .. } => "scaling",
            BenchWhat::Transmittance { .. } => "transmittance",
            BenchWhat::Accuracy { .. } => "accuracy",
            BenchWhat::Graph { .. } => "graph",
        }
    }
}

pub fn converge(args: ConvergeArgs) -> Result<()> {
    use nulltrack::measure::converge::{Converge, reference, run, summary, write};
    let scene = super::load_scene(&args.scene, &args.overrides, args.res)?;
    let opts = Converge {
        methods: args.methods,
        budget: args.budget,
        pass_spp: args.pass_spp,
    };
    opts.validate()?;
    std::fs::create_dir_all(&args.output)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", args.output.display()))?;
    // From here on Ctrl-C stops after the pass in flight (an interrupted reference is not
    // cached).
    rendering();
    let reference = reference(
        &scene,
        args.reference.as_deref(),
        args.reference_spp,
        &super::INTERRUPTED,
    )?;
    let (rows, error_seconds) = run(&scene, &reference, &opts, &super::INTERRUPTED)?;
    let title = args
        .scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    write(&args.output, &title, &rows, &opts.methods, &reference)?;
    print!("{}", summary(&rows, &opts.methods, error_seconds));
    println!(
        "wrote {}/converge.csv, converge_time.png/svg, converge_lookups.png/svg",
        args.output.display()
    );
    Ok(())
}
