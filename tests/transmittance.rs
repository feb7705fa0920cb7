//! The transmittance harness: every tracking estimator against exp(-tau) from deterministic
//! quadrature, through a density graph (a soft sphere times fbm), with bounding and
//! non-bounding majorants. Fixed seeds; z-score thresholds of 4.5 from each estimator's own
//! sample variance.

use glam::{UVec3, Vec3};
use nulltrack::field::spec::GraphSpec;
use nulltrack::field::{Field, FieldEval};
use nulltrack::majorant::grid::CellGrid;
use nulltrack::measure::quadrature::{adaptive_simpson, optical_depth};
use nulltrack::rng::Rng;
use nulltrack::tracking::Segment;
use nulltrack::tracking::{Extinction, free_flight, importance_ratio_tracking, ratio_tracking};

const Z: f64 = 4.5;

fn field() -> Field {
    let spec: GraphSpec = toml::from_str(
        r#"output = "m"
[nodes.ball]
kind = "sphere"
radius = 1.0
edge = 0.6
[nodes.noise]
kind = "fbm"
frequency = 2.0
octaves = 4
amplitude = 0.5
offset = 1.0
seed = 4
[nodes.m]
kind = "mul"
inputs = ["ball", "noise"]
"#,
    )
    .unwrap();
    Field::compile(&spec, std::path::Path::new(".")).unwrap()
}

/// sigma_t = scale * density along one ray, clamped to the majorant or not.
struct Ray<'a> {
    eval: FieldEval<'a>,
    scale: f32,
    o: Vec3,
    d: Vec3,
    clamp: bool,
}

impl Extinction for Ray<'_> {
    fn sigma(&mut self, t: f32, seg: &Segment) -> f32 {
        let s = self.scale * self.eval.eval(self.o + t * self.d).max(0.0);
        if self.clamp { s.min(seg.maj) } else { s }
    }
}

struct Case {
    o: Vec3,
    d: Vec3,
    t0: f32,
    t1: f32,
}

fn cases(field: &Field) -> Vec<Case> {
    let b = field.support();
    [
        (Vec3::new(-3.0, 0.1, 0.0), Vec3::X),
        (Vec3::new(-2.0, -2.5, 0.4), Vec3::new(0.6, 1.0, -0.1)),
        (Vec3::new(0.2, 0.3, -3.0), Vec3::new(0.05, -0.1, 1.0)),
    ]
    .into_iter()
    .map(|(o, d)| {
        let d = d.normalize();
        let (t0, t1) = b.intersect_ray(o, d).unwrap();
        Case { o, d, t0, t1 }
    })
    .collect()
}

