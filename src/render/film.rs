//! The film: per pixel, the sum and sum of squares of its radiance samples, so every image
//! carries its own error estimate (the variance of each pixel's mean).

use glam::{DVec3, Vec3};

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
}

impl Film {
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            pixels: vec![Pixel::default(); (width * height) as usize],
        }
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
