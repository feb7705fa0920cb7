//! The file tools: `info`, `bake`, `compare`, `export-vol` and the hidden `check-vdb`.

use anyhow::Result;
use nulltrack::vdb::{Storage, VdbFile};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct BakeArgs {
    scene: PathBuf,
    /// Voxel size in scene units (default: the finest VDB input's voxel size, else 1/256
    /// of the medium's longest side).
    #[arg(long)]
    voxel_size: Option<f32>,
    /// The .vdb file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// How values are stored on disk: float, half or double.
    #[arg(long, default_value = "float")]
    storage: Storage,
}

#[derive(clap::Args)]
pub struct CompareArgs {
    image: PathBuf,
    reference: PathBuf,
    /// Write a heat map of the relative squared error here (PNG).
    #[arg(long)]
    heat_map: Option<PathBuf>,
    /// The relative squared error drawn white in the heat map.
    #[arg(long, default_value_t = 0.1)]
    heat_scale: f32,
}

pub fn check_vdb(file: &Path, grids: &[String]) -> Result<()> {
    VdbFile::check(file, (!grids.is_empty()).then_some(grids))
}

pub fn info(file: &Path, json: bool) -> Result<()> {
    let info = VdbFile::open(file)?.info()?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&nulltrack::vdb::info::json(&info))?
        );
    } else {
        print!("{}", nulltrack::vdb::info::table(&info));
    }
    Ok(())
}

pub fn bake(args: BakeArgs) -> Result<()> {
    let scene = super::load_scene(&args.scene, &[], None)?;
    nulltrack::files::refuse_overwriting_inputs([args.output.as_path()], &scene.inputs())?;
    let field = scene.field_at(nulltrack::vdb::Precision::Full)?;
    let h = args.voxel_size.unwrap_or(field.bake_voxel());
    let r = nulltrack::field::bake::bake(&field, h, &args.output, args.storage)?;
    println!(
        "baked {} at voxel size {}: {} active voxels in {} leaves ({} of {} blocks skipped by range), {:.3} s",
        args.output.display(),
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

pub fn compare(args: CompareArgs) -> Result<()> {
    use nulltrack::files::image::RgbImage;
    let (a, b) = (
        RgbImage::read_exr(&args.image)?,
        RgbImage::read_exr(&args.reference)?,
    );
    let e = nulltrack::measure::compare::image_error(&a, &b)?;
    print!("MSE {:.6e}  relMSE {:.6e}", e.mse, e.rel_mse);
    match e.mean_z2 {
        Some(z2) => {
            println!("  mean z^2 {z2:.3} (about 1 when the images agree within their noise)")
        }
        None => println!("  (no variance channels: no z-score)"),
    }
    if let Some(path) = args.heat_map {
        nulltrack::measure::compare::heat_map(&a, &b, args.heat_scale).write_png(&path, 0.0)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

pub fn export_vol(file: &Path, grid: &str, output: &Path) -> Result<()> {
    let e = nulltrack::vdb::export::export_vol(file, grid, output)?;
    println!(
        "{}: {}x{}x{} voxels filling the box {} .. {}",
        output.display(),
        e.resolution.x,
        e.resolution.y,
        e.resolution.z,
        e.world_min,
        e.world_max
    );
    Ok(())
}

/// `schema`: the scene reference and JSON Schema written into `dir`, or checked there.
pub fn schema(dir: &Path, check: bool) -> Result<()> {
    use nulltrack::scene::reference;
    if !check {
        reference::write(dir)?;
        println!(
            "wrote {} and {}",
            dir.join(reference::REFERENCE).display(),
            dir.join(reference::SCHEMA).display()
        );
        return Ok(());
    }
    let stale = reference::stale(dir);
    anyhow::ensure!(
        stale.is_empty(),
        "{} not what the spec types make: run `nulltrack schema -o {}`",
        stale.join(" and "),
        dir.display()
    );
    Ok(())
}
