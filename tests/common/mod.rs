//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenes/assets")
        .join(name)
}

pub fn test_data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

pub fn scene(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

pub const SMOKE: &str = "smoke_plume_res64_f60_full.vdb";
pub const CLOUD: &str = "cloud_geonodes_vox0.02.vdb";

/// Runs the nulltrack binary with `args`.
pub fn nulltrack(args: &[&str]) -> Output {
    nulltrack_in(std::path::Path::new("."), args)
}

/// Runs the nulltrack binary with `args` in the directory `dir`.
pub fn nulltrack_in(dir: &std::path::Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nulltrack"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run nulltrack")
}

/// Asserts that a run failed cleanly: non-zero exit, no panic, and stderr containing each of
/// `needles`. Returns stderr.
pub fn assert_clean_failure(out: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "expected failure, got success; stderr: {err}"
    );
    assert_eq!(out.status.code(), Some(1), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
    err
}

/// Runs nulltrack, killing it (and failing) if it runs longer than `limit` seconds.
pub fn nulltrack_within(limit: u64, args: &[&str]) -> std::process::Output {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_nulltrack"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed().as_secs() >= limit {
            child.kill().unwrap();
            panic!("nulltrack {args:?} hung");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Asserts that no temporary file of an atomic write is left in `dir`.
pub fn assert_no_temp_files(dir: &std::path::Path) {
    let stray: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}

/// A homogeneous cube [-1, 1]^3 of extinction `sigma` and grey `albedo`, seen by a one-pixel
/// camera with a tiny field of view (every ray runs within 1e-4 rad of the +y axis through
/// `offset`); `extra` adds tables.
pub fn cube_scene(sigma: f32, albedo: f32, extra: &str, offset: [f32; 2]) -> String {
    format!(
        r#"
[camera]
eye = [{x}, -5.0, {z}]
target = [{x}, 0.0, {z}]
up = [0.0, 0.0, 1.0]
fov = 0.01
resolution = [1, 1]

[medium]
density_scale = {sigma}
albedo = [{albedo}, {albedo}, {albedo}]

{extra}

[density]
output = "cube"
[density.nodes.cube]
kind = "box"
size = [2.0, 2.0, 2.0]
"#,
        x = offset[0],
        z = offset[1]
    )
}

/// The distance from `p` inside the cube [-1, 1]^3 along unit `w` to its surface.
pub fn exit_distance(p: glam::DVec3, w: glam::DVec3) -> f64 {
    (0..3)
        .map(|a| {
            if w[a].abs() < 1e-12 {
                f64::INFINITY
            } else if w[a] > 0.0 {
                (1.0 - p[a]) / w[a]
            } else {
                (-1.0 - p[a]) / w[a]
            }
        })
        .fold(f64::INFINITY, f64::min)
}

/// Runs a script of `scripts/blender/` in Debian's blender (3.4, installed by
/// `scripts/setup.sh --tests`) with `args` after `--`; fails the test if it cannot.
pub fn run_blender(script: &str, args: &[String]) {
    let has_blender = Command::new("blender")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        has_blender,
        "no blender on PATH: run scripts/setup.sh --tests (it installs Debian's blender)"
    );
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scripts/blender")
        .join(script);
    let out = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(&script)
        .arg("--")
        .args(args)
        .output()
        .expect("run blender");
    assert!(
        out.status.success(),
        "{} failed: {}{}",
        script.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A scene from its text, as if it were `scenes/test.toml` (relative paths from `scenes/`).
pub fn scene_from(text: &str) -> nulltrack::scene::Scene {
    nulltrack::scene::Scene::parse(text, &scene("test.toml"), &[])
        .unwrap_or_else(|e| panic!("{e:#}"))
}

/// Asserts that `p`, a film's agreement with an exact (or reference) one, is as good as that
/// of a pair of such references (`noise`): its mean within 0.1% plus 4 standard errors of the
/// measured ratio (a test of "the bias is at most 0.1%"), and its block z^2 at most the pair's
/// plus 4 standard errors of the difference of two such means, as they would be without bias:
/// the pair's standard error, measured from the spread of its blocks, times sqrt(2) (the
/// blocks' z^2 have heavier tails than a chi-square, since each pixel's variance is itself
/// estimated; a biased render's own spread would widen the test with its bias).
pub fn assert_agrees(
    p: &nulltrack::measure::compare::Agreement,
    noise: &nulltrack::measure::compare::Agreement,
    what: &str,
) {
    assert!(
        (p.mean_ratio - 1.0).abs() <= 1e-3 + 4.0 * p.mean_ratio_se,
        "{what}: mean ratio {} ± {}",
        p.mean_ratio,
        p.mean_ratio_se
    );
    // A pair whose mean is more uncertain than 3x a chi-square's spread over as many blocks
    // (sqrt(2 / blocks) of the mean; the shipped scenes measure 1.5-2x over 256 blocks) has
    // an outlier block: no test against it.
    let chi_square_se = (2.0 / noise.blocks as f64).sqrt();
    assert!(
        noise.block_z2_se <= 3.0 * chi_square_se * noise.block_z2,
        "{what}: the reference pair's block z^2 {} ± {} is too heavy-tailed to test against",
        noise.block_z2,
        noise.block_z2_se
    );
    let tol = 4.0 * std::f64::consts::SQRT_2 * noise.block_z2_se;
    assert!(
        p.block_z2 <= noise.block_z2 + tol,
        "{what}: block z^2 {} against {} between references (+ {tol})",
        p.block_z2,
        noise.block_z2
    );
}
