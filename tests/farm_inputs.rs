//! The farm's inputs as a fuzzer would hand them over: environment maps, majorant files,
//! partial renders and the farm flags. Each defect found by trying them reproduces here: no
//! abort, panic or hang, no non-finite image, no input replaced, and every error names its
//! file or flag.

mod common;

use common::*;
use nulltrack::files::image::RgbImage;
use nulltrack::job::partial::beside;
use std::path::{Path, PathBuf};

/// A tiny learning scene of the smoke plume under `extra` tables, written into `dir`.
fn tiny_scene(dir: &Path, extra: &str) -> PathBuf {
    let text = format!(
        r#"
[camera]
eye = [4.2, -6.4, 3.2]
target = [1.22, 1.22, 1.6]
up = [0.0, 0.0, 1.0]
fov = 34.0
resolution = [16, 16]

[medium]
density_scale = 14.0

[render]
spp = 4
pass_spp = 1

[render.majorant]
kind = "grid"
source = "progressive"

{extra}

[density]
output = "smoke"
[density.nodes.smoke]
kind = "vdb"
file = "{}"
"#,
        asset(SMOKE).display()
    );
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn run(args: &[&str]) -> std::process::Output {
    nulltrack_within(60, args)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(s(path)).unwrap();
    // SAFETY: a NUL-terminated path; mkfifo only creates a file.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
}

/// The shipped sky map with its data window's maximum corner set to (x, y).
fn sky_with_window(x: i32, y: i32) -> Vec<u8> {
    let mut b = std::fs::read(asset("sunset_sky.exr")).unwrap();
    let key = b"dataWindow\0box2i\0";
    let at = b.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
    b[at + 8..at + 12].copy_from_slice(&x.to_le_bytes());
    b[at + 12..at + 16].copy_from_slice(&y.to_le_bytes());
    b
}

#[test]
fn environment_maps_that_aborted_hung_or_overflowed_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let map = d.join("sky.exr");
    let scene = tiny_scene(d, &format!("[environment]\nmap = \"{}\"", map.display()));
    let out = d.join("out.exr");
    // A header declaring 100000x50000 pixels aborted the process in the allocator.
    std::fs::write(&map, sky_with_window(99_999, 49_999)).unwrap();
    let r = run(&["render", s(&scene), "-o", s(&out)]);
    assert_clean_failure(&r, &["sky.exr", "100000x50000", "at most"]);
    // A pipe as the map blocked the read for ever.
    std::fs::remove_file(&map).unwrap();
    mkfifo(&map);
    let r = run(&["render", s(&scene), "-o", s(&out)]);
    assert_clean_failure(&r, &["sky.exr", "not a regular file"]);
    // A pixel at float max made non-finite variances.
    std::fs::remove_file(&map).unwrap();
    let mut rgb = vec![glam::Vec3::splat(0.5); 32 * 16];
    rgb[40] = glam::Vec3::splat(f32::MAX);
    let img = RgbImage {
        width: 32,
        height: 16,
        rgb,
        variance: None,
        samples: None,
        extra: Vec::new(),
        words: Vec::new(),
        attributes: Vec::new(),
    };
    img.write_exr(&map).unwrap();
    let r = run(&["render", s(&scene), "-o", s(&out)]);
    assert_clean_failure(&r, &["sky.exr", "pixel (8, 1)", "at most 1e9"]);
    assert!(!out.exists());
}

