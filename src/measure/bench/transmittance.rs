//! `bench transmittance`: ratio tracking against importance-sampled ratio tracking on 1D
//! extinctions.

use crate::measure::chart::Series;
use crate::measure::report::Report;
use crate::rng::Rng;
use crate::tracking::{Extinction, Segment, Transmittance};
use anyhow::Result;
use glam::Vec3;
use std::path::Path;

/// A 1D extinction for [`run`]: sigma(t) on [0, 1], lookups counted.
struct Line {
    sigma: fn(f32) -> f32,
    lookups: u64,
}

impl Extinction for Line {
    fn sigma(&mut self, t: f32, _: &Segment) -> f32 {
        self.lookups += 1;
        (self.sigma)(t)
    }
}

/// Ratio tracking against importance-sampled ratio tracking on 1D extinctions over [0, 1]
/// with the majorant at 1.5x the maximum: the relMSE of the mean of N estimates (N from 8 to
/// 65,536; `runs` repetitions each) against the lookups spent, charted into `out` as
/// `transmittance.{svg,png}`, and each estimator's variance x lookups per estimate.
pub fn run(out: &Path, runs: usize) -> Result<Report> {
    type Profile = (&'static str, fn(f32) -> f32);
    let extinctions: [Profile; 4] = [
        ("constant", |_| 2.0),
        ("linear", |t| 4.0 * t),
        ("gaussian", |t| 6.0 * (-((t - 0.5) / 0.12).powi(2)).exp()),
        ("sines", |t| {
            use std::f32::consts::TAU;
            2.0 + (3.0 * TAU * t).sin() + 0.5 * (7.0 * TAU * t).sin()
        }),
    ];
    std::fs::create_dir_all(out)?;
    let mut report = Report::default();
    report.text(format!(
        "1D extinctions over [0, 1] under a majorant at 1.5x their maximum; {runs} \
         repetitions a sample count"
    ));
    report.header(&[
        "extinction",
        "T",
        "estimator",
        "variance",
        "lookups/est.",
        "variance x cost",
        "gain",
    ]);
    let mut series = Vec::new();
    for (name, sigma) in extinctions {
        let tau = crate::measure::quadrature::adaptive_simpson(
            &mut |t| sigma(t as f32) as f64,
            0.0,
            1.0,
            1e-10,
        );
        let t_exact = (-tau).exp();
        let max = (0..=10_000)
            .map(|i| sigma(i as f32 / 1e4))
            .fold(0.0f32, f32::max);
        let seg = Segment {
            t0: 0.0,
            t1: 1.0,
            maj: 1.5 * max,
            cell: 0,
        };
        let mut baseline = 0.0;
        for (k, estimator) in Transmittance::ALL.into_iter().enumerate() {
            let est_name = estimator.name();
            let mut line = Line { sigma, lookups: 0 };
            let mut rng = Rng::new(2026, k as u64);
            let (mut sum, mut sum_sq, mut count) = (0.0f64, 0.0f64, 0u64);
            let mut points = Vec::new();
            let mut n = 8;
            while n <= 65_536 {
                let before = line.lookups;
                let mse = (0..runs)
                    .map(|_| {
                        let mean = (0..n)
                            .map(|_| {
                                let once = std::iter::once(seg);
                                let tr =
                                    estimator.estimate(once, &mut rng, &mut line, Vec3::ONE, 0.0);
                                let x = tr.x as f64;
                                (sum, sum_sq, count) = (sum + x, sum_sq + x * x, count + 1);
                                x
                            })
                            .sum::<f64>()
                            / n as f64;
                        (mean - t_exact).powi(2)
                    })
                    .sum::<f64>()
                    / runs as f64;
                let cost = (line.lookups - before) as f64 / runs as f64;
                points.push((cost, mse / (t_exact * t_exact)));
                n *= 2;
            }
            let mean = sum / count as f64;
            let variance = sum_sq / count as f64 - mean * mean;
            let per_estimate = line.lookups as f64 / count as f64;
            let product = variance * per_estimate;
            if k == 0 {
                baseline = product;
            }
            report.row(&[
                name.into(),
                format!("{t_exact:.5}"),
                est_name.into(),
                format!("{variance:.4e}"),
                format!("{per_estimate:.3}"),
                format!("{product:.4e}"),
                format!("{:.2}x", baseline / product),
            ]);
            series.push(Series {
                name: format!("{name}, {est_name}"),
                points,
            });
        }
    }
    let stem = out.join("transmittance");
    crate::measure::chart::write(
        &stem,
        "Transmittance on [0, 1], majorant 1.5x the maximum: mean of N estimates",
        "density lookups",
        &series,
        None,
    )?;
    report.end_table();
    report.text(format!("The chart: {}.svg and .png.", stem.display()));
    Ok(report)
}
