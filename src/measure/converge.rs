//! `nulltrack converge`: each method renders the same scene pass after pass until a time
//! budget runs out; after every pass, the wall time since the method started (bakes and
//! majorant builds included), the density lookups so far, and the error against a reference
//! are recorded. The result is a CSV and two charts (error against time, and against lookups,
//! the equal-cost axis of the papers).

use crate::files::image::RgbImage;
use crate::majorant::Majorant;
use crate::majorant::spec::{FixedSpec, GridSpec, Kind, LearnSpec, RuleKind, Source};
use crate::measure::chart::{self, Series};
use crate::measure::compare::{REL_EPS, errors};
use crate::render::Renderer;
use crate::scene::{Scene, SceneFile};
use crate::tracking::Estimator;
use anyhow::{Result, bail};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The methods compared: each one a majorant and an estimator for the same scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Learned grid majorant, density clamped (this renderer's default).
    Progressive,
    /// Learned grid, the paper prototype's rule: every cell from 0.01, observed + 0.2, no
    /// pilot, no learning lookups, no cap.
    Prototype,
    /// Bake the graph at the default bake voxel size, then render the baked grid under its
    /// interval bound (its tree's range per cell: exact for a grid; bake time counted).
    BakedGrid,
    /// The unbaked graph under a grid of per-cell maxima of its bake (`source = "bake"`).
    BakeMajorant,
    /// Grid of conservative interval bounds.
    Bound,
    /// One global bound.
    Global,
    /// Fixed non-bounding grid (a tenth of the global bound), clamped: biased.
    Fixed,
    /// Fixed non-bounding grid, weighted delta + ratio tracking unclamped: unbiased,
    /// unbounded variance.
    Unclamped,
}

impl Method {
    pub const ALL: [Method; 8] = [
        Method::Progressive,
        Method::Prototype,
        Method::BakedGrid,
        Method::BakeMajorant,
        Method::Bound,
        Method::Global,
        Method::Fixed,
        Method::Unclamped,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Progressive => "progressive",
            Method::Prototype => "prototype",
            Method::BakedGrid => "baked-grid",
            Method::BakeMajorant => "bake-majorant",
            Method::Bound => "bound",
            Method::Global => "global",
            Method::Fixed => "fixed",
            Method::Unclamped => "unclamped",
        }
    }

    /// Sets the scene's majorant and estimator for this method (what the methods leave open,
    /// e.g. a grid's resolution or a learning grid's start, stays as the scene has it);
    /// `global_bound` sizes the fixed grids.
    pub fn configure(self, file: &mut SceneFile, global_bound: f32) {
        let r = &mut file.render;
        let m = &mut r.majorant;
        let resolution = m.grid_spec().and_then(|g| g.resolution);
        let learn = m.learn_spec().cloned().unwrap_or_default();
        let grid = |source| Kind::Grid(GridSpec { resolution, source });
        let low = FixedSpec {
            initial: (global_bound * 0.1).max(1e-6),
            cap: false,
        };
        r.estimator = Estimator::Clamped;
        m.kind = match self {
            Method::Progressive => grid(Source::Progressive(learn)),
            Method::Prototype => grid(Source::Progressive(LearnSpec {
                rule: RuleKind::Margin,
                margin: 0.2,
                learn_rate: 0.0,
                snap: Some(1.0),
                cap: false,
                pilot: Some(0),
                ..learn
            })),
            Method::BakeMajorant => grid(Source::Bake(Default::default())),
            Method::Bound | Method::BakedGrid => grid(Source::Bound),
            Method::Global => match &m.kind {
                Kind::Global(g) => Kind::Global(g.clone()),
                Kind::Grid(_) => Kind::Global(Default::default()),
            },
            Method::Fixed => grid(Source::Fixed(low)),
            Method::Unclamped => {
                r.estimator = Estimator::Unclamped;
                grid(Source::Fixed(low))
            }
        };
    }

    /// The scene this method renders: `base` configured, and for `baked` its baked twin
    /// (written into `dir`).
    pub fn scene(self, base: &Scene, global_bound: f32, dir: &Path) -> Result<Scene> {
        let mut scene = if self == Method::BakedGrid {
            base.baked_twin(dir)?.0
        } else {
            base.clone()
        };
        self.configure(&mut scene.file, global_bound);
        Ok(scene)
    }
}

/// The scene's global majorant (what `fixed` and `unclamped` take a tenth of).
fn global_bound(scene: &Scene) -> Result<f32> {
    let medium = scene.medium()?;
    let mut spec = scene.file.render.majorant.clone();
    spec.kind = Kind::Global(Default::default());
    Ok(Majorant::new(&spec, &medium)?.grid.values[0])
}

