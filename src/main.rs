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
