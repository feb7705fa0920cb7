//! Deterministic optical depth, `tau = integral of sigma_t(o + t d) dt`, by adaptive Simpson
//! quadrature: the ground truth that transmittance estimators are tested against.

use glam::Vec3;

/// An interval with its end and middle values and its Simpson estimate.
#[derive(Clone, Copy)]
struct Panel {
    a: f64,
    b: f64,
    fa: f64,
    fm: f64,
    fb: f64,
}

impl Panel {
    fn new(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, fa: f64, fb: f64) -> Panel {
        Panel {
            a,
            b,
            fa,
            fm: f(0.5 * (a + b)),
            fb,
        }
    }

    fn simpson(&self) -> f64 {
        (self.b - self.a) / 6.0 * (self.fa + 4.0 * self.fm + self.fb)
    }

    /// Refines where Simpson's rule on the halves disagrees with the whole
    /// (Richardson-corrected).
    fn integrate(self, f: &mut impl FnMut(f64) -> f64, tol: f64, depth: u32) -> f64 {
        let m = 0.5 * (self.a + self.b);
        let left = Panel::new(f, self.a, m, self.fa, self.fm);
        let right = Panel::new(f, m, self.b, self.fm, self.fb);
        let (l, r) = (left.simpson(), right.simpson());
        let err = l + r - self.simpson();
        if depth == 0 || err.abs() <= 15.0 * tol {
            return l + r + err / 15.0;
        }
        left.integrate(f, tol / 2.0, depth - 1) + right.integrate(f, tol / 2.0, depth - 1)
    }
}

/// Integrates `f` over [a, b] to about `tol` (absolute).
pub fn adaptive_simpson(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
    // Start from many panels so that narrow features are not skipped.
    let panels = 64;
    let h = (b - a) / panels as f64;
    (0..panels)
        .map(|i| {
            let (x0, x1) = (a + i as f64 * h, a + (i + 1) as f64 * h);
            let (f0, f1) = (f(x0), f(x1));
            Panel::new(f, x0, x1, f0, f1).integrate(f, tol / panels as f64, 24)
        })
        .sum()
}

/// The optical depth of `sigma` along `o + t d` for t in [t0, t1].
pub fn optical_depth(
    mut sigma: impl FnMut(Vec3) -> f64,
    o: Vec3,
    d: Vec3,
    t0: f32,
    t1: f32,
    tol: f64,
) -> f64 {
    adaptive_simpson(&mut |t| sigma(o + d * t as f32), t0 as f64, t1 as f64, tol)
}
