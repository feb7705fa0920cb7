//! Deterministic optical depth, `tau = integral of sigma_t(o + t d) dt`, by adaptive Simpson
//! quadrature: the ground truth that transmittance estimators are tested against.

use glam::Vec3;

/// Integrates `f` over [a, b] to about `tol` (absolute), refining where Simpson's rule on
/// halves disagrees with the whole (Richardson-corrected).
pub fn adaptive_simpson(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
    fn step(
        f: &mut impl FnMut(f64) -> f64,
        a: f64,
        b: f64,
        fa: f64,
        fm: f64,
        fb: f64,
        whole: f64,
        tol: f64,
        depth: u32,
    ) -> f64 {
        let m = 0.5 * (a + b);
        let (lm, rm) = (0.5 * (a + m), 0.5 * (m + b));
        let (flm, frm) = (f(lm), f(rm));
        let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
        let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
        let err = left + right - whole;
        if depth == 0 || err.abs() <= 15.0 * tol {
            return left + right + err / 15.0;
        }
        step(f, a, m, fa, flm, fm, left, tol / 2.0, depth - 1)
            + step(f, m, b, fm, frm, fb, right, tol / 2.0, depth - 1)
    }
    // Start from many panels so that narrow features are not skipped.
    let panels = 64;
    let h = (b - a) / panels as f64;
    (0..panels)
        .map(|i| {
            let (x0, x1) = (a + i as f64 * h, a + (i + 1) as f64 * h);
            let (f0, fm, f1) = (f(x0), f(0.5 * (x0 + x1)), f(x1));
            step(
                f,
                x0,
                x1,
                f0,
                fm,
                f1,
                h / 6.0 * (f0 + 4.0 * fm + f1),
                tol / panels as f64,
                24,
            )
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
