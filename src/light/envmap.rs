//! HDR environment maps: a lat-long (equirectangular) EXR of linear RGB radiance around the
//! scene, piecewise constant per pixel, and sampled in proportion to each pixel's brightest
//! channel times its solid angle (a marginal distribution over rows, a conditional one within
//! each row), so next-event estimation finds the bright parts of the sky.
//!
//! Orientation follows Blender's world textures (Cycles' `u = 0.5 - atan2(y, x) / 2 pi`):
//! with `up` the zenith (the image's top row), the image's centre column looks along the
//! frame's +x axis and u grows clockwise seen from above (towards +y at u = 0.25, -x at the
//! image's left and right edges); `rotate` turns the map about `up` by that many degrees
//! (anticlockwise seen from above). The frame's x axis is the world's x made perpendicular to
//! `up` (the world's y where `up` is nearly x); its y axis is `up` x x.

use anyhow::{Result, bail};
use glam::Vec3;
use std::f32::consts::{PI, TAU};
use std::path::Path;

/// A piecewise-constant distribution over `n` equal bins of [0, 1).
#[derive(Clone, Debug)]
struct Distribution {
    /// The cumulative weights, `cdf[0] = 0`, `cdf[n] = 1`.
    cdf: Vec<f32>,
    /// The sum of the weights before normalising.
    total: f64,
}

impl Distribution {
    fn new(weights: &[f32]) -> Distribution {
        let total: f64 = weights.iter().map(|w| *w as f64).sum();
        let mut cdf = Vec::with_capacity(weights.len() + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for w in weights {
            acc += *w as f64;
            cdf.push(if total > 0.0 {
                (acc / total) as f32
            } else {
                0.0
            });
        }
        Distribution { cdf, total }
    }

    fn len(&self) -> usize {
        self.cdf.len() - 1
    }

    /// The probability of bin `i`.
    fn mass(&self, i: usize) -> f32 {
        self.cdf[i + 1] - self.cdf[i]
    }

    /// A bin by its probability, and where `u` falls within it (in [0, 1)).
    fn sample(&self, u: f32) -> (usize, f32) {
        let i = self
            .cdf
            .partition_point(|c| *c <= u)
            .saturating_sub(1)
            .min(self.len() - 1);
        let m = self.mass(i);
        let f = if m > 0.0 {
            ((u - self.cdf[i]) / m).clamp(0.0, 0.99999994)
        } else {
            0.5
        };
        (i, f)
    }
}

#[derive(Clone, Debug)]
pub struct EnvMap {
    pub width: usize,
    pub height: usize,
    /// Row by row from the top (the zenith), in the map's units times the scene's `radiance`.
    pixels: Vec<Vec3>,
    /// The map's frame: x, y and up.
    frame: [Vec3; 3],
    rows: Distribution,
    columns: Vec<Distribution>,
}

/// The brightest pixel a map may hold (a sun disc in an HDR sky is about 1e5; beyond this
/// the squares of the samples leave f32, and the image's variance with them).
const MAX_RADIANCE: f32 = 1e9;

impl EnvMap {
    /// From pixels (row by row from the top), checked: finite, non-negative, width twice the
    /// height; `what` names them in errors. The radiance is the pixels times `scale`.
    pub fn new(
        what: &str,
        (width, height): (usize, usize),
        pixels: Vec<Vec3>,
        up: Vec3,
        rotate_degrees: f32,
        scale: Vec3,
    ) -> Result<EnvMap> {
        if height == 0 || width != 2 * height {
            bail!(
                "{what}: a lat-long environment map is twice as wide as it is high (got {width}x{height})"
            );
        }
        if let Some(i) = pixels
            .iter()
            .position(|p| !p.is_finite() || p.min_element() < 0.0 || p.max_element() > MAX_RADIANCE)
        {
            bail!(
                "{what}: pixel ({}, {}) is {} (an environment map's radiance must be finite, non-negative and at most {MAX_RADIANCE:e})",
                i % width,
                i / width,
                pixels[i]
            );
        }
        let pixels: Vec<Vec3> = pixels.into_iter().map(|p| p * scale).collect();
        let up = up.normalize();
        let x0 = if up.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
        let x0 = (x0 - up * up.dot(x0)).normalize();
        let y0 = up.cross(x0);
        let (s, c) = rotate_degrees.to_radians().sin_cos();
        let frame = [c * x0 + s * y0, -s * x0 + c * y0, up];
        let mut row_weights = Vec::with_capacity(height);
        let mut columns = Vec::with_capacity(height);
        for r in 0..height {
            let sin = (PI * (r as f32 + 0.5) / height as f32).sin();
            let weights: Vec<f32> = pixels[r * width..(r + 1) * width]
                .iter()
                .map(|p| p.max_element() * sin)
                .collect();
            let d = Distribution::new(&weights);
            row_weights.push(d.total as f32);
            columns.push(d);
        }
        Ok(EnvMap {
            width,
            height,
            pixels,
            frame,
            rows: Distribution::new(&row_weights),
            columns,
        })
    }