/// A majorant grid's bytes (`NTMAJ001`, resolution, bounds, values) of `learn` on `scene`,
/// with every value replaced by `value` (when given).
fn pilot(dir: &Path, scene: &Path, value: Option<f32>) -> PathBuf {
    let m = dir.join("pilot.ntmaj");
    let r = run(&["learn", s(scene), "-o", s(&m), "--passes", "1"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    if let Some(v) = value {
        let mut b = std::fs::read(&m).unwrap();
        for w in b[8 + 12 + 24..].chunks_mut(4) {
            w.copy_from_slice(&v.to_le_bytes());
        }
        std::fs::write(&m, b).unwrap();
    }
    m
}

#[test]
fn majorant_files_that_hung_or_were_blamed_on_the_scene_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = tiny_scene(d, "");
    let out = d.join("out.exr");
    for bad in [f32::NAN, f32::INFINITY, -1.0] {
        let m = pilot(d, &scene, Some(bad));
        let r = run(&["render", s(&scene), "--majorant", s(&m), "-o", s(&out)]);
        let err = assert_clean_failure(&r, &["pilot.ntmaj", "finite and non-negative"]);
        assert!(!err.contains("density_scale"), "{err}");
    }
    // Finite values just under the refusal limit (1e7 steps a cell) made a 16x16 render run
    // for minutes: a loaded grid is capped by the scene's bound, like a learned one.
    let m = pilot(d, &scene, Some(1e6));
    let r = nulltrack_within(
        20,
        &["render", s(&scene), "--majorant", s(&m), "-o", s(&out)],
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // A pipe as the majorant file blocked.
    let fifo = d.join("fifo.ntmaj");
    mkfifo(&fifo);
    let r = run(&["render", s(&scene), "--majorant", s(&fifo), "-o", s(&out)]);
    assert_clean_failure(&r, &["fifo.ntmaj", "not a regular file"]);
}

/// Renders `scene` into `dir/name`, with `args`; asserts it succeeds.
fn render(scene: &Path, dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut all = vec!["render", s(scene), "--no-png", "-o", s(&out)];
    all.extend_from_slice(args);
    let r = run(&all);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    out
}

/// `part` with its image edited by `edit`, written to `dir/name`.
fn edited(part: &Path, dir: &Path, name: &str, edit: impl FnOnce(&mut RgbImage)) -> PathBuf {
    let mut img = RgbImage::read_exr(part).unwrap();
    edit(&mut img);
    let out = dir.join(name);
    img.write_exr(&out).unwrap();
    out
}

fn set_word(img: &mut RgbImage, channel: &str, pixel: usize, value: u32) {
    img.words.iter_mut().find(|(n, _)| n == channel).unwrap().1[pixel] = value;
}

#[test]
fn partials_with_impossible_sums_or_sizes_are_refused_by_merge_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = tiny_scene(d, "");
    let a = render(&scene, d, "a.exr", &["--passes", "1..2"]);
    // The partial beside b.exr, whose sums the cases edit (each written as a partial file).
    let b = beside(&render(&scene, d, "b.exr", &["--passes", "3..4"]));
    let hi = |v: f64| (v.to_bits() >> 32) as u32;
    let cases: Vec<(&str, PathBuf, &str)> = vec![
        (
            "NaN sum",
            edited(&b, d, "nan.exr", |i| {
                set_word(i, "sum.R.hi", 5, hi(f64::NAN))
            }),
            "pixel (5, 0)",
        ),
        (
            "inf sum",
            edited(&b, d, "inf.exr", |i| {
                set_word(i, "sum.G.hi", 7, hi(f64::INFINITY))
            }),
            "pixel (7, 0)",
        ),
        (
            "1e39 sum",
            edited(&b, d, "big.exr", |i| set_word(i, "sum.B.hi", 3, hi(1e39))),
            "pixel (3, 0)",
        ),
        (
            "all-ones high word",
            edited(&b, d, "ones.exr", |i| {
                set_word(i, "sum_sq.R.hi", 9, u32::MAX)
            }),
            "pixel (9, 0)",
        ),
        (
            "resolution attribute against the data window",
            edited(&b, d, "res.exr", |i| {
                let r = i.attributes.iter_mut();
                let r = r
                    .into_iter()
                    .find(|(k, _)| k == "nulltrack.partial.resolution");
                r.unwrap().1 = "16x8".into();
            }),
            "resolution attribute says 16x8",
        ),
    ];
    // The image of a partial moved without it, or beside the partial of another render.
    let moved = d.join("moved");
    std::fs::create_dir(&moved).unwrap();
    let lone = moved.join("a.exr");
    std::fs::copy(&a, &lone).unwrap();
    let mut cases = cases;
    cases.push(("an image without its partial", lone, "move both"));
    let sky = "environment.radiance=[0.5, 0.5, 0.5]";
    let other = render(&scene, d, "other.exr", &["--passes", "1..2", "--set", sky]);
    let swapped = d.join("swapped.exr");
    std::fs::copy(&a, &swapped).unwrap();
    std::fs::copy(beside(&other), beside(&swapped)).unwrap();
    // Its header names a.partial.exr: point it at the swapped one.
    let mut img = RgbImage::read_exr(&swapped).unwrap();
    for (k, v) in img.attributes.iter_mut() {
        if k == "nulltrack.partial" {
            *v = "swapped.partial.exr".into();
        }
    }
    img.write_exr(&swapped).unwrap();
    cases.push(("the partial of another render", swapped, "not the image's"));
    let merged = d.join("merged.exr");
    for (what, part, needle) in &cases {
        let r = run(&["merge", s(&a), s(part), "-o", s(&merged), "--no-png"]);
        let name = part.file_name().unwrap().to_str().unwrap();
        assert_clean_failure(&r, &[name, needle]);
        assert!(!merged.exists(), "{what}: merged anyway");
        let r = run(&["render", s(&scene), "--resume", s(part), "-o", s(&merged)]);
        assert_clean_failure(&r, &[name]);
    }
}

#[test]
fn outputs_that_would_replace_an_input_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = tiny_scene(d, "");
    let text = std::fs::read_to_string(&scene).unwrap();
    let a = render(&scene, d, "a.exr", &["--passes", "1..2"]);
    let b = render(&scene, d, "b.exr", &["--passes", "3..4"]);
    let a_bytes = std::fs::read(&a).unwrap();
    // merge -o onto one of its parts.
    let r = run(&["merge", s(&a), s(&b), "-o", s(&a), "--no-png"]);
    assert_clean_failure(&r, &["a.exr", "input"]);
    assert_eq!(std::fs::read(&a).unwrap(), a_bytes);
    // merge -o OUT.png: the preview would replace the EXR.
    let png = d.join("m.png");
    let r = run(&["merge", s(&a), s(&b), "-o", s(&png)]);
    assert_clean_failure(&r, &["m.png", "name it .exr"]);
    assert!(!png.exists());
    // merge --majorant-out with partials that carry no grid: nothing written.
    let strip = |p: &Path, n: &str| {
        edited(&beside(p), d, n, |i| {
            i.attributes
                .retain(|(k, _)| k != "nulltrack.partial.majorant_grid")
        })
    };
    let (a0, b0) = (strip(&a, "a0.exr"), strip(&b, "b0.exr"));
    let merged = d.join("merged.exr");
    let m = d.join("m.ntmaj");
    let r = run(&[
        "merge",
        s(&a0),
        s(&b0),
        "-o",
        s(&merged),
        "--majorant-out",
        s(&m),
    ]);
    assert_clean_failure(&r, &["no majorant grid"]);
    assert!(!merged.exists() && !m.exists());
    // learn -o the scene it learns.
    let r = run(&["learn", s(&scene), "-o", s(&scene)]);
    assert_clean_failure(&r, &["tiny.toml", "the scene file"]);
    assert_eq!(std::fs::read_to_string(&scene).unwrap(), text);
    // A render whose majorant save is its --majorant input.
    let p = pilot(d, &scene, None);
    let saving = tiny_scene(d, "");
    let with_save = text.replace(
        "source = \"progressive\"",
        &format!("source = \"progressive\"\nsave = \"{}\"", p.display()),
    );
    std::fs::write(&saving, with_save).unwrap();
    let before = std::fs::read(&p).unwrap();
    let r = run(&["render", s(&saving), "--majorant", s(&p), "-o", s(&merged)]);
    assert_clean_failure(&r, &["pilot.ntmaj", "--majorant"]);
    assert_eq!(std::fs::read(&p).unwrap(), before);
    // -o onto a VDB the scene reads (a copy of it).
    let vdb = d.join("smoke.vdb");
    std::fs::copy(asset(SMOKE), &vdb).unwrap();
    let own = d.join("own.toml");
    std::fs::write(
        &own,
        text.replace(&asset(SMOKE).display().to_string(), s(&vdb)),
    )
    .unwrap();
    let r = run(&["bake", s(&own), "-o", s(&vdb)]);
    assert_clean_failure(&r, &["smoke.vdb", "density node 'smoke'"]);
    // A resume in place is allowed (documented): the partial is read before it is replaced.
    let whole = render(&scene, d, "whole.exr", &[]);
    let r = run(&[
        "render",
        s(&scene),
        "--resume",
        s(&whole),
        "--spp",
        "6",
        "-o",
        s(&whole),
        "--no-png",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_no_temp_files(d);
}

#[test]
fn farm_flags_name_themselves_and_large_parts_do_not_overflow() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene = tiny_scene(d, "");
    let out = d.join("o.exr");
    // --passes 3..1 was reported as --part 0/0.
    let r = run(&["render", s(&scene), "--passes", "3..1", "-o", s(&out)]);
    assert_clean_failure(&r, &["--passes 3..1", "1 <= A <= B"]);
    // Negative numbers gave clap's generic text, naming no flag.
    for (flag, value) in [
        ("--frames", "-3"),
        ("--part", "-1/3"),
        ("--passes", "-1..2"),
    ] {
        let r = run(&["render", s(&scene), flag, value, "-o", s(&out)]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{err}");
        assert!(err.contains(flag) && err.contains(value), "{err}");
        assert!(!err.contains("unexpected argument"), "{err}");
    }
    // Part 2^30 of 2^30 of a 4-pass render overflowed u32 and found no pass; the last part
    // of many holds the render's last pass.
    let r = run(&["render", s(&scene), "--part", "1073741824/1073741824"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let part = d.join("tiny.part-1073741824-of-1073741824.exr");
    let p = nulltrack::job::partial::Partial::read(&part).unwrap();
    assert_eq!(p.passes, vec![(4, 4)]);
}

/// An exploding estimator's samples (unclamped weights growing geometrically) are counted
/// as 0 beyond 1e18, so the partials its render writes are ones `merge` accepts: finite, and
/// squares within reach.
#[test]
fn an_exploding_estimators_partials_merge() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let stress = scene("stress/huge_scale.toml");
    let sets = [
        "--set",
        "render.estimator=\"unclamped\"",
        "--set",
        "render.majorant={ kind = \"grid\", source = \"fixed\", initial = 20.0, cap = false }",
        "--res",
        "16x16",
        "--spp",
        "2",
        "--pass-spp",
        "1",
    ];
    let parts: Vec<PathBuf> = ["1..1", "2..2"]
        .iter()
        .map(|range| {
            render(
                &stress,
                d,
                &format!("p{}.exr", &range[..1]),
                &[&sets[..], &["--passes", range]].concat(),
            )
        })
        .collect();
    let merged = d.join("merged.exr");
    let r = run(&[
        "merge",
        s(&parts[0]),
        s(&parts[1]),
        "-o",
        s(&merged),
        "--no-png",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = RgbImage::read_exr(&merged).unwrap();
    let variance = img.variance.unwrap();
    assert!(img.rgb.iter().chain(&variance).all(|c| c.is_finite()));
}
