//! Partial renders: a film's per-pixel sums, sums of squares and sample counts, with which
//! passes they hold and of what render, so that passes rendered on several machines merge
//! into exactly the image one machine would have made, and an interrupted render resumes.
//!
//! Every render writes one (unless `--no-partial`): beside its mean, variance and counts it
//! holds the film's f64 sums and sums of squares exactly, as the high and low 32 bits of each
//! (`sum.R.hi`, `sum.R.lo`, ..., `sum_sq.B.lo`: integer channels), the counts (`count`) and
//! each layer's sums (`A.sum0.hi`, `sun_direct.sum2.lo`, ...; the layers in
//! `nulltrack.partial.layers`), in a file of their own beside the image (`NAME.partial.exr`
//! beside `NAME.exr`, whose header names it: a compositor lists every channel of a file),
//! so that merged films are the whole render's to the rounding of f64 addition; and attributes naming the render (`nulltrack.partial.*`):
//! its resolution, seed, samples per pass, render settings (majorant, estimators, depth) and
//! a hash of the rest of the scene (these must agree to merge), the passes it holds (1-based, inclusive ranges),
//! whether the majorant was frozen, and the majorant grid after its passes (hex of
//! `Majorant::to_bytes`).
//!
//! A pass depends on its number (its seed) and on the majorant it is estimated with. A whole
//! render learns between passes; a render of a range of passes (`render --passes A..B`)
//! keeps the majorant it starts from (loaded from a pilot's `learn`, or built from the scene)
//! *frozen*, so that its passes are those of the frozen whole render, wherever they run; what
//! they observe is learned once at the end and travels with the partial, and merged
//! majorants are the cell-wise maximum.

use crate::files::image::RgbImage;
use crate::files::stable_hash;
use crate::film::layers::Layers;
use crate::film::{Film, Pixel};
use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use glam::DVec3;
use std::path::Path;

/// The attributes a partial holds start so (an image beside it holds none of them).
pub const ATTRIBUTES: &str = "nulltrack.partial.";
/// The attribute of an image naming the partial beside it.
pub const BESIDE: &str = "nulltrack.partial";

/// The partial render beside the image `exr`: `NAME.partial.exr`.
pub fn beside(exr: &Path) -> std::path::PathBuf {
    exr.with_extension("partial.exr")
}

/// Fails unless the partial of `film` can be read back (by `merge`, `--resume`): its values
/// (pixels times channels: mean, variance, counts, layers, and two words a sum) within what
/// nulltrack reads.
pub fn check_readable(film: &Film) -> Result<()> {
    let layers = &film.layers;
    let channels: usize =
        7 + layers.0.iter().map(|l| l.channels().len()).sum::<usize>() + 13 + 2 * layers.sums();
    let values = film.pixels.len() as u64 * channels as u64;
    if values > crate::files::image::MAX_VALUES {
        bail!(
            "the partial of a {}x{} render with the layers {} would hold {values} values, more \
             than nulltrack reads back ({}): drop some of film.layers, lower \
             camera.resolution, or render a final frame with --no-partial",
            film.width,
            film.height,
            layers.names().join(", "),
            crate::files::image::MAX_VALUES
        );
    }
    Ok(())
}

/// What must agree between partials of one render, in the order they are compared.
pub const KEYS: [&str; 5] = ["resolution", "seed", "pass_spp", "settings", "scene"];

/// The values of `KEYS` for a scene.
pub fn keys(scene: &Scene) -> Result<Vec<(String, String)>> {
    let f = &scene.file;
    let r = &f.render;
    // The majorant's settings without its file paths (workers may mount files elsewhere).
    let mut majorant = r.majorant.clone();
    // Whether one is loaded counts (it decides whether lookups read one voxel), not where.
    majorant.load = majorant.load.map(|_| "a loaded grid".into());
    majorant.save = None;
    let settings = format!(
        "{}estimator {:?}, transmittance {:?}, sampler {:?}, interpolation {:?}, max_depth {}, {}",
        toml::to_string(&majorant)?,
        r.estimator,
        r.transmittance,
        r.sampler,
        r.interpolation,
        r.max_depth,
        r.precision.key(r.spp)
    );
    let [w, h] = f.camera.resolution;
    Ok(vec![
        ("resolution".into(), format!("{w}x{h}")),
        ("seed".into(), r.seed.to_string()),
        ("pass_spp".into(), r.pass_spp().to_string()),
        (
            "settings".into(),
            format!("{:016x}", stable_hash(&settings)),
        ),
        ("scene".into(), scene.content_key()?),
    ])
}

