//! Where a job writes: the EXR (the image a compositor reads), the partial render beside it
//! (`NAME.partial.exr`: the exact sums `merge` and `--resume` take, see `partial`), its PNG
//! preview and the per-pass statistics, checked before anything renders.

use crate::render::PassReport;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// What a job asks of its outputs, before they are named for a scene or a frame.
#[derive(Clone, Debug)]
pub struct OutputSpec {
    /// Write the images at all (false: nothing is written, the caller keeps
    /// [`super::Rendered::image`], as a script does; the other fields but `display` are unused).
    pub write: bool,
    /// The EXR (default: `render.output`, or the scene's name with `.exr`; a range of
    /// passes tagged with them, a frame of a sequence numbered).
    pub exr: Option<PathBuf>,
    /// Write a PNG preview beside the EXR.
    pub png: bool,
    /// The PNG's exposure, in stops.
    pub exposure: f32,
    /// Write the images every this many passes, not only at the end.
    pub write_every: Option<u32>,
    /// Per-pass statistics as CSV.
    pub stats_csv: Option<PathBuf>,
    /// Write the partial render (the exact sums `merge` and `--resume` take) beside the EXR.
    pub partial: bool,
    /// Stream each pass to the viewer at this `HOST:PORT` (tev; see `display`).
    pub display: Option<String>,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            write: true,
            exr: None,
            png: true,
            exposure: 0.0,
            write_every: None,
            stats_csv: None,
            partial: true,
            display: None,
        }
    }
}

/// Where a render writes.
#[derive(Clone, Debug)]
pub struct Output {
    pub exr: PathBuf,
    /// The partial render beside the image (none for a final frame: `--no-partial`).
    pub partial: Option<PathBuf>,
    pub png: Option<PathBuf>,
    pub exposure: f32,
    pub write_every: Option<u32>,
    pub stats_csv: Option<PathBuf>,
}

impl Output {
    /// The outputs for `exr` (the PNG preview beside it, with its name and `.png`): fails
    /// now, not after the render, if one cannot be written. An EXR named `.png` would be
    /// overwritten by its preview: it is refused.
    pub fn new(spec: &OutputSpec, exr: PathBuf) -> Result<Output> {
        if exr
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            bail!(
                "the output {} is the image itself, an EXR: name it .exr (the PNG preview is written beside it)",
                exr.display()
            );
        }
        let out = Output {
            png: spec.png.then(|| exr.with_extension("png")),
            partial: spec.partial.then(|| super::partial::beside(&exr)),
            exr,
            exposure: spec.exposure,
            write_every: spec.write_every,
            stats_csv: spec.stats_csv.clone(),
        };
        out.check_writable()?;
        Ok(out)
    }

    /// Each output must be a regular file or not exist, in a directory that can be written.
    fn check_writable(&self) -> Result<()> {
        let outputs = [&self.png, &self.stats_csv, &self.partial];
        for path in std::iter::once(&self.exr).chain(outputs.into_iter().flatten()) {
            crate::files::atomic::check_target(path)?;
        }
        let probe = crate::files::atomic::temp_path(&self.exr);
        std::fs::write(&probe, b"")
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.exr.display()))?;
        let _ = std::fs::remove_file(probe);
        Ok(())
    }

    /// Writes a partial render's images: the partial beside the image first (where there is
    /// one), then the image, without the partial's sums and attributes (a compositor lists
    /// every channel), naming the partial in its header; and the preview.
    pub fn write_images(&self, image: &crate::files::image::RgbImage) -> Result<()> {
        let mut clean = image.clone();
        clean.words.clear();
        clean
            .attributes
            .retain(|(k, _)| !k.starts_with(super::partial::ATTRIBUTES));
        if let Some(partial) = &self.partial {
            image.write_exr(partial)?;
            let name = partial
                .file_name()
                .map(|n| n.to_string_lossy().into_owned());
            clean
                .attributes
                .push((super::partial::BESIDE.into(), name.unwrap_or_default()));
        }
        clean.write_exr(&self.exr)?;
        if let Some(png) = &self.png {
            image.write_png(png, self.exposure)?;
        }
        Ok(())
    }
}

/// One CSV row per pass: time, cost per path, how much the majorant still had to learn.
pub fn write_stats_csv(path: &Path, reports: &[PassReport]) -> Result<()> {
    let mut text = String::from(
        "pass,spp,seconds,paths,lookups_per_path,learning_lookups_per_path,real_per_path,null_per_path,null_fraction,lookups_above_majorant,cells_visited,cells_raised,visited_cells_bounding\n",
    );
    for r in reports {
        let s = &r.stats;
        let paths = s.paths.max(1) as f64;
        let bounding = r
            .update
            .bounding
            .map(|b| format!("{b:.6}"))
            .unwrap_or_default();
        text += &format!(
            "{},{},{:.6},{},{:.4},{:.4},{:.4},{:.4},{:.6},{},{},{},{bounding}\n",
            r.pass + 1,
            r.spp_total,
            r.seconds,
            s.paths,
            s.lookups as f64 / paths,
            s.learning as f64 / paths,
            s.real as f64 / paths,
            s.null as f64 / paths,
            s.null as f64 / (s.real + s.null).max(1) as f64,
            s.above,
            r.update.visited,
            r.update.raised
        );
    }
    crate::files::atomic::write_atomic(path, |tmp| Ok(std::fs::write(tmp, text)?))
}
