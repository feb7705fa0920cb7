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
