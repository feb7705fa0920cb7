//! A job: what one render runs, whether it is a whole render on one machine, a farm task
//! (a range of passes, or part K of N), a resumed render or a frame sequence. The command
//! line, a script and the tests build a [`Job`] from a scene and call [`Job::run`]; it
//! chooses the passes, resumes from a partial, warm-starts each frame's majorant from the
//! previous frame's, writes every image with a partial render beside it (`partial`) and
//! reports each pass. The pilot of a farm job is [`learn`]; [`merge_files`] joins the workers' partials.

pub mod display;
pub mod output;
pub mod partial;

use crate::files;
use crate::files::image::RgbImage;
use crate::render::{PassReport, Renderer};
use crate::scene::Scene;
use anyhow::{Result, bail};
use output::{Output, OutputSpec};
use partial::Partial;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Which of the render's passes a job renders.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Passes {
    /// From the first (or the resumed partial's next) to the last, learning between them.
    #[default]
    All,
    /// Passes `first..=last` (1-based), with the whole render's seeds and the majorant frozen
    /// as it starts (`partial`).
    Range { first: u32, last: u32 },
    /// The `k`-th of `n` contiguous shares of the passes: a farm's task `k` of `n`.
    Part { k: u32, n: u32 },
}

impl Passes {
    /// The 1-based inclusive range of a render of `total` passes (`None`: all of them).
    pub fn range(self, total: u32) -> Result<Option<(u32, u32)>> {
        let (first, last) = match self {
            Passes::All => return Ok(None),
            Passes::Range { first, last } => {
                if first < 1 || last < first {
                    bail!("--passes {first}..{last}: expected A..B with 1 <= A <= B");
                }
                if first > total {
                    bail!("--passes {first}..{last}: the render has only {total} passes");
                }
                (first, last)
            }
            Passes::Part { k, n } => {
                if !(1..=n).contains(&k) {
                    bail!("--part {k}/{n}: expected 1 <= K <= N");
                }
                // In u64: k * total overflows u32 for large parts.
                let share = |k: u32| (k as u64 * total as u64 / n as u64) as u32;
                let (first, last) = (share(k - 1) + 1, share(k));
                if last < first {
                    bail!("--part {k}/{n}: the render has only {total} passes, none for this part");
                }
                (first, last)
            }
        };
        Ok(Some((first, last)))
    }

    /// How an image of these passes is named beside the whole render's, if it is not named.
    fn tag(self) -> Option<String> {
        match self {
            Passes::All => None,
            Passes::Range { first, last } => Some(format!("passes-{first}-{last}")),
            Passes::Part { k, n } => Some(format!("part-{k}-of-{n}")),
        }
    }
}

/// A render to run.
#[derive(Clone, Debug)]
pub struct Job {
    pub scene: Scene,
    pub passes: Passes,
    /// A partial render of this scene to continue (its passes are kept).
    pub resume: Option<PathBuf>,
    /// Frames `first..=last` of a sequence, each into a numbered image, each frame's
    /// majorant starting from the previous frame's learned one.
    pub frames: Option<(u32, u32)>,
    pub output: OutputSpec,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
}

