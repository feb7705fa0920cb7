//! Bad input, generated at test time with fixed seeds: mutated `.vdb` files made from the
//! shipped assets (bit flips, zeroed runs, truncations, patched counts and blosc chunk sizes)
//! and bad scene values. Every case runs through the `nulltrack` binary with a time limit and
//! must end with exit 1 or 2 and a message naming the file or the key, or succeed with finite
//! pixels; never a signal, an abort, a panic, a hang or a stray file.

mod common;

use common::*;
use nulltrack::files::image::RgbImage;
use nulltrack::rng::Rng;
use std::process::Output;

/// Seconds a case may take before it counts as a hang.
const LIMIT: u64 = 30;

fn below(rng: &mut Rng, n: usize) -> usize {
    (rng.next_u32() as usize) % n.max(1)
}

/// One mutation of `bytes`, chosen by `kind`.
fn mutate(bytes: &[u8], kind: usize, rng: &mut Rng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let n = b.len();
    match kind {
        0 => {
            for _ in 0..1 + below(rng, 8) {
                let i = below(rng, n);
                b[i] ^= 1 << below(rng, 8);
            }
        }
        1 => {
            let (at, len) = (below(rng, n), 16 + below(rng, 240));
            b[at..(at + len).min(n)].fill(0);
        }
        2 => b.truncate(below(rng, n)),
        3 => {
            let at = below(rng, n - 8);
            let v: i64 = [-1, -(1 << 20), i32::MAX as i64, 1 << 40, 0][below(rng, 5)];
            let width = if below(rng, 2) == 0 { 4 } else { 8 };
            b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
        }
        _ => {
            // A blosc chunk's stored size (an i64 before a blosc header), made negative or huge.
            let chunks: Vec<usize> = (0..n.saturating_sub(24))
                .filter(|&j| {
                    let v = i64::from_le_bytes(b[j..j + 8].try_into().unwrap());
                    let c = u32::from_le_bytes(b[j + 20..j + 24].try_into().unwrap());
                    (17..1 << 24).contains(&v) && b[j + 8] == 2 && c as i64 == v
                })
                .collect();
            if let Some(&at) = chunks.get(below(rng, chunks.len())) {
                let v: i64 = [-(1 << 20), -1, 1 << 30][below(rng, 3)];
                b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
        }
    }
    b
}

/// Renders `input` at 8x8, 1 spp, into `exr`, within the time limit.
fn render_tiny(input: &str, exr: &std::path::Path, extra: &[&str]) -> Output {
    let exr = exr.to_str().unwrap();
    let mut args = vec![
        "render", input, "--res", "8x8", "--spp", "1", "--no-png", "-o", exr,
    ];
    args.extend(extra);
    nulltrack_within(LIMIT, &args)
}

/// Checks one run: a clean failure naming `names` (any of them), or success.
fn check(out: &Output, what: &str, names: &[&str]) -> bool {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{what}: panic: {err}");
    match out.status.code() {
        Some(0) => true,
        Some(1 | 2) => {
            assert!(
                names.iter().any(|n| err.contains(n)),
                "{what}: the message names none of {names:?}: {err}"
            );
            // The words of the C++ runtime or the bridge say nothing to a user.
            for inner in ["bad_alloc", "vector::", "rust::String", "not registered"] {
                assert!(
                    !err.contains(inner) || err.contains("corrupt"),
                    "{what}: {err}"
                );
            }
            false
        }
        other => panic!("{what}: ended with {other:?} (a signal?): {err}"),
    }
}

#[test]
fn mutated_vdb_files_are_clear_errors_or_render_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let sources = [
        asset(SMOKE),
        asset(CLOUD),
        test_data("pyopenvdb_fixtures.vdb"),
    ];
    let mut rng = Rng::new(2026, 15);
    let (mut cases, mut rendered) = (0, 0);
    for (s, source) in sources.iter().enumerate() {
        let bytes = std::fs::read(source).unwrap();
        for k in 0..100 {
            let path = dir.path().join(format!("m{s}_{k}.vdb"));
            std::fs::write(&path, mutate(&bytes, k % 5, &mut rng)).unwrap();
            let p = path.to_str().unwrap();
            let exr = dir.path().join("out.exr");
            let what = format!("{} mutation {k} (kind {})", source.display(), k % 5);
            check(&nulltrack_within(LIMIT, &["info", p]), &what, &[p]);
            let out = render_tiny(p, &exr, &[]);
            if check(&out, &what, &[p]) {
                let img = RgbImage::read_exr(&exr).unwrap();
                assert!(
                    img.rgb.iter().all(|c| c.is_finite()),
                    "{what}: non-finite pixels"
                );
                std::fs::remove_file(&exr).unwrap();
                rendered += 1;
            }
            cases += 1;
        }
    }
    assert_no_temp_files(dir.path());
    assert_eq!(cases, 300);
    eprintln!("{cases} mutated files, {rendered} rendered, the rest refused");
}

#[test]
fn bad_scene_values_are_clear_errors_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene("plume_vdb.toml"))
        .unwrap()
        .replace("assets/", &format!("{}/", asset("").display()));
    let scene_path = dir.path().join("fuzz.toml");
    std::fs::write(&scene_path, text).unwrap();
    let keys = [
        "camera.eye",
        "camera.target",
        "camera.up",
        "camera.fov",
        "camera.resolution",
        "sun.direction",
        "sun.irradiance",
        "sun.angular_radius",
        "environment.radiance",
        "medium.density_scale",
        "medium.albedo",
        "medium.g",
        "render.spp",
        "render.pass_spp",
        "render.max_depth",
        "render.estimator",
        "render.majorant.kind",
        "render.majorant.source",
        "render.majorant.resolution",
        "render.majorant.initial",
        "render.majorant.pilot",
        "render.majorant.eps",
        "render.majorant.learn_rate",
        "render.majorant.snap",
        "density.nodes.smoke.translate",
        "density.nodes.smoke.scale",
        "density.nodes.smoke.grid",
        "density.nodes.smoke.value_scale",
        "density.output",
    ];
    let values = [
        "nan",
        "-1",
        "0",
        "1e30",
        "-1e30",
        "[1, 2, 3, 4]",
        "[nan, 0, 0]",
        "[0, 0, 0]",
        "\"bogus\"",
        "true",
        "[1e30, 1e30, 1e30]",
        "[-1, -1, -1]",
        "4294967295",
    ];
    let mut rng = Rng::new(2026, 16);
    let mut failed = 0;
    for case in 0..120 {
        let key = keys[below(&mut rng, keys.len())];
        let value = values[below(&mut rng, values.len())];
        let set = format!("{key}={value}");
        let exr = dir.path().join("out.exr");
        let out = render_tiny(scene_path.to_str().unwrap(), &exr, &["--set", &set]);
        let what = format!("case {case}: --set {set}");
        let last = key.rsplit('.').next().unwrap();
        if check(&out, &what, &[key, last, "fuzz.toml"]) {
            let img = RgbImage::read_exr(&exr).unwrap();
            assert!(
                img.rgb.iter().all(|c| c.is_finite()),
                "{what}: non-finite pixels"
            );
        } else {
            failed += 1;
        }
    }
    assert_no_temp_files(dir.path());
    assert!(
        failed > 60,
        "most of these values are bad: {failed} of 120 refused"
    );
}
