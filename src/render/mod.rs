//! The render: passes of `pass_spp` samples per pixel over the whole image, in parallel by
//! rows, each pixel's samples drawn from a generator seeded by (seed, pass, pixel), so the
//! image is the same for any number of threads. After each pass the film holds the average of
//! all passes so far (equal weights); images are written every few passes and at the end.
//!
//! [`Renderer::pass`] is the one pass driver: it renders the next pass, lets the majorant
//! learn (the only place it changes) and times both. Everything that renders — `render`,
//! `converge` and its references, `bench`, the tests — calls it.

pub mod film;
pub mod integrator;

use crate::camera::Camera;
use crate::light::{Environment, Sun};
use crate::majorant::{Majorant, PassUpdate};
use crate::medium::Medium;
use crate::render::film::Film;
use crate::render::integrator::{Integrator, PathStats};
use crate::rng::Rng;
use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Everything a pass needs, built from a scene.
pub struct Renderer {
    pub camera: Camera,
    pub medium: Medium,
    pub majorant: Majorant,
    pub sun: Option<Sun>,
    pub environment: Option<Environment>,
    pub max_depth: u32,
    pub estimator: crate::tracking::Estimator,
    pub transmittance: crate::tracking::Transmittance,
    pub seed: u64,
    film: Film,
    /// The number of the next pass (0-based): the passes before it are done, or belong to
    /// another partial render.
    passes_done: u32,
    /// The first pass this film holds (0-based).
    first_pass: u32,
    /// Where to stop (0-based, exclusive), short of the render's last pass.
    end_pass: Option<u32>,
    /// The majorant stays as it started for every pass (a range of passes: see `partial`);
    /// what the passes observe is learned once, at the end.
    frozen: bool,
    /// What partials of this render share (`partial::keys`).
    keys: Vec<(String, String)>,
    /// Where the learned majorant is written after the render (`render.majorant.save`).
    save_majorant: Option<PathBuf>,
}

/// Per-pass report.
#[derive(Clone, Debug)]
pub struct PassReport {
    pub pass: u32,
    pub spp_total: u32,
    pub seconds: f64,
    pub stats: PathStats,
    pub update: PassUpdate,
}

impl PassReport {
    pub fn summary(&self, passes: u32) -> String {
        let paths = self.stats.paths.max(1) as f64;
        let mut s = format!(
            "pass {}/{passes}: {} spp, {:.2} s, {:.0} samples/s, per path: {:.2} lookups, {:.2} real, {:.2} null collisions",
            self.pass + 1,
            self.spp_total,
            self.seconds,
            self.stats.paths as f64 / self.seconds.max(1e-9),
            self.stats.lookups as f64 / paths,
            self.stats.real as f64 / paths,
            self.stats.null as f64 / paths
        );
        if self.stats.above > 0 || self.update.raised > 0 {
            s += &format!(
                ", {} lookups above the majorant, {} cells raised",
                self.stats.above, self.update.raised
            );
        }
        if let Some(b) = self.update.bounding {
            s += &format!(", {:.1}% of visited cells bounding", 100.0 * b);
        }
        if self.stats.non_finite > 0 {
            s += &format!(
                ", {} non-finite samples counted as 0",
                self.stats.non_finite
            );
        }
        if self.stats.bad_values > 0 {
            s += &format!(
                ", {} negative/NaN/inf densities read as 0",
                self.stats.bad_values
            );
        }
        s
    }
}

impl Renderer {
    pub fn new(scene: &Scene) -> Result<Renderer> {
        let f = &scene.file;
        let camera = Camera::new(&f.camera)?;
        let in_scene = || format!("scene {}", scene.path.display());
        let medium = scene.medium()?;
        let majorant = Majorant::new(&f.render.majorant, &medium).with_context(in_scene)?;
        let r = &f.render;
        Ok(Renderer {
            medium,
            majorant,
            sun: f.sun.as_ref().map(Sun::new).transpose()?,
            environment: f
                .environment
                .as_ref()
                .map(|e| Environment::new(e, &scene.base))
                .transpose()?,
            max_depth: r.max_depth,
            estimator: r.estimator,
            transmittance: r.transmittance,
            seed: r.seed,
            film: Film::new(camera.width, camera.height),
            passes_done: 0,
            first_pass: 0,
            end_pass: None,
            frozen: false,
            keys: crate::job::partial::keys(scene)?,
            save_majorant: r.majorant.save.as_ref().map(|p| scene.base.join(p)),
            camera,
        })
    }

    /// The average of the passes so far.
    pub fn film(&self) -> &Film {
        &self.film
    }

    pub fn passes_done(&self) -> u32 {
        self.passes_done
    }

