//! The render: passes of `pass_spp` samples per pixel over the whole image, in parallel by
//! rows, each pixel's samples drawn from a generator seeded by (seed, pass, pixel), so the
//! image is the same for any number of threads. After each pass the film holds the average of
//! all passes so far (equal weights); images are written every few passes and at the end.

use crate::camera::Camera;
use crate::film::Film;
use crate::image::RgbImage;
use crate::integrator::{Integrator, PathStats};
use crate::light::{Environment, Sun};
use crate::majorant::{Majorant, PassUpdate};
use crate::medium::Medium;
use crate::rng::Rng;
use crate::scene::Scene;
use anyhow::Result;
use rayon::prelude::*;
use std::path::PathBuf;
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
    pub seed: u64,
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
        let medium = Medium::new(&f.medium, scene.field()?)?;
        let majorant = Majorant::new(&f.render.majorant, f.render.estimator, &medium)?;
        let r = &f.render;
        Ok(Renderer {
            camera,
            medium,
            majorant,
            sun: f.sun.as_ref().map(Sun::new).transpose()?,
            environment: f.environment.as_ref().map(Environment::new).transpose()?,
            max_depth: r.max_depth,
            seed: r.seed,
        })
    }

    fn integrator(&self) -> Integrator<'_> {
        Integrator {
            medium: &self.medium,
            majorant: &self.majorant,
            sun: self.sun.as_ref(),
            environment: self.environment.as_ref(),
            max_depth: self.max_depth,
        }
    }

    /// Adds `spp` samples per pixel to the film, as pass number `pass`.
    pub fn render_pass(&self, film: &mut Film, pass: u32, spp: u32) -> PathStats {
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

/// How a render runs and where it writes.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub spp: u32,
    pub pass_spp: u32,
    pub exr: PathBuf,
    pub png: Option<PathBuf>,
    pub exposure: f32,
    pub write_every: Option<u32>,
    /// The effective settings, stored in the EXR header.
    pub attributes: Vec<(String, String)>,
    /// Per-pass statistics as CSV.
    pub stats_csv: Option<PathBuf>,
}

/// Set by Ctrl-C: the pass in flight finishes, the image is written, the render stops.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

pub struct RenderOutcome {
    pub film: Film,
    pub passes: Vec<PassReport>,
    pub interrupted: bool,
}

fn write_images(film: &Film, opts: &RenderOptions, passes_done: u32) -> Result<()> {
    let mut attributes = opts.attributes.clone();
    attributes.push(("nulltrack.passes".into(), passes_done.to_string()));
    attributes.push(("nulltrack.spp".into(), film.samples_per_pixel().to_string()));
    let image = RgbImage {
        width: film.width as usize,
        height: film.height as usize,
        rgb: film.mean(),
        variance: Some(film.variance()),
        samples: Some(film.pixels.iter().map(|p| p.count as f32).collect()),
        attributes,
    };
    image.write_exr(&opts.exr)?;
    if let Some(png) = &opts.png {
        image.write_png(png, opts.exposure)?;
    }
    Ok(())
}

/// Renders pass after pass, reporting each through `on_pass`, writing images as asked.
pub fn run(
    renderer: &mut Renderer,
    opts: &RenderOptions,
    mut on_pass: impl FnMut(&PassReport, u32),
) -> Result<RenderOutcome> {
    let passes = opts.spp.div_ceil(opts.pass_spp);
    let mut film = Film::new(renderer.camera.width, renderer.camera.height);
    let mut reports = Vec::new();
    let mut interrupted = false;
    for pass in 0..passes {
        let spp = opts.pass_spp.min(opts.spp - pass * opts.pass_spp);
        let start = Instant::now();
        let stats = renderer.render_pass(&mut film, pass, spp);
        // Between passes: the learned majorant changes here only.
        let update = renderer.majorant.end_pass();
        let report = PassReport {
            pass,
            spp_total: film.samples_per_pixel(),
            seconds: start.elapsed().as_secs_f64(),
            stats,
            update,
        };
        on_pass(&report, passes);
        reports.push(report);
        interrupted = INTERRUPTED.load(Ordering::SeqCst);
        let last = pass + 1 == passes || interrupted;
        if last || opts.write_every.is_some_and(|n| (pass + 1) % n == 0) {
            write_images(&film, opts, pass + 1)?;
        }
        if let Some(csv) = &opts.stats_csv {
            write_stats_csv(csv, &reports)?;
        }
        if interrupted {
            break;
        }
    }
    Ok(RenderOutcome {
        film,
        passes: reports,
        interrupted,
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
    crate::output::write_atomic(path, |tmp| Ok(std::fs::write(tmp, text)?))
}
