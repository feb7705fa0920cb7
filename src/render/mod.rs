//! The render: passes of `pass_spp` samples per pixel over the whole image, in parallel by
//! bands of rows (each in tiles), each sample's numbers drawn as seeded by (seed, pixel,
//! sample index: `rng`), so the image is the same for any number of threads, and a sample
//! the same in whichever pass draws it (`Renderer::continue_from`). After each pass
//! the film holds the average of all passes so far (equal weights).
//!
//! [`Renderer::pass`] is the one pass driver: it renders the next pass, lets the majorant
//! learn (the only place it changes) and times both. Everything that renders — a job,
//! `converge` and its references, `bench`, the tests — calls it.

pub mod integrator;

use crate::camera::Camera;
use crate::film::Film;
use crate::film::layers::{Layers, Sample};
use crate::light::volume::VolumeLight;
use crate::light::{Environment, Sun};
use crate::majorant::{Majorant, PassUpdate};
use crate::medium::Medium;
use crate::medium::emission::Sampling;
use crate::render::integrator::{Integrator, PathStats};
use crate::rng::{Rng, Sampler};
use crate::scene::Scene;
use crate::shutter::Shutter;
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The largest sample a film takes (its square stays within f32, and with it the variance
/// a partial holds); larger ones come only from an exploding estimator and count as 0.
pub const MAX_SAMPLE: f32 = 1e18;

/// Films larger than this are refused before they are allocated.
const MAX_FILM_BYTES: u64 = 1 << 34;

/// The stream of the shutter's per-pixel offsets (apart from every path's).
const TIME: u64 = 0x7469_6d65;

/// A pass renders bands of up to this many rows, each thread one band at a time, a band in
/// tiles of this many columns: neighbouring paths read the same leaves while they are in
/// the cache. Bands are thinner where the image has fewer than 16 of them a thread, so that
/// many threads still share the work evenly. Each band is a task of its own: left to
/// itself, rayon hands each thread a run of bands by count, and a thread whose run is mostly
/// sky waits while the other renders the plume (on the shipped smoke at 256x256, one of two
/// threads sat idle for a quarter of the render). Every pixel's samples come from its own
/// stream, so the image is the same in any order.
const TILE: usize = 8;

/// Everything a pass needs, built from a scene, and the film the passes fill: the pass
/// driver. Which passes a render runs, what it resumes from and where it writes are the
/// job's (`crate::job`).
pub struct Renderer {
    pub camera: Camera,
    pub medium: Medium,
    pub majorant: Majorant,
    pub sun: Option<Sun>,
    pub environment: Option<Environment>,
    /// The medium's emission as a light (`emission.sampling = "light"`).
    pub volume_light: Option<VolumeLight>,
    pub max_depth: u32,
    pub estimator: crate::tracking::Estimator,
    pub transmittance: crate::tracking::Transmittance,
    pub interpolation: crate::medium::Interpolation,
    pub seed: u64,
    /// How samples draw their numbers (`render.sampler`).
    pub sampler: Sampler,
    /// The shutter, where something moves (the medium or the camera): samples then take
    /// times in it (see `camera`).
    pub shutter: Option<Shutter>,
    /// Whether the environment seen directly stays out of the beauty (`film.transparent`).
    pub transparent: bool,
    /// Samples per pixel per pass as the scene sets them: a range of passes starting at pass
    /// `k` starts at sample `k * pass_spp` of each pixel, as a whole render's passes do.
    pass_spp: u32,
    /// Samples per pixel of the passes before the next one: the next sample's number within
    /// its pixel (what its time is drawn from).
    samples_done: u32,
    film: Film,
    /// The number of the next pass (0-based): the passes before it are done, or belong to
    /// another partial render.
    passes_done: u32,
    /// The majorant stays as it started for every pass (a range of passes: see
    /// `job::partial`); what the passes observe is learned once, by `finish_learning`.
    frozen: bool,
    /// Passes rendered while frozen (what `finish_learning` learns from).
    passes_frozen: u32,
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
        // A grid to start from is named relative to the scene file, as its other paths are.
        let mut spec = f.render.majorant.clone();
        spec.load = spec.load.map(|p| scene.base.join(p));
        let majorant = Majorant::new(&spec, &medium).with_context(in_scene)?;
        let r = &f.render;
        let volume_light = match &medium.emission {
            Some(e) if e.sampling == Sampling::Light => {
                VolumeLight::new(&medium).with_context(in_scene)?
            }
            _ => None,
        };
        let shutter = (medium.motion.is_some() || camera.moves()).then(|| f.camera.shutter());
        let layers = Layers::from_names(&f.film.layers)?;
        // A pixel's beauty sums and count, and 8 bytes a layer sum.
        let film_bytes =
            (camera.width as u64 * camera.height as u64) * (56 + 8 * layers.sums() as u64);
        if film_bytes > MAX_FILM_BYTES {
            bail!(
                "scene {}: a film of {}x{} pixels with the layers {} needs {:.1} GiB, more than \
                 16 GiB: lower camera.resolution or drop some of film.layers",
                scene.path.display(),
                camera.width,
                camera.height,
                layers.names().join(", "),
                film_bytes as f64 / (1u64 << 30) as f64
            );
        }
        Ok(Renderer {
            volume_light,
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
            interpolation: r.interpolation,
            seed: r.seed,
            sampler: r.sampler,
            shutter,
            pass_spp: r.pass_spp(),
            samples_done: 0,
            transparent: f.film.transparent,
            film: Film::with_layers(camera.width, camera.height, layers),
            passes_done: 0,
            frozen: false,
            passes_frozen: 0,
            camera,
        })
    }

    /// What moves over the shutter `s`, in a sentence: the medium (how far at most, per
    /// axis, and how many points its velocity was resampled at) and the camera.
    pub fn motion_summary(&self, s: &Shutter) -> String {
        let mut line = format!(
            "motion blur: shutter {} .. {} frames at {} fps",
            s.open, s.close, s.fps
        );
        if let Some(m) = &self.medium.motion {
            line += &format!(
                "; the medium moves up to ({:.3}, {:.3}, {:.3}) scene units per axis (velocity at {} points)",
                m.reach.x, m.reach.y, m.reach.z, m.points
            );
        }
        if self.camera.moves() {
            line += "; the camera moves";
        }
        line
    }

    /// Whether tracking's lookups read one voxel: stochastic interpolation asked for, under
    /// a majorant that bounds every voxel, and no emission as a coefficient (it emits where
    /// the density read is not 0: a function of the lookup that is not linear).
    pub fn one_tap(&self) -> bool {
        let coefficient = self
            .medium
            .emission
            .as_ref()
            .is_some_and(|e| e.convention == crate::medium::emission::Convention::Coefficient);
        self.interpolation == crate::medium::Interpolation::Stochastic
            && self.majorant.bounds_voxels
            && !coefficient
    }

    /// The average of the passes so far.
    pub fn film(&self) -> &Film {
        &self.film
    }

    /// The number of the next pass (0-based).
    pub fn passes_done(&self) -> u32 {
        self.passes_done
    }

    pub fn frozen(&self) -> bool {
        self.frozen
    }

    /// From now on the majorant stays as it is during the passes (see `finish_learning`).
    pub fn freeze(&mut self) {
        self.frozen = true;
    }

    /// Continues after `passes` passes whose sums `film` holds (an empty film for a range
    /// that starts later).
    pub fn continue_from(&mut self, film: Film, passes: u32) -> Result<()> {
        if film.layers != self.film.layers {
            bail!(
                "a film of the layers {} cannot continue a render of the layers {}",
                film.layers.names().join(", "),
                self.film.layers.names().join(", ")
            );
        }
        if film.pixels.len() != self.film.pixels.len() {
            bail!(
                "a film of {}x{} pixels cannot continue a render of {}x{}",
                film.width,
                film.height,
                self.film.width,
                self.film.height
            );
        }
        (self.film, self.passes_done) = (film, passes);
        self.samples_done = passes.saturating_mul(self.pass_spp);
        Ok(())
    }

    /// Learns what a frozen render's passes observed (nothing to do for a learning one).
    pub fn finish_learning(&mut self) {
        if self.frozen {
            self.majorant.end_pass(self.passes_done, self.passes_frozen);
        }
    }

    /// Renders the next pass, of `spp` samples per pixel, into the film; then the majorant
    /// learns from it.
    pub fn pass(&mut self, spp: u32) -> PassReport {
        let start = Instant::now();
        let mut film = std::mem::take(&mut self.film);
        let stats = self.render_pass(&mut film, spp);
        self.film = film;
        self.samples_done = self.samples_done.saturating_add(spp);
        // Between passes: the learned majorant changes here only.
        let update = if self.frozen {
            PassUpdate::default()
        } else {
            self.majorant.end_pass(self.passes_done + 1, 1)
        };
        self.passes_frozen += self.frozen as u32;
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
    /// remains), from the next pass up to pass `end` (1-based, inclusive; `None`: the last),
    /// reporting each pass through `on_pass`; stops after the pass in flight when `cancel` is
    /// set. Returns whether it was cancelled.
    pub fn render(
        &mut self,
        spp: u32,
        pass_spp: u32,
        end: Option<u32>,
        cancel: &AtomicBool,
        mut on_pass: impl FnMut(&Renderer, &PassReport, u32) -> Result<()>,
    ) -> Result<bool> {
        let pass_spp = pass_spp.clamp(1, spp.max(1));
        let passes = spp.div_ceil(pass_spp);
        let end = end.map_or(passes, |e| e.min(passes));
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

    fn integrator(&self) -> Integrator<'_> {
        Integrator {
            medium: &self.medium,
            majorant: &self.majorant,
            sun: self.sun.as_ref(),
            environment: self.environment.as_ref(),
            volume_light: self.volume_light.as_ref(),
            max_depth: self.max_depth,
            estimator: self.estimator,
            transmittance: self.transmittance,
            one_tap: self.one_tap(),
        }
    }

    /// Adds the next `spp` samples per pixel to `film`.
    fn render_pass(&self, film: &mut Film, spp: u32) -> PathStats {
        let integrator = self.integrator();
        let cam = &self.camera;
        let width = cam.width as usize;
        let first_sample = self.samples_done;
        let layers = &film.layers;
        let k = layers.sums();
        let height = cam.height as usize;
        let band_rows = (height / (16 * rayon::current_num_threads())).clamp(1, TILE);
        film.pixels
            .par_chunks_mut(width * band_rows)
            .zip(film.sums.par_chunks_mut(width * band_rows * k))
            .enumerate()
            .with_max_len(1)
            .map_init(
                || integrator.context(),
                |ctx, (band, (pixels, band_sums))| {
                    let rows = pixels.len() / width;
                    let order = (0..width.div_ceil(TILE)).flat_map(|tx| {
                        (0..rows).flat_map(move |r| {
                            (tx * TILE..((tx + 1) * TILE).min(width)).map(move |x| (r, x))
                        })
                    });
                    for (r, x) in order {
                        let y = band * band_rows + r;
                        let i = r * width + x;
                        let (pixel, sums) = (&mut pixels[i], &mut band_sums[i * k..(i + 1) * k]);
                        let index = (y * width + x) as u64;
                        // The shutter's offset for this pixel, the same in every pass (read
                        // with independent numbers only: the sequence has a dimension for it).
                        let offset = self
                            .shutter
                            .map(|sh| (sh, Rng::new(self.seed ^ TIME, index).next_f32()));
                        for i in 0..spp {
                            let mut rng = Rng::for_sample(
                                self.seed,
                                index,
                                first_sample.wrapping_add(i),
                                self.sampler,
                            );
                            // The fraction of the shutter of this sample: the sequence's own
                            // dimension for it, or the pixel's rotated radical inverse.
                            let s = match offset {
                                Some((sh, o)) => {
                                    let s = rng.shutter().unwrap_or_else(|| {
                                        Shutter::fraction(first_sample.wrapping_add(i), o)
                                    });
                                    ctx.set_time(sh.time(s));
                                    s
                                }
                                None => 0.0,
                            };
                            let (u, v) = (rng.next_f32(), rng.next_f32());
                            let (o, d) = cam.ray(x as u32, y as u32, u, v, s);
                            let mut sample = integrator.radiance(ctx, &mut rng, o, d);
                            let mut l = sample.split.beauty(self.transparent);
                            // An exploding estimator (unclamped weights) must not poison the
                            // image: a non-finite sample, or one whose square would leave f32
                            // (the variance written), counts as 0 in every layer, and is
                            // reported.
                            if !sample.is_sane(l, MAX_SAMPLE) {
                                ctx.stats.non_finite += 1;
                                (l, sample) = (glam::Vec3::ZERO, Sample::default());
                            }
                            pixel.add(l);
                            layers.accumulate(&sample, sums);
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
