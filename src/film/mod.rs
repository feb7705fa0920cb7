//! The film: per pixel, the sum and sum of squares of its radiance samples, so every image
//! carries its own error estimate (the variance of each pixel's mean); and the sums of its
//! layers (alpha, light layers, albedo, depth: `film::layers`).

pub mod layers;

use glam::{DVec3, Vec3};
use layers::Layers;

#[derive(Clone, Copy, Debug, Default)]
pub struct Pixel {
    pub sum: DVec3,
    pub sum_sq: DVec3,
    pub count: u32,
}

impl Pixel {
    pub fn add(&mut self, l: Vec3) {
        let l = l.as_dvec3();
        self.sum += l;
        self.sum_sq += l * l;
        self.count += 1;
    }

    pub fn mean(&self) -> DVec3 {
        if self.count == 0 {
            DVec3::ZERO
        } else {
            self.sum / self.count as f64
        }
    }

    /// The variance of the mean: the samples' unbiased variance over their count.
    pub fn variance_of_mean(&self) -> DVec3 {
        let n = self.count as f64;
        if self.count < 2 {
            return DVec3::ZERO;
        }
        let m = self.sum / n;
        ((self.sum_sq / n - m * m) * (n / (n - 1.0))).max(DVec3::ZERO) / n
    }
}

#[derive(Clone, Debug, Default)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Pixel>,
    pub layers: Layers,
    /// Per pixel, `layers.sums()` sums (pixel after pixel).
    pub sums: Vec<f64>,
}

impl Film {
    /// A film of the beauty and alpha.
    pub fn new(width: u32, height: u32) -> Film {
        Film::with_layers(width, height, Layers::default())
    }

    pub fn with_layers(width: u32, height: u32, layers: Layers) -> Film {
        let n = (width * height) as usize;
        Film {
            width,
            height,
            pixels: vec![Pixel::default(); n],
            sums: vec![0.0; n * layers.sums()],
            layers,
        }
    }

    /// The same film, empty.
    pub fn empty_like(&self) -> Film {
        Film::with_layers(self.width, self.height, self.layers.clone())
    }

    /// Adds the sums of `other` (a film of the same size and layers).
    pub fn add(&mut self, other: &Film) {
        for (m, q) in self.pixels.iter_mut().zip(&other.pixels) {
            m.sum += q.sum;
            m.sum_sq += q.sum_sq;
            m.count += q.count;
        }
        for (a, b) in self.sums.iter_mut().zip(&other.sums) {
            *a += b;
        }
    }

    /// Each layer's channels as written (full names, e.g. `sun_direct.R`), with their values
    /// per pixel.
    pub fn layer_channels(&self) -> Vec<(String, Vec<f32>)> {
        let k = self.layers.sums().max(1);
        let names: Vec<String> = self.layers.0.iter().flat_map(|l| l.channels()).collect();
        let mut values = vec![Vec::with_capacity(self.pixels.len()); names.len()];
        for (p, sums) in self.pixels.iter().zip(self.sums.chunks(k)) {
            let mut c = 0;
            for (layer, s) in self.layers.split(sums) {
                let n = layer.channel_count();
                layer.write_values(s, p.count, &mut values[c..c + n]);
                c += n;
            }
        }
        names.into_iter().zip(values).collect()
    }

    pub fn mean(&self) -> Vec<Vec3> {
        self.pixels.iter().map(|p| p.mean().as_vec3()).collect()
    }

    pub fn variance(&self) -> Vec<Vec3> {
        self.pixels
            .iter()
            .map(|p| p.variance_of_mean().as_vec3())
            .collect()
    }

    pub fn samples_per_pixel(&self) -> u32 {
        self.pixels.first().map_or(0, |p| p.count)
    }
}
