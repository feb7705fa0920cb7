//! Images on disk: EXR (linear float RGB, optional variance, sample-count and layer channels,
//! integer channels for a partial render's sums, the render settings in the header) and PNG
//! previews (sRGB, with an exposure), both written
//! atomically; and reading EXR back for comparisons.

use crate::files::atomic::write_atomic;
use anyhow::{Result, anyhow, bail};
use exr::prelude::*;
use glam::Vec3;
use std::path::Path;

/// An RGB image with optional per-pixel variance (of the mean) and sample counts.
#[derive(Clone, Debug, Default)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<Vec3>,
    pub variance: Option<Vec<Vec3>>,
    pub samples: Option<Vec<f32>>,
    /// Further float channels by name.
    pub extra: Vec<(String, Vec<f32>)>,
    /// 32-bit integer channels by name, stored exactly (a partial render's sums, as the bits
    /// of their f64 values).
    pub words: Vec<(String, Vec<u32>)>,
    /// Text attributes stored in (or read from) the EXR header.
    pub attributes: Vec<(String, String)>,
}

/// The channels every image may have; others are `extra`.
const KNOWN: [&str; 7] = [
    "R",
    "G",
    "B",
    "variance.R",
    "variance.G",
    "variance.B",
    "samples",
];

/// The largest image read or rendered: pixels a side; pixels of a render (its film holds 64
/// bytes a pixel without layers); values (pixels x channels) of an image read (8 GiB as f32:
/// a 32768x16384 HDR map; a render whose partial would hold more is refused before it starts).
pub const MAX_SIDE: usize = 32768;
pub const MAX_PIXELS: u64 = 1 << 26;
pub const MAX_VALUES: u64 = 1 << 31;

fn channel(name: &str, values: Vec<f32>) -> AnyChannel<FlatSamples> {
    AnyChannel::new(name, FlatSamples::F32(values))
}

impl RgbImage {
    pub fn write_exr(&self, path: &Path) -> Result<()> {
        let mut channels: Vec<AnyChannel<FlatSamples>> = Vec::new();
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            channels.push(channel(name, self.rgb.iter().map(|v| v[c]).collect()));
        }
        if let Some(var) = &self.variance {
            for (c, name) in ["variance.R", "variance.G", "variance.B"]
                .iter()
                .enumerate()
            {
                channels.push(channel(name, var.iter().map(|v| v[c]).collect()));
            }
        }
        if let Some(n) = &self.samples {
            channels.push(channel("samples", n.clone()));
        }
        for (name, values) in &self.extra {
            channels.push(channel(name, values.clone()));
        }
        for (name, values) in &self.words {
            channels.push(AnyChannel::new(
                name.as_str(),
                FlatSamples::U32(values.clone()),
            ));
        }
        let mut attributes = LayerAttributes::default();
        for (k, v) in &self.attributes {
            attributes.other.insert(
                Text::from(k.as_str()),
                AttributeValue::Text(Text::from(v.as_str())),
            );
        }
        let layer = Layer::new(
            (self.width, self.height),
            attributes,
            Encoding::FAST_LOSSLESS,
            AnyChannels::sort(SmallVec::from_vec(channels)),
        );
        write_atomic(path, |tmp| {
            Ok(Image::from_layer(layer).write().to_file(tmp)?)
        })
    }

    pub fn read_exr(path: &Path) -> Result<RgbImage> {
        super::check_input(path, "an EXR image")?;
        // The header first: a declared size beyond any image of ours is refused before its
        // pixels are allocated.
        let meta = exr::meta::MetaData::read_from_file(path, false)
            .map_err(|e| anyhow!("cannot read {} as EXR: {e}", path.display()))?;
        for h in &meta.headers {
            let (w, hgt) = (h.layer_size.width(), h.layer_size.height());
            let values = w as u64 * hgt as u64 * h.channels.list.len() as u64;
            if w > MAX_SIDE || hgt > MAX_SIDE || values > MAX_VALUES {
                bail!(
                    "{}: its header declares {w}x{hgt} pixels of {} channels; nulltrack reads at \
                     most {MAX_SIDE} a side and {MAX_VALUES} values in all",
                    path.display(),
                    h.channels.list.len()
                );
            }
        }
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_file(path)
            .map_err(|e| anyhow!("cannot read {} as EXR: {e}", path.display()))?;
        let layer = image.layer_data;
        let (width, height) = (layer.size.width(), layer.size.height());
        let find = |name: &str| -> Option<Vec<f32>> {
            layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.to_string() == name)
                .map(|c| c.sample_data.values_as_f32().collect())
        };
        let rgb3 = |names: [&str; 3]| -> Option<Vec<Vec3>> {
            let (r, g, b) = (find(names[0])?, find(names[1])?, find(names[2])?);
            Some((0..r.len()).map(|i| Vec3::new(r[i], g[i], b[i])).collect())
        };
        let Some(rgb) = rgb3(["R", "G", "B"]) else {
            bail!("{}: no R, G, B channels", path.display());
        };
        let attributes = layer
            .attributes
            .other
            .iter()
            .filter_map(|(k, v)| match v {
                AttributeValue::Text(t) => Some((k.to_string(), t.to_string())),
                _ => None,
            })
            .collect();
        let (mut extra, mut words) = (Vec::new(), Vec::new());
        for c in &layer.channel_data.list {
            let name = c.name.to_string();
            if KNOWN.contains(&name.as_str()) {
                continue;
            }
            match &c.sample_data {
                FlatSamples::U32(v) => words.push((name, v.clone())),
                other => extra.push((name, other.values_as_f32().collect())),
            }
        }
        Ok(RgbImage {
            width,
            height,
            rgb,
            variance: rgb3(["variance.R", "variance.G", "variance.B"]),
            samples: find("samples"),
            extra,
            words,
            attributes,
        })
    }

    /// An 8-bit sRGB preview; `exposure` in stops.
    pub fn write_png(&self, path: &Path, exposure: f32) -> Result<()> {
        let scale = 2f32.powf(exposure);
        let encode = |v: f32| {
            let v = (v * scale).clamp(0.0, 1.0);
            let s = if v <= 0.0031308 {
                12.92 * v
            } else {
                1.055 * v.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0 + 0.5) as u8
        };
        let bytes: Vec<u8> = self
            .rgb
            .iter()
            .flat_map(|p| [encode(p.x), encode(p.y), encode(p.z)])
            .collect();
        write_atomic(path, |tmp| {
            let file = std::fs::File::create(tmp)?;
            let mut enc = png::Encoder::new(
                std::io::BufWriter::new(file),
                self.width as u32,
                self.height as u32,
            );
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            let mut w = enc.write_header()?;
            w.write_image_data(&bytes)?;
            w.finish()?;
            Ok(())
        })
    }
}