/// The reference's own expected relMSE (its variance over the same normalisation).
fn noise_floor(reference: &RgbImage) -> Option<f64> {
    let var = reference.variance.as_ref()?;
    let n = (var.len() * 3) as f64;
    Some(
        var.iter()
            .zip(&reference.rgb)
            .map(|(v, r)| {
                (0..3)
                    .map(|c| v[c] as f64 / ((r[c] as f64).powi(2) + REL_EPS))
                    .sum::<f64>()
            })
            .sum::<f64>()
            / n,
    )
}

/// The reference: given, or rendered under a bounding majorant (the conservative grid, with
/// the clamp a no-op) and cached beside the scene with its sample count. When `cancel` is
/// set it stops after the pass in flight, an error, and caches nothing.
pub fn reference(
    base: &Scene,
    given: Option<&Path>,
    spp: u32,
    cancel: &AtomicBool,
) -> Result<RgbImage> {
    if let Some(path) = given {
        return RgbImage::read_exr(path);
    }
    let mut scene = base.clone();
    Method::Bound.configure(&mut scene.file, 0.0);
    scene.file.render.seed = 7919;
    // Its grids held as a render of its own samples would hold them.
    scene.file.render.spp = spp;
    // The scene, and the render settings the reference keeps from it.
    let r = &scene.file.render;
    let settings = format!(
        "max_depth {}, transmittance {:?}, {}",
        r.max_depth,
        r.transmittance,
        r.precision.key(spp)
    );
    let key = format!(
        "{}-{:016x}",
        scene.content_key()?,
        crate::files::stable_hash(&settings)
    );
    let cache = base.path.with_extension("reference.exr");
    if let Ok(img) = RgbImage::read_exr(&cache) {
        let attr = |k: &str| {
            img.attributes
                .iter()
                .find(|(a, _)| a == k)
                .map(|(_, v)| v.clone())
        };
        let cached_spp: u32 = attr("nulltrack.spp")
            .and_then(|s| s.parse().ok())
            .unwrap_or(0);
        if attr("nulltrack.reference.key").as_deref() == Some(&key) && cached_spp >= spp {
            eprintln!("reference: {} ({cached_spp} spp, cached)", cache.display());
            return Ok(img);
        }
    }
    let mut r = Renderer::new(&scene)?;
    let start = Instant::now();
    if r.render(spp, 8, None, cancel, |_, _, _| Ok(()))? {
        bail!(
            "interrupted while rendering the reference, after {} passes; nothing was cached",
            r.passes_done()
        );
    }
    let film = r.film();
    let img = RgbImage {
        width: film.width as usize,
        height: film.height as usize,
        rgb: film.mean(),
        variance: Some(film.variance()),
        samples: None,
        extra: Vec::new(),
        words: Vec::new(),
        attributes: vec![
            ("nulltrack.spp".into(), film.samples_per_pixel().to_string()),
            ("nulltrack.reference.key".into(), key),
        ],
    };
    img.write_exr(&cache)?;
    eprintln!(
        "reference: rendered {} spp in {:.1} s, cached as {}",
        film.samples_per_pixel(),
        start.elapsed().as_secs_f64(),
        cache.display()
    );
    Ok(img)
}

/// One row of the convergence record.
#[derive(Clone, Debug)]
pub struct Row {
    pub method: String,
    pub pass: u32,
    pub spp: u32,
    pub seconds: f64,
    pub lookups: u64,
    pub mse: f64,
    pub rel_mse: f64,
}

/// A convergence run: the methods, each rendering passes of `pass_spp` until `budget`
/// seconds have passed.
pub struct Converge {
    pub methods: Vec<Method>,
    /// Seconds per method.
    pub budget: f64,
    /// Samples per pixel per pass.
    pub pass_spp: u32,
}

impl Converge {
    pub fn validate(&self) -> Result<()> {
        if !(self.budget > 0.0 && self.budget.is_finite()) {
            bail!(
                "the budget must be a positive number of seconds per method (got {})",
                self.budget
            );
        }
        if self.pass_spp == 0 {
            bail!("the samples per pixel per pass must be at least 1 (got 0)");
        }
        if self.methods.is_empty() {
            bail!("no method to compare");
        }
        Ok(())
    }
}

