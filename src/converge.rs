//! `nulltrack converge`: each method renders the same scene pass after pass until a time
//! budget runs out; after every pass, the wall time since the method started (bakes and
//! majorant builds included), the density lookups so far, and the error against a reference
//! are recorded. The result is a CSV and two charts (error against time, and against lookups,
//! the equal-cost axis of the papers).

use crate::chart::{self, Series};
use crate::compare::REL_EPS;
use crate::film::Film;
use crate::image::RgbImage;
use crate::render::Renderer;
use crate::scene::Scene;
use anyhow::{Result, bail};
use glam::Vec3;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The methods, by name, and what each one is.
pub const METHODS: [(&str, &str); 8] = [
    (
        "progressive",
        "learned grid majorant, density clamped (this renderer's default)",
    ),
    (
        "prototype",
        "learned grid, the paper prototype's rule: observed + 0.2, no learning lookups, no cap",
    ),
    (
        "baked",
        "bake at the finest input voxel size, then render the baked grid with its exact majorant (bake time counted)",
    ),
    (
        "exact",
        "grid of per-cell maxima of the baked density, on the unbaked graph",
    ),
    ("bound", "grid of conservative interval bounds"),
    ("global", "one global bound"),
    (
        "fixed",
        "fixed non-bounding grid (a tenth of the global bound), clamped: biased",
    ),
    (
        "unclamped",
        "fixed non-bounding grid, weighted delta + ratio tracking unclamped: unbiased, unbounded variance",
    ),
];

fn overrides_for(method: &str, global_bound: f32) -> Result<Vec<String>> {
    let grid = |source: &str| {
        vec![
            "render.majorant.kind=\"grid\"".to_string(),
            format!("render.majorant.source=\"{source}\""),
        ]
    };
    let fixed = || {
        let mut o = grid("fixed");
        o.push(format!(
            "render.majorant.initial={}",
            (global_bound * 0.1).max(1e-6)
        ));
        o.push("render.majorant.cap=false".into());
        o
    };
    Ok(match method {
        "progressive" => grid("progressive"),
        "prototype" => {
            let mut o = grid("progressive");
            o.extend(
                [
                    "render.majorant.rule=\"margin\"",
                    "render.majorant.margin=0.2",
                    "render.majorant.learn_rate=0.0",
                    "render.majorant.snap=1.0",
                    "render.majorant.cap=false",
                ]
                .map(String::from),
            );
            o
        }
        "exact" => grid("bake"),
        "bound" | "baked" => grid("bound"),
        "global" => vec!["render.majorant.kind=\"global\"".to_string()],
        "fixed" => fixed(),
        "unclamped" => {
            let mut o = fixed();
            o.push("render.estimator=\"unclamped\"".into());
            o
        }
        other => {
            let names: Vec<&str> = METHODS.iter().map(|m| m.0).collect();
            bail!("unknown method '{other}'; methods: {}", names.join(", "))
        }
    })
}