/// A partial render.
#[derive(Clone, Debug)]
pub struct Partial {
    pub keys: Vec<(String, String)>,
    /// The passes held, 1-based inclusive ranges, in order.
    pub passes: Vec<(u32, u32)>,
    pub frozen: bool,
    pub film: Film,
    /// The majorant grid after these passes (learned from them), if the render had a grid.
    pub majorant: Option<Vec<u8>>,
}

/// Appends an f64 channel as its exact high and low words (`NAME.hi`, `NAME.lo`).
fn push_wide(words: &mut Vec<(String, Vec<u32>)>, name: &str, values: impl Iterator<Item = f64>) {
    let bits: Vec<u64> = values.map(f64::to_bits).collect();
    words.push((
        format!("{name}.hi"),
        bits.iter().map(|b| (b >> 32) as u32).collect(),
    ));
    words.push((
        format!("{name}.lo"),
        bits.iter().map(|b| *b as u32).collect(),
    ));
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Option<Vec<u8>> {
    text.len()
        .is_multiple_of(2)
        .then(|| {
            (0..text.len())
                .step_by(2)
                .map(|i| u8::from_str_radix(text.get(i..i + 2)?, 16).ok())
                .collect()
        })
        .flatten()
}

fn ranges_text(ranges: &[(u32, u32)]) -> String {
    let parts: Vec<String> = ranges.iter().map(|(a, b)| format!("{a}-{b}")).collect();
    parts.join(",")
}

impl Partial {
    /// The number of passes held.
    pub fn pass_count(&self) -> u32 {
        self.passes.iter().map(|(a, b)| b - a + 1).sum()
    }

    /// As an image: mean, variance, counts, the sums, and the attributes (with `more`).
    pub fn image(&self, more: &[(String, String)]) -> RgbImage {
        let f = &self.film;
        let mut words = Vec::new();
        for (c, n) in ["R", "G", "B"].iter().enumerate() {
            push_wide(
                &mut words,
                &format!("sum.{n}"),
                f.pixels.iter().map(|p| p.sum[c]),
            );
            push_wide(
                &mut words,
                &format!("sum_sq.{n}"),
                f.pixels.iter().map(|p| p.sum_sq[c]),
            );
        }
        words.push(("count".into(), f.pixels.iter().map(|p| p.count).collect()));
        let k = f.layers.sums().max(1);
        for (j, name) in f.layers.sum_names().iter().enumerate() {
            push_wide(&mut words, name, f.sums.chunks(k).map(|s| s[j]));
        }
        let mut attributes: Vec<(String, String)> = self
            .keys
            .iter()
            .map(|(k, v)| (format!("{ATTRIBUTES}{k}"), v.clone()))
            .collect();
        attributes.push(("nulltrack.partial.passes".into(), ranges_text(&self.passes)));
        attributes.push(("nulltrack.partial.frozen".into(), self.frozen.to_string()));
        attributes.push((
            "nulltrack.partial.layers".into(),
            f.layers.names().join(","),
        ));
        if let Some(m) = &self.majorant {
            attributes.push(("nulltrack.partial.majorant_grid".into(), hex(m)));
        }
        attributes.push(("nulltrack.passes".into(), self.pass_count().to_string()));
        attributes.push(("nulltrack.spp".into(), f.samples_per_pixel().to_string()));
        attributes.extend(more.iter().cloned());
        RgbImage {
            width: f.width as usize,
            height: f.height as usize,
            rgb: f.mean(),
            variance: Some(f.variance()),
            samples: Some(f.pixels.iter().map(|p| p.count as f32).collect()),
            extra: f.layer_channels(),
            words,
            attributes,
        }
    }

    /// Reads a partial: the partial file a render wrote, or the image beside it (whose
    /// header names it, and whose pixels must be its mean), naming the file in every error.
    pub fn read(path: &Path) -> Result<Partial> {
        let what = path.display().to_string();
        if !path.is_file() {
            bail!("{what}: no such partial render (a file a render wrote)");
        }
        let img = RgbImage::read_exr(path)?;
        let named = img.attributes.iter().find(|(k, _)| k == BESIDE);
        match named {
            Some((_, name))
                if !img
                    .attributes
                    .iter()
                    .any(|(k, _)| k.starts_with(ATTRIBUTES)) =>
            {
                // The file the header names, else (the pair renamed) the one beside it.
                let named = path.parent().unwrap_or(Path::new("")).join(name);
                let file = if named.is_file() {
                    named
                } else {
                    super::partial::beside(path)
                };
                let beside = format!("{what}'s partial {}", file.display());
                if !file.is_file() {
                    bail!("{beside}: no such file (it is written beside the image: move both)");
                }
                let sums = RgbImage::read_exr(&file)?;
                let same = |a: &[glam::Vec3], b: &[glam::Vec3]| {
                    a.len() == b.len()
                        && a.iter().zip(b).all(|(x, y)| {
                            x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits)
                        })
                };
                if !same(&sums.rgb, &img.rgb) {
                    bail!(
                        "{beside}: its mean is not the image's: the partial of another render \
                         written to the same name, or a render stopped between writing the \
                         two (the partial itself can be merged or resumed: name it)"
                    );
                }
                Partial::parse(sums, &beside)
            }
            _ => Partial::parse(img, &what),
        }
    }

    /// A partial from the image of a partial file; `what` names it.
    fn parse(img: RgbImage, what: &str) -> Result<Partial> {
        let what = what.to_string();
        let attr = |k: &str| {
            img.attributes
                .iter()
                .find(|(a, _)| a == &format!("nulltrack.partial.{k}"))
                .map(|(_, v)| v.clone())
        };
        let not_partial = || {
            anyhow::anyhow!(
                "{what}: not a partial render: it lacks nulltrack's partial attributes and sum \
                 channels, and names no partial beside it (a render writes NAME.partial.exr \
                 beside NAME.exr, unless --no-partial)"
            )
        };
        let keys = KEYS
            .iter()
            .map(|k| Ok((k.to_string(), attr(k).ok_or_else(not_partial)?)))
            .collect::<Result<Vec<_>>>()?;
        let passes = attr("passes")
            .ok_or_else(not_partial)?
            .split(',')
            .map(|r| {
                let (a, b) = r.split_once('-')?;
                Some((a.parse().ok()?, b.parse().ok()?))
            })
            .collect::<Option<Vec<(u32, u32)>>>()
            .filter(|r| r.iter().all(|(a, b)| 1 <= *a && a <= b))
            .with_context(|| format!("{what}: its pass ranges are unreadable"))?;
        let n = img.width * img.height;
        let word = |name: &str| {
            img.words
                .iter()
                .find(|(w, _)| w == name)
                .map(|(_, v)| v.as_slice())
                .filter(|v| v.len() == n)
                .ok_or_else(not_partial)
        };
        // An f64 channel from its high and low words.
        let wide = |name: &str| -> Result<Vec<f64>> {
            let (hi, lo) = (word(&format!("{name}.hi"))?, word(&format!("{name}.lo"))?);
            Ok(hi
                .iter()
                .zip(lo)
                .map(|(h, l)| f64::from_bits(((*h as u64) << 32) | *l as u64))
                .collect())
        };
        // The resolution it claims is the image it holds.
        let resolution = &keys[0].1;
        if *resolution != format!("{}x{}", img.width, img.height) {
            bail!(
                "{what}: its resolution attribute says {resolution}, its image is {}x{}: not a \
                 partial nulltrack wrote",
                img.width,
                img.height
            );
        }
        let counts = word("count")?;
        let mut sums = Vec::new();
        for c in ["R", "G", "B"] {
            sums.push((wide(&format!("sum.{c}"))?, wide(&format!("sum_sq.{c}"))?));
        }
        let pixels: Vec<Pixel> = (0..n)
            .map(|i| Pixel {
                sum: DVec3::new(sums[0].0[i], sums[1].0[i], sums[2].0[i]),
                sum_sq: DVec3::new(sums[0].1[i], sums[1].1[i], sums[2].1[i]),
                count: counts[i],
            })
            .collect();
        if let Some(i) = pixels.iter().position(|p| p.count != counts[0]) {
            bail!(
                "{what}: pixel ({}, {}) holds {} samples, pixel (0, 0) {}: a render gives every \
                 pixel the same; not a partial nulltrack wrote",
                i % img.width,
                i / img.width,
                counts[i],
                counts[0]
            );
        }
        if let Some(i) = pixels.iter().position(|p| !plausible(p)) {
            bail!(
                "{what}: pixel ({}, {}) holds sums {} and squares {} of {} samples, which no \
                 render makes (non-finite, negative squares, or a mean or variance beyond \
                 f32): not a partial nulltrack wrote",
                i % img.width,
                i / img.width,
                pixels[i].sum,
                pixels[i].sum_sq,
                pixels[i].count
            );
        }
        let layers = attr("layers").ok_or_else(not_partial).and_then(|names| {
            Layers::recorded(&names).with_context(|| format!("{what}: its layers ({names})"))
        })?;
        let k = layers.sums();
        let mut sums = vec![0.0; n * k];
        for (j, name) in layers.sum_names().iter().enumerate() {
            for (i, v) in wide(name)?.into_iter().enumerate() {
                sums[i * k + j] = v;
            }
        }
        let limit = crate::render::MAX_SAMPLE as f64 * crate::scene::MAX_SPP as f64;
        if let Some(i) = sums
            .iter()
            .position(|v| !(v.is_finite() && v.abs() <= limit))
        {
            bail!(
                "{what}: pixel ({}, {}) holds a layer sum of {}, which no render makes: not a \
                 partial nulltrack wrote",
                (i / k) % img.width,
                (i / k) / img.width,
                sums[i]
            );
        }
        let majorant = match attr("majorant_grid") {
            Some(h) => {
                let bytes = unhex(&h)
                    .with_context(|| format!("{what}: its majorant grid is unreadable"))?;
                crate::majorant::check_grid(&bytes, &what)?;
                Some(bytes)
            }
            None => None,
        };
        Ok(Partial {
            keys,
            passes,
            frozen: attr("frozen").is_some_and(|f| f == "true"),
            film: Film {
                width: img.width as u32,
                height: img.height as u32,
                pixels,
                layers,
                sums,
            },
            majorant,
        })
    }
}

