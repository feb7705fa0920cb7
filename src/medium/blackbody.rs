//! Blackbody emission: the radiance of a blackbody at a temperature, as linear Rec.709 RGB.
//!
//! Normalised as Cycles' Principled Volume does at blackbody intensity 1: the total radiance
//! `sigma T^4 / pi` (Stefan-Boltzmann, the integral of Planck's law over all wavelengths), in
//! units of 1e-6 W m^-2 sr^-1 (so 1500 K gives 0.09, 3000 K 1.46), times the colour of
//! Planck's spectrum at that temperature, normalised to luminance 1. The colour integrates
//! Planck's law against the CIE 1931 colour matching functions (the multi-lobe fit of Wyman,
//! Sloan and Shirley 2013) and maps XYZ to linear Rec.709 (D65); channels below 0 (deep red
//! at low temperatures lies outside the gamut) are clamped to 0. Colours come from a table
//! every 10 K up to 20000 K, interpolated; beyond it, the colour barely changes and is held.

use glam::Vec3;
use std::sync::OnceLock;

const H: f64 = 6.626_070_15e-34;
const C: f64 = 2.997_924_58e8;
const K: f64 = 1.380_649e-23;
/// Stefan-Boltzmann's constant, W m^-2 K^-4.
pub const STEFAN_BOLTZMANN: f64 = 5.670_374_419e-8;

/// Planck's law: spectral radiance (W m^-2 sr^-1 m^-1) at wavelength `lambda` (m).
pub fn planck(lambda: f64, t: f64) -> f64 {
    2.0 * H * C * C / lambda.powi(5) / ((H * C / (lambda * K * t)).exp_m1())
}

/// The total radiance `sigma T^4 / pi`, in units of 1e-6 W m^-2 sr^-1.
pub fn total_radiance(t: f32) -> f32 {
    (STEFAN_BOLTZMANN / std::f64::consts::PI * (t as f64).powi(4) * 1e-6) as f32
}

/// One lobe of the fit: a Gaussian with different widths left and right of its mean.
fn lobe(x: f64, mean: f64, left: f64, right: f64) -> f64 {
    let s = if x < mean { left } else { right };
    (-0.5 * ((x - mean) / s).powi(2)).exp()
}

/// The CIE 1931 2-degree colour matching functions at `nm` nanometres (Wyman et al.'s fit).
pub fn cie_xyz_bar(nm: f64) -> [f64; 3] {
    [
        1.056 * lobe(nm, 599.8, 37.9, 31.0) + 0.362 * lobe(nm, 442.0, 16.0, 26.7)
            - 0.065 * lobe(nm, 501.1, 20.4, 26.2),
        0.821 * lobe(nm, 568.8, 46.9, 40.5) + 0.286 * lobe(nm, 530.9, 16.3, 31.1),
        1.217 * lobe(nm, 437.0, 11.8, 36.0) + 0.681 * lobe(nm, 459.0, 26.0, 13.8),
    ]
}

/// CIE XYZ of Planck's spectrum at `t` kelvin (unnormalised), 360–830 nm every 1 nm.
pub fn xyz(t: f64) -> [f64; 3] {
    let mut s = [0.0; 3];
    for nm in 360..=830 {
        let b = planck(nm as f64 * 1e-9, t);
        let w = cie_xyz_bar(nm as f64);
        for c in 0..3 {
            s[c] += b * w[c];
        }
    }
    s
}

/// The colour of a blackbody at `t` kelvin, linear Rec.709, luminance 1 (before clamping
/// the channels that fall below 0).
pub fn color_exact(t: f64) -> Vec3 {
    let [x, y, z] = xyz(t);
    let (x, y, z) = (x / y, 1.0, z / y);
    Vec3::new(
        (3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z) as f32,
        (-0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z) as f32,
        (0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z) as f32,
    )
    .max(Vec3::ZERO)
}

const STEP: f32 = 10.0;
const T_MIN: f32 = 500.0;
const T_MAX: f32 = 20000.0;

fn table() -> &'static [Vec3] {
    static TABLE: OnceLock<Vec<Vec3>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let n = ((T_MAX - T_MIN) / STEP) as usize + 1;
        (0..n)
            .map(|i| color_exact((T_MIN + i as f32 * STEP) as f64))
            .collect()
    })
}

/// The colour at `t` kelvin from the table (held below 500 K, where the radiance is below
/// 1e-4 of 3000 K's, and above 20000 K).
pub fn color(t: f32) -> Vec3 {
    let table = table();
    let x = ((t.clamp(T_MIN, T_MAX) - T_MIN) / STEP).min((table.len() - 1) as f32);
    let i = (x as usize).min(table.len() - 2);
    let f = x - i as f32;
    table[i].lerp(table[i + 1], f)
}

/// Emitted radiance of a blackbody at `t` kelvin (0 for `t <= 0`).
#[inline]
pub fn radiance(t: f32) -> Vec3 {
    if t > 0.0 {
        color(t) * total_radiance(t)
    } else {
        Vec3::ZERO
    }
}
