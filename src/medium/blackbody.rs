//! Blackbody emission: the radiance of a blackbody at a temperature, as linear Rec.709 RGB.
//!
//! Normalised as Cycles' Principled Volume does at blackbody intensity 1: the total radiance
//! `sigma T^4 / pi` (Stefan-Boltzmann, the integral of Planck's law over all wavelengths), in
//! units of 1e-6 W m^-2 sr^-1 (so 1500 K gives 0.09, 3000 K 1.46), times the colour of
//! Planck's spectrum at that temperature, normalised to luminance 1. The colour integrates
//! Planck's law against the CIE 1931 colour matching functions (the CIE's table every 5 nm,
//! [`crate::medium::cie1931`]) and maps XYZ to linear Rec.709 (D65). Deep red lies outside
//! Rec.709's gamut: blue comes out negative below about 1900 K (-0.006 at 1500 K against
//! 0.3 in red). [`radiance`] clamps such channels to 0; [`radiance_signed`] keeps them, as
//! Cycles' Principled Volume emits them (the emission's Blender look). Cycles' blackbody (3.4
//! and 5.3 alike) is a fit of the same integral: rendered as an emitting slab it agrees with
//! this one within 0.1% per channel from 1200 K to 12000 K (2% in the green at 1000 K, where
//! green is 1% of red).
//! Colours come from a table every 10 K up to 20000 K, interpolated; beyond it, the colour
//! barely changes and is held.

use crate::medium::cie1931;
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

/// CIE XYZ of Planck's spectrum at `t` kelvin (unnormalised): the sum over the CIE 1931
/// table, 360–830 nm every 5 nm.
pub fn xyz(t: f64) -> [f64; 3] {
    let mut s = [0.0; 3];
    for (i, w) in cie1931::CMF.iter().enumerate() {
        let nm = (cie1931::FIRST_NM + cie1931::STEP_NM * i as u32) as f64;
        let b = planck(nm * 1e-9, t);
        for c in 0..3 {
            s[c] += b * w[c];
        }
    }
    s
}

/// The colour of a blackbody at `t` kelvin, linear Rec.709, luminance 1 (channels outside the
/// gamut negative).
pub fn color_exact(t: f64) -> Vec3 {
    let [x, y, z] = xyz(t);
    let (x, y, z) = (x / y, 1.0, z / y);
    Vec3::new(
        (3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z) as f32,
        (-0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z) as f32,
        (0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z) as f32,
    )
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

/// Emitted radiance of a blackbody at `t` kelvin (0 for `t <= 0`), with the channels outside
/// Rec.709's gamut negative, as Cycles emits them.
#[inline]
pub fn radiance_signed(t: f32) -> Vec3 {
    if t > 0.0 {
        color(t) * total_radiance(t)
    } else {
        Vec3::ZERO
    }
}

/// Emitted radiance of a blackbody at `t` kelvin, the channels below 0 clamped to 0.
#[inline]
pub fn radiance(t: f32) -> Vec3 {
    radiance_signed(t).max(Vec3::ZERO)
}
