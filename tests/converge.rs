//! `nulltrack compare` and `nulltrack converge`.

mod common;

use common::*;
use glam::Vec3;
use nulltrack::files::image::RgbImage;
use nulltrack::measure::compare::{REL_EPS, image_error};
use nulltrack::rng::Rng;

fn image(rgb: Vec<Vec3>, variance: Option<Vec<Vec3>>) -> RgbImage {
    RgbImage {
        width: rgb.len(),
        height: 1,
        rgb,
        variance,
        ..Default::default()
    }
}

#[test]
fn compare_computes_mse_relmse_and_a_z_score_near_one_for_pure_noise() {
    let b = image(vec![Vec3::splat(0.5); 4], None);
    let a = image(vec![Vec3::splat(0.6); 4], None);
    let e = image_error(&a, &b).unwrap();
    assert!((e.mse - 0.01).abs() < 1e-7);
    assert!((e.rel_mse - 0.01 / (0.25 + REL_EPS)).abs() < 1e-6);
    assert!(e.mean_z2.is_none());
    // Gaussian noise of known variance: the mean z^2 of N values is 1 within 4 sqrt(2/N).
    let n = 20_000;
    let mut rng = Rng::new(90, 0);
    let mut gauss = || {
        let (u, v) = (rng.next_f64().max(1e-300), rng.next_f64());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    };
    let var = 0.04f32;
    let reference: Vec<Vec3> = (0..n).map(|i| Vec3::splat(1.0 + (i % 7) as f32)).collect();
    let noisy: Vec<Vec3> = reference
        .iter()
        .map(|r| *r + Vec3::new(gauss() as f32, gauss() as f32, gauss() as f32) * var.sqrt())
        .collect();
    let e = image_error(
        &image(noisy, Some(vec![Vec3::splat(var); n])),
        &image(reference, None),
    )
    .unwrap();
    // The reference has no variance channel: it is taken equal to the image's, so z^2 halves.
    let z2 = e.mean_z2.unwrap() * 2.0;
    assert!(
        (z2 - 1.0).abs() < 4.0 * (2.0 / (3 * n) as f64).sqrt(),
        "mean z^2 {z2}"
    );
    assert!(
        image_error(
            &image(vec![Vec3::ZERO; 3], None),
            &image(vec![Vec3::ZERO; 4], None)
        )
        .is_err()
    );
}

fn temp_scene(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scene("plume_vdb.toml"))
        .unwrap()
        .replace("assets/", &format!("{}/", asset("").display()));
    let path = dir.join("plume.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn converge_records_every_pass_charts_them_and_caches_its_reference() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = temp_scene(dir.path());
    let out = dir.path().join("conv");
    let args = |methods: &str| {
        vec![
            "converge".to_string(),
            scene_path.to_str().unwrap().into(),
            "--methods".into(),
            methods.into(),
            "--budget".into(),
            "0.3".into(),
            "--reference-spp".into(),
            "16".into(),
            "--res".into(),
            "16x16".into(),
            "-o".into(),
            out.to_str().unwrap().into(),
        ]
    };
    let run = |methods: &str| {
        let a = args(methods);
        // A relative output directory, as a user would give it.
        nulltrack_in(
            dir.path(),
            &a.iter().map(String::as_str).collect::<Vec<_>>(),
        )
    };
    let first = run("progressive,baked-grid,global,unclamped");
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let csv = std::fs::read_to_string(out.join("converge.csv")).unwrap();
    for method in ["progressive", "baked-grid", "global", "unclamped"] {
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .filter(|l| l.starts_with(&format!("{method},")))
            .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
            .collect();
        assert!(rows.len() >= 2, "{method}: {} rows", rows.len());
        for w in rows.windows(2) {
            assert!(
                w[1][2] > w[0][2] && w[1][3] > w[0][3],
                "{method}: time and lookups grow"
            );
        }
        assert!(rows.last().unwrap()[2] >= 0.3, "{method} ran to the budget");
    }
    for f in [
        "converge_time.png",
        "converge_time.svg",
        "converge_lookups.png",
        "converge_lookups.svg",
    ] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    let cache = scene_path.with_extension("reference.exr");
    let reference = RgbImage::read_exr(&cache).unwrap();
    assert!(
        reference
            .attributes
            .iter()
            .any(|(k, v)| k == "nulltrack.spp" && v == "16")
    );
    let second = run("progressive");
    assert!(
        String::from_utf8_lossy(&second.stderr).contains("cached"),
        "the reference is reused"
    );
    // A bad method is a usage error, before anything renders.
    let bad = run("progressive,magic");
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("'magic'") && err.contains("progressive") && err.contains("unclamped"),
        "{err}"
    );
    let mut bad = args("progressive");
    bad[5] = "0".into();
    assert_clean_failure(
        &nulltrack(&bad.iter().map(String::as_str).collect::<Vec<_>>()),
        &["budget", "positive"],
    );
    let mut bad = args("progressive");
    bad.extend(["--pass-spp".into(), "0".into()]);
    assert_clean_failure(
        &nulltrack(&bad.iter().map(String::as_str).collect::<Vec<_>>()),
        &["per pass", "at least 1"],
    );
}