/// What a job tells as it runs.
pub enum Event<'a> {
    /// A frame (or the one image) starts: its renderer is built, `resumed` passes are kept.
    Start {
        frame: Option<u32>,
        renderer: &'a Renderer,
        resumed: u32,
        threads: usize,
    },
    /// A pass is done, of `passes` in the render.
    Pass { report: &'a PassReport, passes: u32 },
    /// A frame (or the one image) is written.
    Finished { rendered: &'a Rendered },
    /// Something the user should know, in a sentence (a viewer missing or gone).
    Note(&'a str),
}

/// One image a job renders: its frame, scene, outputs and where its majorant is saved.
struct Planned {
    frame: Option<u32>,
    scene: Scene,
    output: Option<Output>,
    save: Option<PathBuf>,
}

/// What a frame's render wrote.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// Where it was written (`None`: the job wrote nothing, `OutputSpec::write`).
    pub output: Option<Output>,
    /// The image as written, with the partial render's exact sums (`partial`): the last
    /// frame's only (a sequence's earlier frames are dropped once the next is done).
    pub image: Option<RgbImage>,
    /// The passes the image holds, 1-based inclusive ranges (a resumed render's included).
    pub held: Vec<(u32, u32)>,
    pub passes: Vec<PassReport>,
    pub spp: u32,
    pub majorant_seconds: f64,
    /// Where the learned majorant was written, if the scene asked (`render.majorant.save`).
    pub majorant_saved: Option<PathBuf>,
    /// Stopped by `cancel` after the pass in flight (the image holds the finished passes).
    pub interrupted: bool,
}

/// The most frames one job renders.
pub const MAX_FRAMES: u32 = 100_000;

/// The most worker threads a job takes.
pub const MAX_THREADS: usize = 1024;

impl Job {
    /// The whole render of `scene`, written where the scene says.
    pub fn new(scene: Scene) -> Job {
        Job {
            scene,
            passes: Passes::All,
            resume: None,
            frames: None,
            output: OutputSpec::default(),
            threads: None,
        }
    }

    /// Runs the job: each frame in turn (stopping after an interrupted one), its images
    /// written as `output` asks and always at the end. `cancel` stops it after the pass in
    /// flight.
    pub fn run(
        &self,
        cancel: &AtomicBool,
        mut on: impl FnMut(Event) + Send,
    ) -> Result<Vec<Rendered>> {
        if let Some(n) = self.threads.filter(|n| *n > MAX_THREADS) {
            bail!("--threads {n}: at most {MAX_THREADS}");
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(self.threads.unwrap_or(0))
            .build()?;
        // A range of passes goes beside the whole render's image, named by its passes.
        let exr = self.output.exr.clone().or_else(|| {
            let tag = self.passes.tag()?;
            Some(
                self.scene
                    .output_path()
                    .with_extension(format!("{tag}.exr")),
            )
        });
        // Every frame's scene and outputs, named and checked before anything renders.
        let frames: Vec<(Option<u32>, Scene, PathBuf)> = match self.frames {
            None => {
                let exr = exr.unwrap_or_else(|| self.scene.output_path());
                vec![(None, self.scene.clone(), exr)]
            }
            Some((first, last)) => {
                if first > last {
                    bail!("--frames {first}-{last}: expected A-B with A <= B");
                }
                if last - first >= MAX_FRAMES {
                    bail!("--frames {first}-{last}: at most {MAX_FRAMES} frames in one job");
                }
                (first..=last)
                    .map(|frame| {
                        let at = self.scene.at_frame(frame)?;
                        let base = exr.clone().unwrap_or_else(|| at.output_path());
                        let numbered = crate::scene::frame_path(&base, frame)?
                            .unwrap_or_else(|| base.with_extension(format!("{frame:04}.exr")));
                        Ok((Some(frame), at, numbered))
                    })
                    .collect::<Result<_>>()?
            }
        };
        let planned = frames
            .into_iter()
            .map(|(frame, scene, exr)| {
                let (output, save) = self.outputs(&scene, exr)?;
                Ok(Planned {
                    frame,
                    scene,
                    output,
                    save,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut done: Vec<Rendered> = Vec::new();
        let mut warm: Option<(String, Vec<u8>)> = None;
        for plan in planned {
            let prev = warm.as_ref().map(|(what, m)| (what.as_str(), m.as_slice()));
            let frame = plan.frame;
            let (r, learned) = pool.install(|| self.frame(plan, prev, cancel, &mut on))?;
            on(Event::Finished { rendered: &r });
            let interrupted = r.interrupted;
            if let Some(previous) = done.last_mut() {
                previous.image = None;
            }
            done.push(r);
            if interrupted {
                break;
            }
            warm = frame.map(|f| (format!("frame {f}"), learned));
        }
        Ok(done)
    }

    /// The outputs of `scene`'s render into `exr` and where its learned majorant goes,
    /// checked: writable, and none of them one of the render's inputs (a resume in place is
    /// allowed: the partial is read whole before the image that replaces it is written,
    /// atomically).
    fn outputs(&self, scene: &Scene, exr: PathBuf) -> Result<(Option<Output>, Option<PathBuf>)> {
        let save = scene
            .file
            .render
            .majorant
            .save
            .as_ref()
            .map(|p| scene.base.join(p));
        let mut inputs = scene.inputs();
        let output = match self.output.write {
            true => Some(Output::new(&self.output, exr)?),
            false => None,
        };
        if let Some(output) = &output {
            let written = std::iter::once(&output.exr).chain(&output.partial);
            files::refuse_overwriting_inputs(written.map(|p| p.as_path()), &inputs)?;
        }
        if let Some(p) = &self.resume {
            inputs.push((p.clone(), "--resume".into()));
        }
        let others = output
            .iter()
            .flat_map(|o| [o.png.as_ref(), o.stats_csv.as_ref()])
            .chain([save.as_ref()]);
        files::refuse_overwriting_inputs(others.flatten().map(|p| p.as_path()), &inputs)?;
        Ok((output, save))
    }

    /// Renders one planned image (a frame of a sequence: `warm` names the previous frame's
    /// learned majorant and holds it); returns what it wrote and the majorant it ends with.
    fn frame(
        &self,
        plan: Planned,
        warm: Option<(&str, &[u8])>,
        cancel: &AtomicBool,
        on: &mut (impl FnMut(Event) + Send),
    ) -> Result<(Rendered, Vec<u8>)> {
        let Planned {
            frame,
            scene,
            output,
            save,
        } = plan;
        let scene = &scene;
        let mut renderer = Renderer::new(scene)?;
        if output.as_ref().is_some_and(|o| o.partial.is_some()) {
            partial::check_readable(renderer.film())?;
        }
        if let Some((what, grid)) = warm {
            renderer.majorant.warm_start(grid, what)?;
        }
        let r = &scene.file.render;
        let range = self.passes.range(r.passes())?;
        let mut first_pass = 0;
        if let Some((first, _)) = range {
            renderer.freeze();
            let film = renderer.film().empty_like();
            renderer.continue_from(film, first - 1)?;
            first_pass = first - 1;
        }
        let keys = partial::keys(scene)?;
        if let Some(p) = &self.resume {
            let what = p.display().to_string();
            let partial = Partial::read(p)?;
            partial::check_same_render(&keys, renderer.frozen(), &partial, &what)?;
            let [(1, last)] = partial.passes[..] else {
                bail!(
                    "{what}: holds passes {:?}; a render resumes from passes 1..N without gaps",
                    partial.passes
                );
            };
            if !renderer.frozen()
                && let Some(m) = &partial.majorant
            {
                renderer.majorant.load_bytes(m, &what)?;
            }
            renderer
                .continue_from(partial.film, last)
                .map_err(|e| anyhow::anyhow!("{what}: {e}"))?;
            first_pass = 0;
        }
        on(Event::Start {
            frame,
            renderer: &renderer,
            resumed: if self.resume.is_some() {
                renderer.passes_done()
            } else {
                0
            },
            threads: rayon::current_num_threads(),
        });
        let attributes = vec![
            ("nulltrack.scene".to_string(), scene.to_toml()?),
            (
                "nulltrack.majorant".to_string(),
                renderer.majorant.label.clone(),
            ),
        ];
        let held = |renderer: &Renderer| -> Vec<(u32, u32)> {
            (renderer.passes_done() > first_pass)
                .then_some((first_pass + 1, renderer.passes_done()))
                .into_iter()
                .collect()
        };
        let image = |renderer: &Renderer| {
            let partial = Partial {
                keys: keys.clone(),
                passes: held(renderer),
                frozen: renderer.frozen(),
                film: renderer.film().clone(),
                majorant: Some(renderer.majorant.to_bytes()),
            };
            partial.image(&attributes)
        };
        // The live preview, if asked for: the image's file name in the viewer.
        let mut display = match &self.output.display {
            Some(address) => {
                let exr = output
                    .as_ref()
                    .map_or(scene.output_path(), |o| o.exr.clone());
                let name = exr.file_name().map(|n| n.to_string_lossy().into_owned());
                let (d, said) = display::Display::open(
                    address,
                    &name.unwrap_or_default(),
                    renderer.camera.width,
                    renderer.camera.height,
                )?;
                if let Some(said) = said {
                    on(Event::Note(&said));
                }
                Some(d)
            }
            None => None,
        };
        let mut reports = Vec::new();
        let end = range.map(|(_, last)| last);
        let interrupted = renderer.render(
            r.spp,
            r.pass_spp(),
            end,
            cancel,
            |renderer, report, passes| {
                on(Event::Pass { report, passes });
                if let Some(said) = display
                    .as_mut()
                    .and_then(|d| d.update(&renderer.film().mean()))
                {
                    on(Event::Note(&said));
                }
                reports.push(report.clone());
                let done = renderer.passes_done();
                let last = done == passes || cancel.load(Ordering::SeqCst);
                if let Some(output) = &output {
                    if !last && output.write_every.is_some_and(|n| n > 0 && done % n == 0) {
                        output.write_images(&image(renderer))?;
                    }
                    if let Some(csv) = &output.stats_csv {
                        output::write_stats_csv(csv, &reports)?;
                    }
                }
                Ok(())
            },
        )?;
        renderer.finish_learning();
        let written = image(&renderer);
        if let Some(output) = &output {
            output.write_images(&written)?;
        }
        if let Some(path) = &save {
            renderer.majorant.save(path)?;
        }
        let rendered = Rendered {
            output,
            image: Some(written),
            held: held(&renderer),
            passes: reports,
            spp: renderer.film().samples_per_pixel(),
            majorant_seconds: renderer.majorant.build_seconds,
            majorant_saved: save,
            interrupted,
        };
        Ok((rendered, renderer.majorant.to_bytes()))
    }
}

/// The pilot of a farm job: `passes` passes of 1 sample per pixel of `scene` (render it
/// small: the majorant does not depend on the image size), learning; returns the renderer,
/// whose majorant every worker loads.
pub fn learn(scene: &Scene, passes: u32, cancel: &AtomicBool) -> Result<Renderer> {
    let mut renderer = Renderer::new(scene)?;
    renderer.render(passes.max(1), 1, None, cancel, |_, _, _| Ok(()))?;
    Ok(renderer)
}

/// The pilot into a file: [`learn`] at `res` (default: a quarter of the scene's pixels), its
/// majorant written to `output` (refused if `output` is one of the scene's inputs). Returns
/// the resolution it learned at.
pub fn learn_into(
    scene: &Scene,
    passes: u32,
    res: Option<[u32; 2]>,
    output: &Path,
    cancel: &AtomicBool,
) -> Result<[u32; 2]> {
    let mut scene = scene.clone();
    let [w, h] = scene.file.camera.resolution;
    let res = res.unwrap_or([w.div_ceil(2), h.div_ceil(2)]);
    scene.file.camera.resolution = res;
    scene.validate()?;
    files::refuse_overwriting_inputs([output], &scene.inputs())?;
    learn(&scene, passes, cancel)?.majorant.save(output)?;
    Ok(res)
}

/// Reads partial renders and merges them (see [`partial::merge`]), naming the file in every
/// error.
pub fn merge_partials(parts: &[PathBuf]) -> Result<Partial> {
    let read: Vec<(String, Partial)> = parts
        .iter()
        .map(|p| Ok((p.display().to_string(), Partial::read(p)?)))
        .collect::<Result<_>>()?;
    partial::merge(&read)
}

/// Merges partial renders into `output` (itself a partial, with a PNG preview if `png`), and
/// their learned majorants into `majorant_out`; refuses partials of different renders and
/// overlapping passes, naming the file.
pub fn merge_files(
    parts: &[PathBuf],
    output: &Path,
    majorant_out: Option<&Path>,
    png: bool,
    partial: bool,
) -> Result<Partial> {
    // The partials and the files beside them (an image names its partial).
    let inputs: Vec<(PathBuf, String)> = parts
        .iter()
        .flat_map(|p| [p.clone(), partial::beside(p)])
        .map(|p| (p, "a partial to merge".to_string()))
        .collect();
    let out = Output::new(
        &OutputSpec {
            png,
            partial,
            ..OutputSpec::default()
        },
        output.to_path_buf(),
    )?;
    let outputs = [
        Some(out.exr.as_path()),
        out.partial.as_deref(),
        out.png.as_deref(),
        majorant_out,
    ];
    files::refuse_overwriting_inputs(outputs.into_iter().flatten(), &inputs)?;
    let merged = merge_partials(parts)?;
    if majorant_out.is_some() && merged.majorant.is_none() {
        bail!("the partials carry no majorant grid to merge");
    }
    out.write_images(&merged.image(&[]))?;
    if let (Some(m), Some(bytes)) = (majorant_out, &merged.majorant) {
        crate::files::atomic::write_atomic(m, |tmp| Ok(std::fs::write(tmp, bytes)?))?;
    }
    Ok(merged)
}