    /// Reads a lat-long EXR (its R, G, B channels).
    pub fn load(path: &Path, up: Vec3, rotate_degrees: f32, scale: Vec3) -> Result<EnvMap> {
        let img = crate::files::image::RgbImage::read_exr(path)?;
        let what = format!("environment.map {}", path.display());
        EnvMap::new(
            &what,
            (img.width, img.height),
            img.rgb,
            up,
            rotate_degrees,
            scale,
        )
    }

    /// Whether nothing in the map is bright (sampling it would find nothing).
    pub fn is_black(&self) -> bool {
        self.rows.total <= 0.0
    }

    /// The map's coordinates (u, v in [0, 1), v down from the zenith) of direction `w`.
    fn uv(&self, w: Vec3) -> (f32, f32) {
        let [fx, fy, up] = self.frame;
        let (x, y, z) = (w.dot(fx), w.dot(fy), w.dot(up).clamp(-1.0, 1.0));
        let u = 0.5 - y.atan2(x) / TAU;
        (u.rem_euclid(1.0), z.acos() / PI)
    }

    fn pixel(&self, u: f32, v: f32) -> usize {
        let c = ((u * self.width as f32) as usize).min(self.width - 1);
        let r = ((v * self.height as f32) as usize).min(self.height - 1);
        r * self.width + c
    }

    /// The radiance arriving from direction `w` (pointing away from the scene).
    #[inline]
    pub fn radiance(&self, w: Vec3) -> Vec3 {
        let (u, v) = self.uv(w);
        self.pixels[self.pixel(u, v)]
    }

    /// The sampling density of direction `w` over solid angle.
    pub fn pdf(&self, w: Vec3) -> f32 {
        let (u, v) = self.uv(w);
        let i = self.pixel(u, v);
        let (r, c) = (i / self.width, i % self.width);
        let sin = (PI * v).sin();
        if sin <= 0.0 {
            return 0.0;
        }
        let p = self.rows.mass(r) * self.columns[r].mass(c) * (self.width * self.height) as f32;
        p / (2.0 * PI * PI * sin)
    }

    /// A direction in proportion to brightness times solid angle, with its density.
    pub fn sample(&self, u1: f32, u2: f32) -> (Vec3, f32) {
        let (r, fr) = self.rows.sample(u1);
        let (c, fc) = self.columns[r].sample(u2);
        let u = (c as f32 + fc) / self.width as f32;
        let v = (r as f32 + fr) / self.height as f32;
        let (sin_t, cos_t) = (PI * v).sin_cos();
        let (sin_p, cos_p) = (TAU * (0.5 - u)).sin_cos();
        let [fx, fy, up] = self.frame;
        let w = (sin_t * cos_p * fx + sin_t * sin_p * fy + cos_t * up).normalize();
        let p = self.rows.mass(r) * self.columns[r].mass(c) * (self.width * self.height) as f32;
        (w, p / (2.0 * PI * PI * sin_t.max(1e-7)))
    }
}
