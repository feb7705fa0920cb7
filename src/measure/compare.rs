//! `nulltrack compare`: the error of one image against another (MSE, relMSE, and where
//! variance channels exist, the mean squared z-score), and an error heat map.

use crate::files::image::RgbImage;
use crate::film::Film;
use anyhow::{Result, bail};
use glam::Vec3;

/// Errors of `a` against reference `b`, averaged over pixels and channels.
#[derive(Clone, Copy, Debug)]
pub struct ImageError {
    pub mse: f64,
    /// Mean of (a - b)^2 / (b^2 + 1e-2), the relative MSE of the rendering literature.
    pub rel_mse: f64,
    /// Mean of (a - b)^2 / (var_a + var_b) where variances are known; a value near 1 means
    /// the images agree within their noise.
    pub mean_z2: Option<f64>,
}

/// The denominator offset of relMSE, so that black pixels do not dominate.
pub const REL_EPS: f64 = 1e-2;

/// relMSE of `a` against `b` beyond what both films' own noise explains: the mean over pixels
/// and channels of `((a - b)^2 - var_a - var_b) / (b^2 + 0.01)`, with each film's variance of
/// its mean. An unbiased estimate of the squared relative bias (it can come out below 0).
pub fn excess_rel_mse(a: &Film, b: &Film) -> f64 {
    let (ma, mb, va, vb) = (a.mean(), b.mean(), a.variance(), b.variance());
    let mut sum = 0.0;
    for i in 0..ma.len() {
        for c in 0..3 {
            let d = (ma[i][c] - mb[i][c]) as f64;
            let noise = (va[i][c] + vb[i][c]) as f64;
            sum += (d * d - noise) / ((mb[i][c] as f64).powi(2) + REL_EPS);
        }
    }
    sum / (ma.len() * 3) as f64
}

/// MSE and relMSE of `rgb` against `reference`, over pixels and channels.
pub fn errors(rgb: &[Vec3], reference: &[Vec3]) -> (f64, f64) {
    let (mut mse, mut rel) = (0.0, 0.0);
    for (a, b) in rgb.iter().zip(reference) {
        for c in 0..3 {
            let d = (a[c] - b[c]) as f64;
            mse += d * d;
            rel += d * d / ((b[c] as f64).powi(2) + REL_EPS);
        }
    }
    let n = (rgb.len() * 3) as f64;
    (mse / n, rel / n)
}

pub fn image_error(a: &RgbImage, b: &RgbImage) -> Result<ImageError> {
    if (a.width, a.height) != (b.width, b.height) {
        bail!(
            "images differ in size: {}x{} and {}x{}",
            a.width,
            a.height,
            b.width,
            b.height
        );
    }
    let (mse, rel_mse) = errors(&a.rgb, &b.rgb);
    let mut z2 = 0.0;
    // A missing variance is taken equal to the other image's (same estimator and spp).
    let var = |i: usize| -> Option<Vec3> {
        match (&a.variance, &b.variance) {
            (Some(va), Some(vb)) => Some(va[i] + vb[i]),
            (Some(v), None) | (None, Some(v)) => Some(v[i] * 2.0),
            (None, None) => None,
        }
    };
    let mut z_count = 0usize;
    for i in 0..a.rgb.len() {
        for c in 0..3 {
            let d = (a.rgb[i][c] - b.rgb[i][c]) as f64;
            if let Some(v) = var(i).map(|v| v[c] as f64).filter(|v| *v > 0.0) {
                z2 += d * d / v;
                z_count += 1;
            }
        }
    }
    Ok(ImageError {
        mse,
        rel_mse,
        mean_z2: (z_count > 0).then(|| z2 / z_count as f64),
    })
}

/// A heat map of the per-pixel relative squared error (black 0, through red, to white at
/// `scale` and above).
pub fn heat_map(a: &RgbImage, b: &RgbImage, scale: f32) -> RgbImage {
    let rgb = a
        .rgb
        .iter()
        .zip(&b.rgb)
        .map(|(x, y)| {
            let d = (*x - *y) * (*x - *y) / (*y * *y + Vec3::splat(REL_EPS as f32));
            let e = (d.element_sum() / 3.0 / scale).clamp(0.0, 1.0);
            Vec3::new(
                (3.0 * e).min(1.0),
                (3.0 * e - 1.0).clamp(0.0, 1.0),
                (3.0 * e - 2.0).clamp(0.0, 1.0),
            )
        })
        .collect();
    RgbImage {
        width: a.width,
        height: a.height,
        rgb,
        ..Default::default()
    }
}