/// Runs every method; returns the rows, and the time spent computing errors (outside the
/// timed passes). Stops after the pass in flight when `cancel` is set.
pub fn run(
    base: &Scene,
    reference: &RgbImage,
    opts: &Converge,
    cancel: &AtomicBool,
) -> Result<(Vec<Row>, f64)> {
    opts.validate()?;
    let global_bound = global_bound(base)?;
    let mut rows = Vec::new();
    let mut error_seconds = 0.0;
    for method in &opts.methods {
        let start = Instant::now();
        // Removed when dropped, on errors too.
        let tmp = crate::files::TempDir::new("converge")?;
        let mut r = Renderer::new(&method.scene(base, global_bound, tmp.path())?)?;
        if (r.camera.width as usize, r.camera.height as usize)
            != (reference.width, reference.height)
        {
            bail!(
                "the reference is {}x{}, the scene renders {}x{}",
                reference.width,
                reference.height,
                r.camera.width,
                r.camera.height
            );
        }
        let (mut lookups, mut paused) = (0u64, 0.0);
        loop {
            let report = r.pass(opts.pass_spp);
            lookups += report.stats.lookups;
            let seconds = start.elapsed().as_secs_f64() - paused;
            let t = Instant::now();
            let (mse, rel_mse) = errors(&r.film().mean(), &reference.rgb);
            let spent = t.elapsed().as_secs_f64();
            paused += spent;
            error_seconds += spent;
            rows.push(Row {
                method: method.name().to_string(),
                pass: r.passes_done(),
                spp: report.spp_total,
                seconds,
                lookups,
                mse,
                rel_mse,
            });
            // At least two passes, so that every method draws a line.
            let enough = seconds >= opts.budget && r.passes_done() >= 2;
            if enough || cancel.load(Ordering::SeqCst) {
                break;
            }
        }
    }
    Ok((rows, error_seconds))
}

/// The first time a method's relMSE reached `target`, if it did.
pub fn time_to(rows: &[Row], method: &str, target: f64) -> Option<f64> {
    rows.iter()
        .filter(|r| r.method == method)
        .find(|r| r.rel_mse <= target)
        .map(|r| r.seconds)
}

/// The table of a run: per method, the time to its first image, its passes, samples and
/// final relMSE, and when it reached relMSE 1% and 0.2%; then the time spent on errors.
pub fn summary(rows: &[Row], methods: &[Method], error_seconds: f64) -> String {
    let mut out = format!(
        "{:<14} {:>14} {:>8} {:>6} {:>13} {:>14} {:>16}\n",
        "method",
        "first image s",
        "passes",
        "spp",
        "final relMSE",
        "s to relMSE 1%",
        "s to relMSE 0.2%"
    );
    let mut wall = 0.0;
    for m in methods.iter().map(|m| m.name()) {
        let mine: Vec<_> = rows.iter().filter(|r| r.method == m).collect();
        let (Some(first), Some(last)) = (mine.first(), mine.last()) else {
            continue;
        };
        wall += last.seconds;
        let to = |target| time_to(rows, m, target).map_or("-".to_string(), |t| format!("{t:.2}"));
        out += &format!(
            "{m:<14} {:>14.3} {:>8} {:>6} {:>13.3e} {:>14} {:>16}\n",
            first.seconds,
            last.pass,
            last.spp,
            last.rel_mse,
            to(0.01),
            to(0.002)
        );
    }
    out += &format!(
        "error computation: {error_seconds:.3} s in all, {:.2}% of the timed {wall:.1} s (excluded from the times)\n",
        100.0 * error_seconds / f64::max(wall, 1e-9)
    );
    out
}

/// Writes `converge.csv`, `converge_time.{png,svg}` and `converge_lookups.{png,svg}`.
pub fn write(
    out: &Path,
    title: &str,
    rows: &[Row],
    methods: &[Method],
    reference: &RgbImage,
) -> Result<()> {
    let mut csv = String::from("method,pass,spp,seconds,lookups,mse,rel_mse\n");
    for r in rows {
        csv += &format!(
            "{},{},{},{:.6},{},{:.6e},{:.6e}\n",
            r.method, r.pass, r.spp, r.seconds, r.lookups, r.mse, r.rel_mse
        );
    }
    crate::files::atomic::write_atomic(&out.join("converge.csv"), |tmp| {
        Ok(std::fs::write(tmp, &csv)?)
    })?;
    let series = |cost: fn(&Row) -> f64| -> Vec<Series> {
        methods
            .iter()
            .map(|m| Series {
                name: m.name().to_string(),
                points: rows
                    .iter()
                    .filter(|r| r.method == m.name())
                    .map(|r| (cost(r), r.rel_mse))
                    .collect(),
            })
            .collect()
    };
    let floor = noise_floor(reference);
    chart::write(
        &out.join("converge_time"),
        &format!("{title}: error against time"),
        "seconds (bakes and builds included)",
        &series(|r| r.seconds),
        floor,
    )?;
    chart::write(
        &out.join("converge_lookups"),
        &format!("{title}: error against density lookups"),
        "density lookups",
        &series(|r| r.lookups as f64),
        floor,
    )
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                format!("no method '{s}': expected one of {}", names.join(", "))
            })
    }
}