/// relMSE of `rgb` against the reference, and MSE.
fn errors(rgb: &[Vec3], reference: &RgbImage) -> (f64, f64) {
    let (mut mse, mut rel) = (0.0, 0.0);
    for (a, b) in rgb.iter().zip(&reference.rgb) {
        for c in 0..3 {
            let d = (a[c] - b[c]) as f64;
            mse += d * d;
            rel += d * d / ((b[c] as f64).powi(2) + REL_EPS);
        }
    }
    let n = (rgb.len() * 3) as f64;
    (mse / n, rel / n)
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

fn scene_key(scene: &Scene) -> Result<String> {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let mut file = scene.file.clone();
    file.render = Default::default();
    toml::to_string(&file)?.hash(&mut h);
    Ok(format!("{:016x}", h.finish()))
}

/// The reference: given, or rendered with an exact majorant (the conservative grid, which
/// bounds, with the clamp a no-op) and cached beside the scene with its sample count.
pub fn reference(
    scene_path: &Path,
    overrides: &[String],
    given: Option<&Path>,
    spp: u32,
) -> Result<RgbImage> {
    if let Some(path) = given {
        return RgbImage::read_exr(path);
    }
    let mut o = overrides.to_vec();
    o.extend(
        [
            "render.majorant.kind=\"grid\"",
            "render.majorant.source=\"bound\"",
            "render.estimator=\"clamped\"",
            "render.seed=7919",
        ]
        .map(String::from),
    );
    let scene = Scene::load_with(scene_path, &o)?;
    let key = scene_key(&scene)?;
    let cache = scene_path.with_extension("reference.exr");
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
    let r = Renderer::new(&scene)?;
    let mut film = Film::new(r.camera.width, r.camera.height);
    let start = Instant::now();
    let pass_spp = 8.min(spp);
    for pass in 0..spp.div_ceil(pass_spp) {
        r.render_pass(&mut film, pass, pass_spp);
    }
    let img = RgbImage {
        width: film.width as usize,
        height: film.height as usize,
        rgb: film.mean(),
        variance: Some(film.variance()),
        samples: None,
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

pub struct ConvergeOptions {
    pub methods: Vec<String>,
    pub budget: f64,
    pub pass_spp: u32,
    pub out: PathBuf,
    pub overrides: Vec<String>,
}

/// Runs every method; returns the rows, and the time spent computing errors (outside the
/// timed passes).
pub fn run(
    scene_path: &Path,
    reference: &RgbImage,
    opts: &ConvergeOptions,
) -> Result<(Vec<Row>, f64)> {
    if !(opts.budget > 0.0 && opts.budget.is_finite()) {
        bail!(
            "--budget must be a positive number of seconds (got {})",
            opts.budget
        );
    }
    let base = Scene::load_with(scene_path, &opts.overrides)?;
    let global_bound = {
        let r = Renderer::new(&Scene::load_with(
            scene_path,
            &[
                opts.overrides.clone(),
                vec!["render.majorant.kind=\"global\"".into()],
            ]
            .concat(),
        )?)?;
        r.majorant.grid.values[0]
    };
    let mut rows = Vec::new();
    let mut error_seconds = 0.0;
    for method in &opts.methods {
        let extra = overrides_for(method, global_bound)?;
        let start = Instant::now();
        let mut scene = Scene::load_with(scene_path, &[opts.overrides.clone(), extra].concat())?;
        // Removed when dropped, on errors too.
        let tmp = tempfile::Builder::new()
            .prefix("nulltrack-converge-")
            .tempdir()?;
        if method == "baked" {
            let field = base.field()?;
            let h = field
                .finest_voxel()
                .unwrap_or((field.support().max - field.support().min).max_element() / 256.0);
            let baked = tmp.path().join("baked.vdb");
            crate::field::bake::bake(&field, h, &baked, crate::vdb::Storage::Float)?;
            scene.file.density = crate::scene::single_vdb_graph(&baked, "density")?;
        }
        let mut r = Renderer::new(&scene)?;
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
        let mut film = Film::new(r.camera.width, r.camera.height);
        let (mut lookups, mut paused) = (0u64, 0.0);
        for pass in 0.. {
            let stats = r.render_pass(&mut film, pass, opts.pass_spp);
            r.majorant.end_pass();
            lookups += stats.lookups;
            let seconds = start.elapsed().as_secs_f64() - paused;
            let t = Instant::now();
            let (mse, rel_mse) = errors(&film.mean(), reference);
            let spent = t.elapsed().as_secs_f64();
            paused += spent;
            error_seconds += spent;
            rows.push(Row {
                method: method.clone(),
                pass: pass + 1,
                spp: film.samples_per_pixel(),
                seconds,
                lookups,
                mse,
                rel_mse,
            });
            // At least two passes, so that every method draws a line.
            if seconds >= opts.budget && pass >= 1 {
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

/// Writes `converge.csv`, `converge_time.{png,svg}` and `converge_lookups.{png,svg}`.
pub fn write(
    out: &Path,
    title: &str,
    rows: &[Row],
    methods: &[String],
    reference: &RgbImage,
) -> Result<()> {
    let mut csv = String::from("method,pass,spp,seconds,lookups,mse,rel_mse\n");
    for r in rows {
        csv += &format!(
            "{},{},{},{:.6},{},{:.6e},{:.6e}\n",
            r.method, r.pass, r.spp, r.seconds, r.lookups, r.mse, r.rel_mse
        );
    }
    crate::output::write_atomic(&out.join("converge.csv"), |tmp| {
        Ok(std::fs::write(tmp, &csv)?)
    })?;
    let series = |cost: fn(&Row) -> f64| -> Vec<Series> {
        methods
            .iter()
            .map(|m| Series {
                name: m.clone(),
                points: rows
                    .iter()
                    .filter(|r| &r.method == m)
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