/// Whether a pixel's sums could come from a render: finite, squares non-negative and at
/// least the square of the sum over the count (Cauchy-Schwarz, to rounding), a mean and a
/// mean square no film's samples exceed, and no more samples than a render takes.
fn plausible(p: &Pixel) -> bool {
    let n = p.count as f64;
    let finite = p.sum.is_finite() && p.sum_sq.is_finite();
    if !finite || p.sum_sq.min_element() < 0.0 || p.count > crate::scene::MAX_SPP {
        return false;
    }
    if p.count == 0 {
        return p.sum == DVec3::ZERO && p.sum_sq == DVec3::ZERO;
    }
    let mean = p.sum / n;
    let spread = p.sum_sq / n - mean * mean;
    // Every sample a film takes is at most MAX_SAMPLE in magnitude.
    let limit = crate::render::MAX_SAMPLE as f64;
    mean.abs().max_element() <= limit
        && (p.sum_sq / n).max_element() <= limit * limit
        && spread.min_element() >= -1e-6 * (p.sum_sq / n).max_element()
}

/// Fails unless `other` (from `what`) belongs to the render whose partials share `keys` and
/// `frozen`.
pub fn check_same_render(
    keys: &[(String, String)],
    frozen: bool,
    other: &Partial,
    what: &str,
) -> Result<()> {
    for ((k, a), (_, b)) in keys.iter().zip(&other.keys) {
        if a != b {
            bail!("{what}: its {k} is {b}, the others' {a}: partials of different renders");
        }
    }
    if frozen != other.frozen {
        bail!(
            "{what}: {} a frozen majorant and the others {}: partials of different renders",
            if other.frozen { "has" } else { "does not have" },
            if frozen { "do" } else { "do not" }
        );
    }
    Ok(())
}