/// A block's difference of this fraction of its radiance counts as one standard deviation
/// in [`agreement`]'s z-scores, whatever the blocks' variances: below it two images look the
/// same. Without it a block of sky behind the thinnest fringe of a medium, where one render
/// happened to sample nothing in 64 samples (a variance of 0) and the other a little (the
/// fireball's faint glow: differences of 3e-8 on 0.015), scored a z^2 of thousands.
const INVISIBLE: f64 = 1e-3;

/// How two films of the same scene agree, beyond their noise: the ratio of their mean
/// radiance (with its standard error), and over `block`-pixel square blocks (which average
/// away most of the per-pixel noise and leave bias visible) the relMSE of the block means
/// and their mean squared z-score (about 1 for two unbiased renders; the variance floored
/// at `INVISIBLE` of the block's radiance).
#[derive(Clone, Copy, Debug)]
pub struct Agreement {
    pub mean_ratio: f64,
    /// The standard error of `mean_ratio`, from both films' variances.
    pub mean_ratio_se: f64,
    pub block_rel_mse: f64,
    pub block_z2: f64,
    /// The standard error of `block_z2`, from the spread of the blocks' z^2.
    pub block_z2_se: f64,
    /// How many blocks `block_z2` averages.
    pub blocks: usize,
}

/// The mean radiance over the pixels `(x, y)` with `x < w`, `y < h` that `block_of` maps
/// to each of `blocks` blocks (and channels), and that mean's variance (channels taken as
/// fully correlated, which can only overstate it).
fn block_means(
    f: &Film,
    (w, h): (u32, u32),
    blocks: usize,
    block_of: impl Fn(u32, u32) -> usize,
) -> Vec<(f64, f64)> {
    let mut out = vec![(0.0, 0.0, 0.0); blocks];
    for y in 0..h {
        for x in 0..w {
            let p = &f.pixels[(y * f.width + x) as usize];
            let sd: f64 = p
                .variance_of_mean()
                .to_array()
                .iter()
                .map(|v| v.sqrt())
                .sum();
            let b = &mut out[block_of(x, y)];
            (b.0, b.1, b.2) = (b.0 + p.mean().element_sum(), b.1 + sd * sd, b.2 + 3.0);
        }
    }
    out.iter().map(|(m, v, n)| (m / n, v / (n * n))).collect()
}

pub fn agreement(a: &Film, b: &Film, block: u32) -> Agreement {
    let whole = |f: &Film| block_means(f, (f.width, f.height), 1, |_, _| 0)[0];
    let blocks = |f: &Film| {
        let (bw, bh) = (f.width / block, f.height / block);
        block_means(f, (bw * block, bh * block), (bw * bh) as usize, |x, y| {
            ((y / block) * bw + x / block) as usize
        })
    };
    let ((ma, va), (mb, vb)) = (whole(a), whole(b));
    let (ba, bb) = (blocks(a), blocks(b));
    let mut rel = 0.0;
    let mut z2s = Vec::with_capacity(ba.len());
    for ((ma, va), (mb, vb)) in ba.iter().zip(&bb) {
        let d = ma - mb;
        rel += d * d / (mb * mb + REL_EPS);
        z2s.push(d * d / (va + vb + (INVISIBLE * mb).powi(2)).max(1e-30));
    }
    let n = ba.len().max(1) as f64;
    let z2 = z2s.iter().sum::<f64>() / n;
    let var = z2s.iter().map(|z| (z - z2).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    Agreement {
        mean_ratio: ma / mb,
        mean_ratio_se: (va / (mb * mb) + vb * ma * ma / mb.powi(4)).sqrt(),
        block_rel_mse: rel / n,
        block_z2: z2,
        block_z2_se: (var / n).sqrt(),
        blocks: ba.len(),
    }
}