    /// Renders only passes `first..=last` (1-based) of the whole render, with the majorant
    /// frozen as it starts (see `partial`).
    pub fn only_passes(&mut self, first: u32, last: u32) -> Result<()> {
        if first < 1 || last < first {
            bail!("--passes {first}..{last}: expected A..B with 1 <= A <= B");
        }
        (self.first_pass, self.passes_done) = (first - 1, first - 1);
        (self.end_pass, self.frozen) = (Some(last), true);
        Ok(())
    }

    /// Continues the render a partial (`what`) holds: its film and passes (which must be the
    /// first ones), and a learning majorant's state after them.
    pub fn resume(&mut self, partial: crate::job::partial::Partial, what: &str) -> Result<()> {
        crate::job::partial::check_same_render(&self.keys, self.frozen, &partial, what)?;
        let [(1, last)] = partial.passes[..] else {
            bail!(
                "{what}: holds passes {:?}; a render resumes from passes 1..N without gaps",
                partial.passes
            );
        };
        if partial.film.pixels.len() != self.film.pixels.len() {
            bail!("{what}: its image size differs from the scene's");
        }
        if !self.frozen
            && let Some(m) = &partial.majorant
        {
            self.majorant.load_bytes(m, what)?;
        }
        (self.film, self.passes_done, self.first_pass) = (partial.film, last, 0);
        Ok(())
    }

    /// Learns what a frozen render's passes observed (nothing to do for a learning one).
    pub fn finish_learning(&mut self) {
        if self.frozen {
            self.majorant.end_pass();
        }
    }

    /// The film so far as a partial render.
    pub fn partial(&self) -> crate::job::partial::Partial {
        crate::job::partial::Partial {
            keys: self.keys.clone(),
            passes: (self.passes_done > self.first_pass)
                .then_some((self.first_pass + 1, self.passes_done))
                .into_iter()
                .collect(),
            frozen: self.frozen,
            film: self.film.clone(),
            majorant: Some(self.majorant.to_bytes()),
        }
    }

    /// Renders the next pass, of `spp` samples per pixel, into the film; then the majorant
    /// learns from it.
    pub fn pass(&mut self, spp: u32) -> PassReport {
        let start = Instant::now();
        let mut film = std::mem::take(&mut self.film);
        let stats = self.render_pass(&mut film, self.passes_done, spp);
        self.film = film;
        // Between passes: the learned majorant changes here only.
        let update = if self.frozen {
            PassUpdate::default()
        } else {
            self.majorant.end_pass()
        };
        let report = PassReport {
            pass: self.passes_done,
            spp_total: self.film.samples_per_pixel(),
            seconds: start.elapsed().as_secs_f64(),
            stats,
            update,
        };
        self.passes_done += 1;
        report
    }

    /// Renders `spp` samples per pixel in passes of `pass_spp` (the last one shrunk to what
    /// remains), from the next pass to the last (or the range's end), reporting each pass
    /// through `on_pass`; stops after the pass in flight when `cancel` is set. Returns
    /// whether it was cancelled.
    pub fn render(
        &mut self,
        spp: u32,
        pass_spp: u32,
        cancel: &AtomicBool,
        mut on_pass: impl FnMut(&Renderer, &PassReport, u32) -> Result<()>,
    ) -> Result<bool> {
        let pass_spp = pass_spp.clamp(1, spp.max(1));
        let passes = spp.div_ceil(pass_spp);
        let end = self.end_pass.map_or(passes, |e| e.min(passes));
        while self.passes_done < end {
            let pass = self.passes_done;
            let report = self.pass(pass_spp.min(spp - pass * pass_spp));
            on_pass(self, &report, passes)?;
            if cancel.load(Ordering::SeqCst) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Writes the learned majorant where the scene asks (`render.majorant.save`).
    pub fn save_majorant(&self) -> Result<Option<&Path>> {
        let Some(path) = &self.save_majorant else {
            return Ok(None);
        };
        self.majorant.save(path)?;
        Ok(Some(path))
    }

    fn integrator(&self) -> Integrator<'_> {
        Integrator {
            medium: &self.medium,
            majorant: &self.majorant,
            sun: self.sun.as_ref(),
            environment: self.environment.as_ref(),
            max_depth: self.max_depth,
            estimator: self.estimator,
            transmittance: self.transmittance,
        }
    }

    /// Adds `spp` samples per pixel to `film`, as pass number `pass`.
    fn render_pass(&self, film: &mut Film, pass: u32, spp: u32) -> PathStats {
        let integrator = self.integrator();
        let cam = &self.camera;
        let width = cam.width as usize;
        let seed = self.seed.wrapping_mul(0x9e3779b97f4a7c15) ^ pass as u64;
        film.pixels
            .par_chunks_mut(width)
            .enumerate()
            .map_init(
                || integrator.context(),
                |ctx, (y, row)| {
                    for (x, pixel) in row.iter_mut().enumerate() {
                        let mut rng = Rng::new(seed, (y * width + x) as u64);
                        for _ in 0..spp {
                            let d = cam.ray_dir(x as u32, y as u32, rng.next_f32(), rng.next_f32());
                            let l = integrator.radiance(ctx, &mut rng, cam.eye, d);
                            // An exploding estimator (unclamped weights) must not poison the
                            // image: a non-finite sample counts as 0, and is reported.
                            if l.is_finite() {
                                pixel.add(l);
                            } else {
                                ctx.stats.non_finite += 1;
                                pixel.add(glam::Vec3::ZERO);
                            }
                        }
                    }
                    ctx.take_stats()
                },
            )
            .reduce(PathStats::default, |mut a, b| {
                a += b;
                a
            })
    }
}

/// Where a render writes: the EXR, its PNG preview, the per-pass statistics.
#[derive(Clone, Debug)]
pub struct Output {
    pub exr: PathBuf,
    pub png: Option<PathBuf>,
    /// PNG exposure, in stops.
    pub exposure: f32,
    /// Write the images every this many passes, not only at the end.
    pub write_every: Option<u32>,
    /// Per-pass statistics as CSV.
    pub stats_csv: Option<PathBuf>,
}

impl Output {
    /// The output policy: the EXR is `exr` if given, else `render.output` (relative to the
    /// scene file), else the scene's name with `.exr`; the PNG preview sits beside it, with
    /// the EXR's name and `.png`. An EXR named `.png` would be overwritten by its preview: it
    /// is refused.
    pub fn for_scene(scene: &Scene, exr: Option<&Path>, png: bool) -> Result<Output> {
        let exr = exr.map_or_else(|| scene.output_path(), Path::to_path_buf);
        if exr
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
        {
            anyhow::bail!(
                "the output {} is the image itself, an EXR: name it .exr (the PNG preview is written beside it)",
                exr.display()
            );
        }
        Ok(Output {
            png: png.then(|| exr.with_extension("png")),
            exr,
            exposure: 0.0,
            write_every: None,
            stats_csv: None,
        })
    }

