//! The `nulltrack` command line.

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use nulltrack::scene::Scene;
use nulltrack::vdb::{Storage, VdbFile};
use std::path::PathBuf;
use std::process::ExitCode;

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
        /// Voxel size in scene units (default: the finest VDB input's voxel size).
        #[arg(long)]
        voxel_size: Option<f32>,
        /// The .vdb file to write.
        #[arg(short, long)]
        output: PathBuf,
        /// How values are stored on disk.
        #[arg(long, value_enum, default_value_t = Storage::Float)]
        storage: Storage,
    },
    /// Benchmarks, printed with their baselines from the same run.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum BenchWhat {
    /// ns per trilinear lookup: OpenVDB's BoxSampler against the bridge's leaf-cached path.
    Lookups {
        /// A .vdb file (default: the shipped Blender smoke plume).
        file: Option<PathBuf>,
        #[arg(long, default_value = "density")]
        grid: String,
        #[arg(long, default_value_t = 4_000_000)]
        lookups: usize,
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
    let Some(h) = voxel_size.or(field.finest_voxel()) else {
        bail!("the scene has no VDB input to take a voxel size from: give --voxel-size");
    };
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
        nulltrack::bench::peak_rss_bytes() as f64 / 1048576.0
    );
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info { file, json } => {
            let info = VdbFile::open(&file)?.info()?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&nulltrack::info::json(&info))?
                );
            } else {
                print!("{}", nulltrack::info::table(&info));
            }
        }
        Command::Bake {
            scene,
            voxel_size,
            output,
            storage,
        } => bake(scene, voxel_size, output, storage)?,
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
            let info = vdb
                .info()?
                .grids
                .into_iter()
                .find(|g| g.name == grid)
                .expect("scalar_grid found it");
            let (lo, hi) = info.world_bounds();
            nulltrack::bench::lookups(&scalar, lo, hi, info.voxel_size.x as f32, lookups)?;
        }
        Command::Bench {
            what: BenchWhat::Graph { scene, evals },
        } => {
            let scene = Scene::load(&scene.unwrap_or_else(|| shipped("scenes/plume_detail.toml")))?;
            let field = scene.field()?;
            nulltrack::bench::eval(&field, evals)?;
            let h = field.finest_voxel().unwrap_or(0.02);
            nulltrack::bench::bake(&field, &[h, h / 2.0])?;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