/// Sample mean and the standard error of the mean.
fn mean_se(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

fn tau(field: &Field, scale: f32, c: &Case, clamp_to: Option<f32>) -> f64 {
    let mut e = field.evaluator();
    let clamp = clamp_to.unwrap_or(f32::INFINITY) as f64;
    optical_depth(
        |p| (scale as f64 * e.eval(p).max(0.0) as f64).min(clamp),
        c.o,
        c.d,
        c.t0,
        c.t1,
        1e-7,
    )
}

/// `runs` is (sample count, seed).
/// The integral of sigma_t^2 along the case's ray (the exponent of ratio tracking's variance).
fn sigma_squared_depth(f: &Field, scale: f32, c: &Case) -> f64 {
    let mut e = f.evaluator();
    optical_depth(
        |p| (scale as f64 * e.eval(p).max(0.0) as f64).powi(2),
        c.o,
        c.d,
        c.t0,
        c.t1,
        1e-7,
    )
}

fn estimates(
    field: &Field,
    scale: f32,
    c: &Case,
    maj: f32,
    clamp: bool,
    (n, seed): (usize, u64),
    estimator: &str,
) -> Vec<f64> {
    let mut ray = Ray {
        eval: field.evaluator(),
        scale,
        o: c.o,
        d: c.d,
        clamp,
    };
    let mut rng = Rng::new(seed, 0);
    let seg = Segment {
        t0: c.t0,
        t1: c.t1,
        maj,
        cell: 0,
    };
    (0..n)
        .map(|_| match estimator {
            "ratio" | "ratio, roulette" => {
                let rr = roulette(estimator);
                ratio_tracking(std::iter::once(seg), &mut rng, &mut ray, Vec3::ONE, rr).x as f64
            }
            "importance" | "importance, roulette" => {
                let once = std::iter::once(seg);
                let rr = roulette(estimator);
                importance_ratio_tracking(once, &mut rng, &mut ray, Vec3::ONE, rr).x as f64
            }
            _ => {
                // Escape indicator of (weighted) delta tracking, collisions absorbing.
                let f = free_flight(
                    std::iter::once(seg),
                    &mut rng,
                    &mut ray,
                    Vec3::ONE,
                    Vec3::ONE,
                );
                match f.hit {
                    None => f.weight.x as f64,
                    Some(_) => 0.0,
                }
            }
        })
        .collect()
}

/// The estimators with Russian roulette play it below this (the renderer's shadow rays'
/// threshold); the others walk to the end.
fn roulette(estimator: &str) -> f32 {
    if estimator.ends_with("roulette") {
        0.1
    } else {
        0.0
    }
}

const ESTIMATORS: [&str; 5] = [
    "delta",
    "ratio",
    "importance",
    "ratio, roulette",
    "importance, roulette",
];

fn max_sigma(field: &Field, scale: f32) -> f32 {
    field.range(&field.support()).unwrap().hi * scale
}

#[test]
fn quadrature_integrates_known_functions() {
    let v = adaptive_simpson(&mut |x| x.sin(), 0.0, std::f64::consts::PI, 1e-10);
    assert!((v - 2.0).abs() < 1e-9, "{v}");
    let v = adaptive_simpson(&mut |x| if x < 0.3 { 1.0 } else { 4.0 }, 0.0, 1.0, 1e-9);
    assert!((v - (0.3 + 2.8)).abs() < 1e-6, "a step: {v}");
}

#[test]
fn delta_and_ratio_tracking_with_a_bounding_majorant_estimate_exp_minus_tau() {
    let f = field();
    let scale = 3.0;
    let maj = max_sigma(&f, scale);
    for (i, c) in cases(&f).iter().enumerate() {
        let t = (-tau(&f, scale, c, None)).exp();
        for est in ESTIMATORS {
            let (m, se) = mean_se(&estimates(
                &f,
                scale,
                c,
                maj,
                true,
                (60_000, 40 + i as u64),
                est,
            ));
            assert!(
                (m - t).abs() < Z * se,
                "ray {i} {est}: {m} +- {se} vs T = {t}"
            );
        }
    }
}

#[test]
fn ratio_tracking_over_dda_segments_of_a_bound_grid_estimates_exp_minus_tau() {
    let f = field();
    let scale = 3.0;
    let grid = CellGrid::from_fn(
        f.support(),
        UVec3::splat(8),
        || (),
        |_, _, b| f.range(&b).unwrap().hi * scale,
    );
    for (i, c) in cases(&f).iter().enumerate() {
        let t = (-tau(&f, scale, c, None)).exp();
        let mut ray = Ray {
            eval: f.evaluator(),
            scale,
            o: c.o,
            d: c.d,
            clamp: true,
        };
        let mut rng = Rng::new(50 + i as u64, 0);
        let xs: Vec<f64> = (0..60_000)
            .map(|_| {
                ratio_tracking(
                    grid.walk(c.o, c.d, c.t0, c.t1),
                    &mut rng,
                    &mut ray,
                    Vec3::ONE,
                    0.0,
                )
                .x as f64
            })
            .collect();
        let (m, se) = mean_se(&xs);
        assert!((m - t).abs() < Z * se, "ray {i}: {m} +- {se} vs T = {t}");
        let xs: Vec<f64> = (0..60_000)
            .map(|_| {
                let walk = grid.walk(c.o, c.d, c.t0, c.t1);
                importance_ratio_tracking(walk, &mut rng, &mut ray, Vec3::ONE, 0.0).x as f64
            })
            .collect();
        let (m, se) = mean_se(&xs);
        assert!(
            (m - t).abs() < Z * se,
            "ray {i} importance: {m} +- {se} vs T = {t}"
        );
    }
}

#[test]
fn clamped_tracking_with_a_non_bounding_majorant_keeps_the_clamped_mediums_bias() {
    let f = field();
    let scale = 3.0;
    let maj = 0.4 * max_sigma(&f, scale);
    let c = &cases(&f)[0];
    let (t, t_clamped) = (
        (-tau(&f, scale, c, None)).exp(),
        (-tau(&f, scale, c, Some(maj))).exp(),
    );
    for est in ESTIMATORS {
        let (m, se) = mean_se(&estimates(&f, scale, c, maj, true, (60_000, 60), est));
        assert!(
            (m - t_clamped).abs() < Z * se,
            "{est}: {m} +- {se} vs clamped T = {t_clamped}"
        );
        assert!(
            (m - t) > 10.0 * se,
            "{est}: biased towards transparency: {m} vs T = {t}"
        );
    }
}

#[test]
fn unclamped_estimators_are_unbiased_and_ratio_tracking_variance_follows_theory() {
    let f = field();
    let scale = 2.0;
    let c = &cases(&f)[0];
    let t = (-tau(&f, scale, c, None)).exp();
    // Choose the majorant so that the integral of sigma^2 / maj is 2.5.
    let sq = sigma_squared_depth(&f, scale, c);
    let maj = (sq / 2.5) as f32;
    assert!(maj < max_sigma(&f, scale), "the majorant does not bound");
    let (m, se) = mean_se(&estimates(&f, scale, c, maj, false, (400_000, 70), "ratio"));
    assert!(
        (m - t).abs() < Z * se,
        "unclamped ratio: {m} +- {se} vs T = {t}"
    );
    let (rel, rel_se, predicted) = relative_variance(&f, scale, c, maj, 400_000, 70);
    assert!(
        (rel - predicted).abs() < Z * rel_se + 0.01 * predicted,
        "relative variance {rel} +- {rel_se} vs exp(int sigma^2/maj) - 1 = {predicted}"
    );
    let (m, se) = mean_se(&estimates(
        &f,
        scale,
        c,
        maj,
        false,
        (400_000, 72),
        "importance",
    ));
    assert!(
        (m - t).abs() < Z * se,
        "unclamped importance-sampled ratio: {m} +- {se} vs T = {t}"
    );
    let (m, se) = mean_se(&estimates(&f, scale, c, maj, false, (200_000, 71), "delta"));
    assert!(
        (m - t).abs() < Z * se,
        "weighted delta tracking: {m} +- {se} vs T = {t}"
    );
    // Roulette on the estimate's magnitude (unclamped factors can be negative).
    for (k, est) in ["ratio, roulette", "importance, roulette"]
        .iter()
        .enumerate()
    {
        let (m, se) = mean_se(&estimates(
            &f,
            scale,
            c,
            maj,
            false,
            (400_000, 73 + k as u64),
            est,
        ));
        assert!(
            (m - t).abs() < Z * se,
            "unclamped {est}: {m} +- {se} vs T = {t}"
        );
    }
}

/// sigma_t of a homogeneous slab, counting its lookups.
struct Counting {
    sigma: f32,
    lookups: u64,
}

impl Extinction for Counting {
    fn sigma(&mut self, _: f32, _: &Segment) -> f32 {
        self.lookups += 1;
        self.sigma
    }
}

#[test]
fn roulette_stops_shadow_rays_early_and_keeps_their_mean() {
    // Optical depth 6 under a majorant twice the density: without roulette ratio tracking
    // walks all ~12 tentative collisions; with it, a walk whose estimate fell below 0.1
    // (after 4 factors of 1/2) survives each further step with odds of about 1/2.
    let seg = Segment {
        t0: 0.0,
        t1: 1.0,
        maj: 12.0,
        cell: 0,
    };
    let t = (-6.0f64).exp();
    let mut per_lookup = Vec::new();
    for (k, rr) in [0.0, 0.1].into_iter().enumerate() {
        let mut ext = Counting {
            sigma: 6.0,
            lookups: 0,
        };
        let mut rng = Rng::new(90 + k as u64, 0);
        let xs: Vec<f64> = (0..400_000)
            .map(|_| {
                ratio_tracking(std::iter::once(seg), &mut rng, &mut ext, Vec3::ONE, rr).x as f64
            })
            .collect();
        let (m, se) = mean_se(&xs);
        assert!(
            (m - t).abs() < Z * se,
            "roulette {rr}: {m} +- {se} vs T = {t}"
        );
        per_lookup.push(ext.lookups as f64 / xs.len() as f64);
    }
    // Poisson(12) lookups without; with, about 4 + 0.625 * 2 (a little less where N is small).
    assert!(
        (per_lookup[0] - 12.0).abs() < 0.05,
        "no roulette: {} lookups a ray",
        per_lookup[0]
    );
    assert!(
        per_lookup[1] < 0.6 * per_lookup[0],
        "roulette: {} lookups a ray against {}",
        per_lookup[1],
        per_lookup[0]
    );
}

/// The relative variance of unclamped ratio tracking at majorant `maj`, with its standard
/// error (from the fourth central moment), and the theory's exp(int sigma^2 / maj) - 1.
fn relative_variance(
    f: &Field,
    scale: f32,
    c: &Case,
    maj: f32,
    n: usize,
    seed: u64,
) -> (f64, f64, f64) {
    let t = (-tau(f, scale, c, None)).exp();
    let sq = sigma_squared_depth(f, scale, c);
    let xs = estimates(f, scale, c, maj, false, (n, seed), "ratio");
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    let m4 = xs.iter().map(|x| (x - m).powi(4)).sum::<f64>() / n;
    (
        var / (t * t),
        ((m4 - var * var) / n).sqrt() / (t * t),
        (sq / maj as f64).exp() - 1.0,
    )
}

#[test]
fn unclamped_ratio_tracking_variance_grows_as_the_majorant_shrinks() {
    let f = field();
    let scale = 2.0;
    let c = &cases(&f)[1];
    let mut last = 0.0;
    for frac in [0.8, 0.6, 0.45] {
        let maj = frac * max_sigma(&f, scale);
        let (rel, se, predicted) = relative_variance(&f, scale, c, maj, 300_000, 80);
        assert!(
            (rel - predicted).abs() < Z * se + 0.01 * predicted,
            "majorant {maj}: relative variance {rel} +- {se} vs theory {predicted}"
        );
        assert!(rel > last, "the variance grows: {rel} after {last}");
        last = rel;
    }
}
