//! The commands and their flags (clap lives here only): each command parses its flags,
//! builds what the library needs (a scene with typed edits, a job) and prints the result.

mod bench;
mod render;
mod tools;

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(
    name = "nulltrack",
    version,
    about = "Volume renderer for OpenVDB grids and procedural noise, by progressive null tracking"
)]
pub struct Cli {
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
    Bake(tools::BakeArgs),
    /// Render a scene (.toml), or a .vdb file framed and lit automatically.
    Render(render::RenderArgs),
    /// Merge partial renders (`render --passes`, from any machines) of one render into its
    /// image: the same, to float rounding, as one render of all their passes.
    Merge(render::MergeArgs),
    /// Learn a scene's majorant in a few cheap passes and write it: the pilot job whose grid
    /// every farm worker loads (`render --majorant M`), so none averages in unlearned passes.
    Learn(render::LearnArgs),
    /// Render with several methods until a time budget runs out; chart error against time
    /// and against density lookups.
    Converge(bench::ConvergeArgs),
    /// Compare an image with a reference: MSE, relMSE, mean squared z-score; an error map.
    Compare(tools::CompareArgs),
    /// Export a VDB grid as a dense Mitsuba 3 .vol grid (for cross-checks with Mitsuba).
    ExportVol {
        file: PathBuf,
        #[arg(long, default_value = "density")]
        grid: String,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Read a USD stage's volume, fields, transforms and camera and exit 0, or 1 on an error:
    /// run by nulltrack in a child process before it reads a stage (as check-vdb).
    #[command(hide = true)]
    CheckUsd { file: PathBuf },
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
    /// Write the scene format's reference (reference.md) and JSON Schema (scene.schema.json),
    /// generated from the spec types' docs and defaults.
    Schema {
        /// The directory they go to.
        #[arg(short, long, default_value = "docs")]
        output: PathBuf,
        /// Write nothing; fail if the files there are not what would be written.
        #[arg(long)]
        check: bool,
    },
    /// Benchmarks, printed with their baselines from the same run.
    Bench {
        #[command(subcommand)]
        what: bench::BenchWhat,
        /// Also write what it prints as a markdown file, with the command, commit, machine
        /// and date (docs/bench/NAME.md is what docs/measurements.md links).
        #[arg(long, global = true, value_name = "FILE")]
        report: Option<PathBuf>,
    },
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

/// From here on Ctrl-C stops after the pass in flight (it sets `INTERRUPTED`).
fn rendering() {
    RENDERING.store(true, Ordering::SeqCst);
}

/// A file check in the zygote's worker (`vdb::guard`): what `check-vdb` and `check-usd` run.
fn check_file(check: &str, file: &Path, grids: &[String]) -> Result<()> {
    match check {
        "check-vdb" => tools::check_vdb(file, grids),
        "check-usd" => nulltrack::scene::usd::check(file),
        _ => bail!("{}: no check named {check}", file.display()),
    }
}

pub fn run(cli: Cli) -> Result<()> {
    if !matches!(
        cli.command,
        Command::CheckVdb { .. } | Command::CheckUsd { .. }
    ) {
        // SAFETY: the program has started no thread (the Ctrl-C handler's starts below) and
        // has not run OpenVDB, TBB or USD yet; the zygote is forked before the checker is set.
        unsafe { nulltrack::vdb::fork_checker(check_file) };
        match std::env::current_exe() {
            Ok(exe) => nulltrack::vdb::check_files_with(exe, Vec::new()),
            Err(e) => bail!("cannot find this program's own file, to read VDB files safely: {e}"),
        }
    }
    let _ = ctrlc::set_handler(on_interrupt);
    match cli.command {
        Command::CheckVdb { file, grids } => tools::check_vdb(&file, &grids),
        Command::CheckUsd { file } => nulltrack::scene::usd::check(&file),
        Command::Info { file, json } => tools::info(&file, json),
        Command::Bake(args) => tools::bake(args),
        Command::Render(args) => render::render(args),
        Command::Merge(args) => render::merge(args),
        Command::Learn(args) => render::learn(args),
        Command::Converge(args) => bench::converge(args),
        Command::Compare(args) => tools::compare(args),
        Command::ExportVol { file, grid, output } => tools::export_vol(&file, &grid, &output),
        Command::Schema { output, check } => tools::schema(&output, check),
        Command::Bench { what, report } => bench::bench(what, report.as_deref()),
    }
}

/// Parses WxH.
fn parse_res(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or("expected WxH, e.g. 640x480")?;
    Ok([
        w.trim().parse().map_err(|_| "width is not a number")?,
        h.trim().parse().map_err(|_| "height is not a number")?,
    ])
}

/// A scene (a file, a bare VDB or a USD stage, as `render` takes it) with `--set` overrides
/// and, where given, a resolution.
fn load_scene(
    path: &std::path::Path,
    overrides: &[String],
    res: Option<[u32; 2]>,
) -> Result<nulltrack::scene::Scene> {
    let framing = nulltrack::scene::Framing::default();
    let (mut scene, _) = nulltrack::scene::Scene::open(path, &framing, overrides)?;
    if let Some(res) = res {
        scene.file.camera.resolution = res;
        scene.validate()?;
    }
    Ok(scene)
}