    /// Fails now, not after the render, if an output cannot be written: each must be a
    /// regular file or not exist, in a directory that can be written.
    pub fn check_writable(&self) -> Result<()> {
        for path in [Some(&self.exr), self.png.as_ref(), self.stats_csv.as_ref()]
            .into_iter()
            .flatten()
        {
            crate::files::atomic::check_target(path)?;
        }
        let probe = crate::files::atomic::temp_path(&self.exr);
        std::fs::write(&probe, b"")
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.exr.display()))?;
        let _ = std::fs::remove_file(probe);
        Ok(())
    }

    fn write_images(&self, renderer: &Renderer, attributes: &[(String, String)]) -> Result<()> {
        let image = renderer.partial().image(attributes);
        image.write_exr(&self.exr)?;
        if let Some(png) = &self.png {
            image.write_png(png, self.exposure)?;
        }
        Ok(())
    }
}

pub struct RenderOutcome {
    pub passes: Vec<PassReport>,
    pub interrupted: bool,
    /// Where the learned majorant was written, if the scene asked.
    pub majorant_saved: Option<PathBuf>,
}

/// A scene's render (its passes from the next to the last, or the range asked for): images
/// written as `output` asks and always at the end (after the pass in flight when `cancel` is
/// set), each a partial render (`partial`), statistics after every pass, the learned
/// majorant saved at the end. `on_pass` hears of each pass.
pub fn run(
    scene: &Scene,
    renderer: &mut Renderer,
    output: &Output,
    cancel: &AtomicBool,
    mut on_pass: impl FnMut(&PassReport, u32),
) -> Result<RenderOutcome> {
    let r = &scene.file.render;
    let attributes = vec![
        ("nulltrack.scene".to_string(), scene.to_toml()?),
        (
            "nulltrack.majorant".to_string(),
            renderer.majorant.label.clone(),
        ),
    ];
    let mut reports = Vec::new();
    let interrupted =
        renderer.render(r.spp, r.pass_spp(), cancel, |renderer, report, passes| {
            on_pass(report, passes);
            reports.push(report.clone());
            let done = renderer.passes_done();
            let last = done == passes || cancel.load(Ordering::SeqCst);
            if !last && output.write_every.is_some_and(|n| n > 0 && done % n == 0) {
                output.write_images(renderer, &attributes)?;
            }
            if let Some(csv) = &output.stats_csv {
                write_stats_csv(csv, &reports)?;
            }
            Ok(())
        })?;
    renderer.finish_learning();
    output.write_images(renderer, &attributes)?;
    let majorant_saved = renderer.save_majorant()?.map(Path::to_path_buf);
    Ok(RenderOutcome {
        passes: reports,
        interrupted,
        majorant_saved,
    })
}

/// One CSV row per pass: time, cost per path, how much the majorant still had to learn.
pub fn write_stats_csv(path: &std::path::Path, reports: &[PassReport]) -> Result<()> {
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
