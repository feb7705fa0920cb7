//! The random numbers: the ziggurat's exponentials follow exp(-x), and the samples' numbers: the shifted Sobol points are uniform for every sample (so
//! each estimate stays unbiased), a pixel's samples are stratified (an integral converges
//! faster than independent numbers' 1/N in every dimension and in the first two
//! together), and what is not drawn from the sequence is PCG.
//! Fixed seeds; tolerances from the estimators' own variance.

use super::{Rng, SOBOL_DIMS, Sampler};

/// What a pixel's samples integrate, each over its own dimensions: for every dimension d the
/// step u_d < 0.3 (1D: a (0,1)-sequence's rate, n^-2), and for every pair (2k, 2k + 1) the
/// quarter disk u^2 + v^2 < 1 (area pi/4: a discontinuous integrand like a smoke's edge across
/// a pixel; n^-1.5 for an Owen-scrambled (0,2)-sequence, which dimensions 0 and 1 are, and
/// measured n^-1.7 under our digital shift: the test asks for n^-1.3).
const PAIRS: usize = SOBOL_DIMS / 2;
const NS: [usize; 4] = [16, 64, 256, 1024];

/// Per pixel (an independent replicate), per sample count in NS (the first n samples), the
/// means of the SOBOL_DIMS steps then the PAIRS disks.
fn estimates(sampler: Sampler, pixels: u64) -> Vec<[[f64; SOBOL_DIMS + PAIRS]; NS.len()]> {
    (0..pixels)
        .map(|pixel| {
            let mut sums = [0.0f64; SOBOL_DIMS + PAIRS];
            let mut out = [[0.0; SOBOL_DIMS + PAIRS]; NS.len()];
            for i in 0..NS[NS.len() - 1] {
                let mut rng = Rng::for_sample(7, pixel, i as u32, sampler);
                let u: [f32; SOBOL_DIMS] = std::array::from_fn(|_| rng.next_f32());
                for d in 0..SOBOL_DIMS {
                    sums[d] += (u[d] < 0.3) as u8 as f64;
                }
                for k in 0..PAIRS {
                    let (x, y) = (u[2 * k], u[2 * k + 1]);
                    sums[SOBOL_DIMS + k] += (x * x + y * y < 1.0) as u8 as f64;
                }
                if let Some(j) = NS.iter().position(|&n| n == i + 1) {
                    out[j] = sums.map(|s| s / (i + 1) as f64);
                }
            }
            out
        })
        .collect()
}

fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (
        m,
        x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

#[test]
fn shifted_sobol_points_are_uniform_in_every_dimension_and_index() {
    // Chi-square over 32 equal bins of one sample's number across 64k pixels (the shift is
    // the only randomness): 31 degrees of freedom, mean 31, standard deviation sqrt(62). Past
    // the table (index 1500) the shift starts over, and must be as uniform.
    let (pixels, bins) = (65536u64, 32usize);
    for index in [0u32, 5, 63, 1500] {
        // The dimensions drawn in call order, and the shutter's own (`dim` None).
        for dim in [Some(0usize), Some(1), Some(7), Some(SOBOL_DIMS - 1), None] {
            let mut counts = vec![0u64; bins];
            for pixel in 0..pixels {
                let mut rng = Rng::for_sample(11, pixel, index, Sampler::Sobol);
                let u = match dim {
                    Some(d) => {
                        for _ in 0..d {
                            rng.next_f32();
                        }
                        rng.next_f32()
                    }
                    None => rng.shutter().unwrap(),
                };
                assert!((0.0..1.0).contains(&u), "index {index}, dim {dim:?}: {u}");
                counts[(u * bins as f32) as usize] += 1;
            }
            let e = pixels as f64 / bins as f64;
            let chi2: f64 = counts.iter().map(|c| (*c as f64 - e).powi(2) / e).sum();
            let z = (chi2 - 31.0) / 62f64.sqrt();
            assert!(
                z < 4.5,
                "index {index}, dim {dim:?}: chi2 {chi2:.1} (z {z:.2})"
            );
        }
    }
}

/// The least-squares slope of ln(variance) against ln(n).
fn rate(vars: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> = NS
        .iter()
        .zip(vars)
        .map(|(n, v)| ((*n as f64).ln(), v.ln()))
        .collect();
    let k = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / k;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / k;
    pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

#[test]
fn a_pixels_samples_are_stratified_and_unbiased() {
    // Over 400 pixels (replicates) the log of a variance is within about 0.07 (one standard
    // deviation, sqrt(2 / 399)), which moves a slope fitted over n = 16 .. 1024 by about 0.02.
    // Independent numbers' variance is the binomial p (1 - p) / n: a rate of n^-1.
    let pixels = 400;
    let sobol = estimates(Sampler::Sobol, pixels);
    let iid = estimates(Sampler::Independent, pixels);
    let se = (2.0 / (pixels as f64 - 1.0)).sqrt();
    for slot in 0..SOBOL_DIMS + PAIRS {
        let (what, p) = if slot < SOBOL_DIMS {
            (format!("dimension {slot}"), 0.3)
        } else {
            let k = slot - SOBOL_DIMS;
            (
                format!("dimensions {} and {}", 2 * k, 2 * k + 1),
                std::f64::consts::FRAC_PI_4,
            )
        };
        let mut vars = vec![];
        for (j, n) in NS.iter().enumerate() {
            let column = |e: &[[[f64; SOBOL_DIMS + PAIRS]; NS.len()]]| -> Vec<f64> {
                e.iter().map(|r| r[j][slot]).collect()
            };
            let (m, v) = mean_var(&column(&sobol));
            // Unbiased: every shifted point is uniform.
            let z = (m - p) / (v / pixels as f64).sqrt();
            assert!(z.abs() < 4.5, "{what}, n {n}: mean {m} (z {z:.2})");
            // Independent numbers have the binomial variance (the harness itself is right).
            let binomial = p * (1.0 - p) / *n as f64;
            let (_, vi) = mean_var(&column(&iid));
            let zi = (vi / binomial - 1.0) / se;
            assert!(
                zi.abs() < 4.5,
                "{what}, n {n}: independent variance {vi:.3e} vs {binomial:.3e}"
            );
            // Never worse than independent numbers, beyond the noise of the two variances:
            // every dimension alone is a (0,1)-sequence, and dimensions 0 and 1 a
            // (0,2)-sequence. (Other pairs carry no such promise: dimensions 14 and 15 give
            // the disk 1.65x independent numbers' variance at n = 1024, measured; the renders
            // gain anyway: docs/bench/levers.md.)
            if slot <= SOBOL_DIMS {
                assert!(
                    v.ln() < vi.ln() + 4.5 * se * 2f64.sqrt(),
                    "{what}, n {n}: variance {v:.3e}, independent numbers' {vi:.3e}"
                );
            }
            vars.push(v);
        }
        let r = rate(&vars);
        if slot < SOBOL_DIMS {
            assert!(
                r < -1.75,
                "{what}: the step's variance falls as n^{r:.2}, not n^-2"
            );
        } else if slot == SOBOL_DIMS {
            assert!(
                r < -1.3,
                "{what}: the disk's variance falls as n^{r:.2}, not n^-1.5"
            );
        }
    }
}

#[test]
fn the_sequence_lasts_its_dimensions_and_next_events_draw_from_pcg() {
    for index in [0u32, 9, 2047] {
        let sobol = || Rng::for_sample(3, 42, index, Sampler::Sobol);
        let pcg = || Rng::for_sample(3, 42, index, Sampler::Independent);
        // What `independent` draws is PCG's stream, and the sequence resumes after it.
        let (mut a, mut b) = (sobol(), pcg());
        let inner: Vec<u32> = a.independent(|r| (0..5).map(|_| r.next_f32().to_bits()).collect());
        let plain: Vec<u32> = (0..5).map(|_| b.next_f32().to_bits()).collect();
        assert_eq!(inner, plain, "index {index}");
        assert_eq!(
            b.shutter(),
            None,
            "independent numbers leave the time to the camera"
        );
        assert_eq!(a.next_f32(), sobol().next_f32(), "index {index}");
        // Past SOBOL_DIMS draws the numbers are PCG's, from where `independent` would be.
        let mut a = sobol();
        for _ in 0..SOBOL_DIMS {
            a.next_f32();
        }
        let past: Vec<u32> = (0..5).map(|_| a.next_f32().to_bits()).collect();
        assert_eq!(past, plain, "index {index}");
    }
}

#[test]
fn exponentials_from_the_sequence_follow_exp_minus_x_and_take_one_dimension() {
    // Inversion of the sequence's number: chi-square over 64 bins of equal probability
    // across 64k pixels at one sample index (63 degrees of freedom, standard deviation
    // sqrt(126)); every draw finite, in [0, 24 ln 2]; and the next number is the sequence's
    // next dimension.
    let (pixels, bins) = (65536u64, 64usize);
    for index in [0u32, 17] {
        let mut counts = vec![0u64; bins];
        for pixel in 0..pixels {
            let mut rng = Rng::for_sample(5, pixel, index, Sampler::Sobol);
            let x = rng.exponential() as f64;
            assert!(x.is_finite() && (0.0..=16.7).contains(&x), "draw {x}");
            let b = ((1.0 - (-x).exp()) * bins as f64) as usize;
            counts[b.min(bins - 1)] += 1;
            let mut plain = Rng::for_sample(5, pixel, index, Sampler::Sobol);
            plain.next_f32();
            assert_eq!(rng.next_f32(), plain.next_f32(), "pixel {pixel}");
        }
        let e = pixels as f64 / bins as f64;
        let chi2: f64 = counts.iter().map(|c| (*c as f64 - e).powi(2) / e).sum();
        let z = (chi2 - 63.0) / 126f64.sqrt();
        assert!(z < 4.5, "index {index}: chi2 {chi2:.1} (z {z:.2})");
    }
}

#[test]
fn past_the_table_a_pixel_takes_a_fresh_shift() {
    // Index i + 1024 reads the table's row i: with the same shift its numbers would repeat
    // sample i's exactly; with a fresh one, two 24-bit numbers agree with probability 2^-24.
    for pixel in 0..1000u64 {
        for i in [0u32, 5, 1023] {
            let first = |index| {
                let mut r = Rng::for_sample(9, pixel, index, Sampler::Sobol);
                [r.next_f32(), r.next_f32()]
            };
            assert_ne!(first(i), first(i + 1024), "pixel {pixel}, index {i}");
        }
    }
}

#[test]
fn exponential_draws_follow_exp_minus_x_in_the_body_and_the_tail() {
    // Chi-square over 64 bins of equal probability (edges -ln(1 - k/64)) and a tail bin
    // beyond the ziggurat's base layer (x > 7.7, probability 4.5e-4) folded into the last;
    // the statistic has 63 degrees of freedom: mean 63, standard deviation sqrt(126).
    let mut rng = Rng::new(31, 0);
    let (n, bins) = (4_000_000usize, 64usize);
    let mut counts = vec![0u64; bins];
    let (mut sum, mut beyond) = (0.0f64, 0u64);
    for _ in 0..n {
        let x = rng.exponential() as f64;
        assert!(x.is_finite() && x >= 0.0, "draw {x}");
        sum += x;
        beyond += (x > 7.697117) as u64;
        let b = ((1.0 - (-x).exp()) * bins as f64) as usize;
        counts[b.min(bins - 1)] += 1;
    }
    let expected = n as f64 / bins as f64;
    let chi2: f64 = counts
        .iter()
        .map(|c| (*c as f64 - expected).powi(2) / expected)
        .sum();
    let dof = (bins - 1) as f64;
    assert!(
        (chi2 - dof) / (2.0 * dof).sqrt() < 4.5,
        "chi-square {chi2} for {dof} degrees of freedom: {counts:?}"
    );
    // The mean (variance 1) and the tail's share (binomial).
    let zm = (sum / n as f64 - 1.0) * (n as f64).sqrt();
    assert!(zm.abs() < 4.5, "mean {} (z = {zm})", sum / n as f64);
    let p = (-7.697117f64).exp();
    let zt = (beyond as f64 - n as f64 * p) / (n as f64 * p * (1.0 - p)).sqrt();
    assert!(
        zt.abs() < 4.5,
        "{beyond} draws beyond the base layer (z = {zt})"
    );
}
