//! The Henyey-Greenstein phase function, in terms of the cosine between the direction a path
//! travelled in and the direction it leaves in (g > 0 scatters forward).

use glam::Vec3;
use std::f32::consts::PI;

#[derive(Clone, Copy, Debug)]
pub struct HenyeyGreenstein {
    pub g: f32,
}

/// An orthonormal basis around unit `n` (Duff et al. 2017).
pub fn basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

impl HenyeyGreenstein {
    /// Density over solid angle for travel direction `d` turning into `w`.
    pub fn eval(&self, d: Vec3, w: Vec3) -> f32 {
        let g = self.g;
        let denom = 1.0 + g * g - 2.0 * g * d.dot(w);
        (1.0 - g * g) / (4.0 * PI * denom * denom.sqrt())
    }

    /// A new direction for a path travelling along `d`; its weight eval/pdf is exactly 1.
    pub fn sample(&self, d: Vec3, u1: f32, u2: f32) -> Vec3 {
        let g = self.g;
        let cos = if g.abs() < 1e-3 {
            1.0 - 2.0 * u1
        } else {
            let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u1);
            ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
        };
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let phi = 2.0 * PI * u2;
        let (t, b) = basis(d);
        (sin * phi.cos() * t + sin * phi.sin() * b + cos * d).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// |observed - expected| in units of the standard error of the mean.
    fn z(observed: f64, expected: f64, variance_of_mean: f64) -> f64 {
        (observed - expected) / variance_of_mean.sqrt().max(1e-12)
    }

    #[test]
    fn henyey_greenstein_is_normalised_and_samples_have_mean_cosine_g() {
        let mut rng = Rng::new(20, 0);
        let d = Vec3::new(0.3, -0.2, 0.9).normalize();
        for g in [-0.7f32, 0.0, 0.3, 0.9] {
            let hg = HenyeyGreenstein { g };
            // Integral of the density over the sphere, by quadrature in cos(theta).
            let n = 100_000;
            let integral: f64 = (0..n)
                .map(|i| {
                    let c = -1.0 + 2.0 * (i as f32 + 0.5) / n as f32;
                    let w = (c * d + (1.0 - c * c).sqrt() * basis(d).0).normalize();
                    hg.eval(d, w) as f64 * 2.0 * std::f64::consts::PI * 2.0 / n as f64
                })
                .sum();
            assert!((integral - 1.0).abs() < 1e-3, "g {g}: integral {integral}");
            let m = 200_000;
            let cosines: Vec<f64> = (0..m)
                .map(|_| hg.sample(d, rng.next_f32(), rng.next_f32()).dot(d) as f64)
                .collect();
            let mean = cosines.iter().sum::<f64>() / m as f64;
            let var = cosines.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
            let zs = z(mean, g as f64, var / m as f64);
            assert!(zs.abs() < 4.0, "g {g}: mean cosine {mean} (z = {zs})");
        }
    }
}