/// Merges partials of one render, in any order: the sums add, the ranges join, the learned
/// majorants take their cell-wise maximum. Refuses partials of different renders and
/// overlapping passes, naming the file.
pub fn merge(parts: &[(String, Partial)]) -> Result<Partial> {
    let Some((_, first)) = parts.first() else {
        bail!("nothing to merge: give partial renders");
    };
    let mut merged = first.clone();
    for (what, p) in &parts[1..] {
        check_same_render(&merged.keys, merged.frozen, p, what)?;
        for (a, b) in &p.passes {
            if let Some((c, d)) = merged.passes.iter().find(|(c, d)| a <= d && c <= b) {
                bail!("{what}: its passes {a}-{b} overlap passes {c}-{d} of the others");
            }
        }
        if p.film.layers != merged.film.layers {
            bail!(
                "{what}: its layers ({}) are not the others' ({}): partials of different renders",
                p.film.layers.names().join(", "),
                merged.film.layers.names().join(", ")
            );
        }
        merged.passes.extend(&p.passes);
        merged.film.add(&p.film);
        merged.majorant = match (&merged.majorant, &p.majorant) {
            (Some(a), Some(b)) => Some(crate::majorant::merge_grids(a, b, what)?),
            (a, b) => a.clone().or(b.clone()),
        };
    }
    merged.passes.sort();
    // Adjacent ranges join: 1-2 and 3-5 are 1-5.
    let mut joined: Vec<(u32, u32)> = Vec::new();
    for (a, b) in merged.passes {
        match joined.last_mut() {
            Some(last) if last.1 + 1 == a => last.1 = b,
            _ => joined.push((a, b)),
        }
    }
    merged.passes = joined;
    Ok(merged)
}
