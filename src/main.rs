//! The `nulltrack` command line.

use clap::{Parser, Subcommand};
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
        #[arg(long, value_enum, default_value_t = nulltrack::vdb::Storage::Float)]
        storage: nulltrack::vdb::Storage,
    },
    /// Benchmarks: ns per trilinear lookup (OpenVDB's BoxSampler against the bridge's path).
    Bench {
        /// A .vdb file (default: the shipped Blender smoke plume).
        file: Option<PathBuf>,
        /// The grid to sample.
        #[arg(long, default_value = "density")]
        grid: String,
        /// Lookups per measurement.
        #[arg(long, default_value_t = 4_000_000)]
        lookups: usize,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info { file, json } => {
            let info = nulltrack::vdb::VdbFile::open(&file)?.info()?;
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
        } => {
            let scene = nulltrack::scene::Scene::load(&scene)?;
            let field = scene.field()?;
            let h = match voxel_size.or(field.finest_voxel()) {
                Some(h) => h,
                None => anyhow::bail!("the scene has no VDB input: give --voxel-size"),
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
        }
        Command::Bench {
            file,
            grid,
            lookups,
        } => {
            let file = file.unwrap_or_else(|| {
                PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                    .join("scenes/assets/smoke_plume_res64_f60_full.vdb")
            });
            let vdb = nulltrack::vdb::VdbFile::open(&file)?;
            let info = vdb.info()?;
            let g = info.grids.iter().find(|g| g.name == grid);
            let scalar = vdb.scalar_grid(&grid)?;
            let g = g.expect("scalar_grid found it");
            let (lo, hi) = g.world_bounds();
            nulltrack::bench::lookups(&scalar, lo, hi, g.voxel_size.x as f32, lookups)?;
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
