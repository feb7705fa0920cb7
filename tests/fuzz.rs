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

/// Whether a render ended well (`check`), and then that its image `exr` is finite; the image
/// is removed.
fn rendered_finite(out: &Output, exr: &std::path::Path, what: &str, names: &[&str]) -> bool {
    if !check(out, what, names) {
        return false;
    }
    let img = RgbImage::read_exr(exr).unwrap();
    assert!(
        img.rgb.iter().all(|c| c.is_finite()),
        "{what}: non-finite pixels"
    );
    std::fs::remove_file(exr).unwrap();
    true
}

/// Renders the shipped scene `name` with `cases` random `--set key=value` of `keys` and bad
/// values: each a clean failure naming the key, or finite pixels; more than half refused.
fn fuzz_scene_keys(name: &str, keys: &[&str], cases: usize, stream: u64) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene(name))
        .unwrap()
        .replace("assets/", &format!("{}/", asset("").display()));
    let scene_path = dir.path().join("fuzz.toml");
    std::fs::write(&scene_path, text).unwrap();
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
    let mut rng = Rng::new(2026, stream);
    let mut failed = 0;
    for case in 0..cases {
        let key = keys[below(&mut rng, keys.len())];
        let value = values[below(&mut rng, values.len())];
        let set = format!("{key}={value}");
        let exr = dir.path().join("out.exr");
        let out = render_tiny(scene_path.to_str().unwrap(), &exr, &["--set", &set]);
        let what = format!("{name}, case {case}: --set {set}");
        let last = key.rsplit('.').next().unwrap();
        if !rendered_finite(&out, &exr, &what, &[key, last, "fuzz.toml"]) {
            failed += 1;
        }
    }
    assert_no_temp_files(dir.path());
    assert!(
        failed > cases / 2,
        "{name}: most of these values are bad: {failed} of {cases} refused"
    );
}

#[test]
fn bad_scene_values_are_clear_errors_naming_the_key() {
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
        "render.sampler",
        "render.interpolation",
        "render.precision",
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
        "film.transparent",
        "film.layers",
    ];
    fuzz_scene_keys("plume_vdb.toml", &keys, 120, 16);
}

/// The motion blur's keys and the shutter's, on the shipped moving fire.
#[test]
fn bad_motion_values_are_clear_errors_naming_the_key() {
    let keys = [
        "motion.velocity",
        "motion.velocity_scale",
        "motion.velocity_unit",
        "motion.steps",
        "camera.shutter",
        "camera.fps",
        "camera.close.eye",
        "camera.close.target",
        "density.nodes.vel_x.component",
        "density.nodes.vel_x.grid",
        "density.nodes.vel_y.value_scale",
    ];
    fuzz_scene_keys("fire_motion.toml", &keys, 60, 17);
}

/// Mutated pyro caches rendered with `--motion-blur` (the velocity grid read as a staggered
/// vec3 and resampled): clear errors naming the file, or finite images.
#[test]
fn mutated_velocity_grids_are_clear_errors_or_render_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(asset("fire_res96_f40.vdb")).unwrap();
    let mut rng = Rng::new(2026, 18);
    let mut rendered = 0;
    for k in 0..40 {
        let path = dir.path().join(format!("v{k}.vdb"));
        std::fs::write(&path, mutate(&bytes, k % 5, &mut rng)).unwrap();
        let p = path.to_str().unwrap();
        let exr = dir.path().join("out.exr");
        let what = format!("fire mutation {k} (kind {}), --motion-blur", k % 5);
        if rendered_finite(&render_tiny(p, &exr, &["--motion-blur"]), &exr, &what, &[p]) {
            rendered += 1;
        }
    }
    assert_no_temp_files(dir.path());
    eprintln!("40 mutated fires, {rendered} rendered with motion blur, the rest refused");
}

/// What a run of the farm's surfaces ended with, counted for the report.
#[derive(Default, Debug)]
struct Outcomes {
    ok: u32,
    refused: u32,
}

impl Outcomes {
    /// Checks `out` as `check` does and, where it succeeded, that the EXR `written` (if any)
    /// holds finite pixels and variances; counts the outcome.
    fn record(&mut self, out: &Output, what: &str, names: &[&str], written: Option<&Path>) {
        if !check(out, what, names) {
            self.refused += 1;
            return;
        }
        self.ok += 1;
        if let Some(exr) = written {
            let img = RgbImage::read_exr(exr).unwrap();
            let variance = img.variance.unwrap_or_default();
            assert!(
                img.rgb.iter().chain(&variance).all(|c| c.is_finite()),
                "{what}: non-finite pixels or variances"
            );
            std::fs::remove_file(exr).unwrap();
        }
    }
}

use std::path::Path;

/// A tiny learning scene (the smoke plume at 8x8, 4 passes of 1 spp) in `dir`, lit by `map`
/// where given.
fn farm_scene(dir: &Path, map: Option<&Path>) -> std::path::PathBuf {
    let text = std::fs::read_to_string(scene("plume_vdb.toml"))
        .unwrap()
        .replace("assets/", &format!("{}/", asset("").display()));
    let mut doc: toml::Table = text.parse().unwrap();
    let camera = doc["camera"].as_table_mut().unwrap();
    camera.insert("resolution".into(), toml::Value::try_from([8, 8]).unwrap());
    let render = doc["render"].as_table_mut().unwrap();
    render.insert("spp".into(), 4.into());
    render.insert("pass_spp".into(), 1.into());
    if let Some(map) = map {
        let env = doc["environment"].as_table_mut().unwrap();
        env.insert("map".into(), map.to_str().unwrap().into());
    }
    let path = dir.join("farm.toml");
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    path
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn mutated_partials_are_refused_by_name_or_merge_into_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sc = farm_scene(d, None);
    let s = sc.to_str().unwrap();
    let (a, b) = (d.join("a.exr"), d.join("b.exr"));
    for (p, range) in [(&a, "1..2"), (&b, "3..4")] {
        ok(&nulltrack(&[
            "render",
            s,
            "--passes",
            range,
            "--no-png",
            "-o",
            p.to_str().unwrap(),
        ]));
    }
    // The partial beside b.exr: the file that holds the sums.
    let b_partial = nulltrack::job::partial::beside(&b);
    let bytes = std::fs::read(&b_partial).unwrap();
    let img = RgbImage::read_exr(&b_partial).unwrap();
    let mut rng = Rng::new(2026, 28);
    let mut outcomes = Outcomes::default();
    let out = d.join("merged.exr");
    for k in 0..160 {
        let path = d.join(format!("p{k}.exr"));
        if k < 80 {
            // The file's bytes: flips, zeroed runs, truncations, patched integers.
            std::fs::write(&path, mutate(&bytes, k % 4, &mut rng)).unwrap();
        } else {
            // Its contents, written as a valid EXR: attributes, the grid's hex, channels,
            // pixel words.
            let mut m = img.clone();
            match k % 4 {
                0 => {
                    let i = below(&mut rng, m.attributes.len());
                    let junk = ["", "0", "-1", "1-2,2-1", "99999999x1", "zz", "1-4294967295"];
                    m.attributes[i].1 = junk[below(&mut rng, junk.len())].into();
                }
                1 => {
                    let grid = m
                        .attributes
                        .iter_mut()
                        .find(|(n, _)| n.ends_with("majorant_grid"));
                    let hex = &mut grid.unwrap().1;
                    let at = below(&mut rng, hex.len());
                    match below(&mut rng, 3) {
                        0 => hex.truncate(at),
                        1 => hex.replace_range(at..at + 1, "g"),
                        _ => hex.replace_range(at..(at + 8).min(hex.len()), "ffffffff"),
                    }
                }
                2 => {
                    let i = below(&mut rng, m.words.len());
                    m.words.remove(i);
                }
                _ => {
                    for _ in 0..1 + below(&mut rng, 4) {
                        let c = below(&mut rng, m.words.len());
                        let p = below(&mut rng, m.words[c].1.len());
                        let v = [u32::MAX, 0x7ff00000, 0x7ff80000, 0x48000000, rng.next_u32()];
                        m.words[c].1[p] = v[below(&mut rng, v.len())];
                    }
                }
            }
            m.write_exr(&path).unwrap();
        }
        let p = path.to_str().unwrap();
        let what = format!("partial mutation {k}");
        let names = [p, "merged.exr"];
        let run = nulltrack_within(
            LIMIT,
            &[
                "merge",
                a.to_str().unwrap(),
                p,
                "-o",
                out.to_str().unwrap(),
                "--no-png",
            ],
        );
        outcomes.record(&run, &what, &names, Some(&out));
        if k % 2 == 0 {
            let run = nulltrack_within(
                LIMIT,
                &[
                    "render",
                    s,
                    "--resume",
                    p,
                    "--no-png",
                    "-o",
                    out.to_str().unwrap(),
                ],
            );
            outcomes.record(&run, &format!("{what}, resumed"), &names, Some(&out));
        }
    }
    assert_no_temp_files(d);
    eprintln!("partials: {outcomes:?}");
    assert_eq!(outcomes.ok + outcomes.refused, 240);
}

#[test]
fn mutated_majorant_files_are_refused_by_name_or_render_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sc = farm_scene(d, None);
    let s = sc.to_str().unwrap();
    let pilot = d.join("pilot.ntmaj");
    ok(&nulltrack(&[
        "learn",
        s,
        "-o",
        pilot.to_str().unwrap(),
        "--passes",
        "1",
    ]));
    let bytes = std::fs::read(&pilot).unwrap();
    let mut rng = Rng::new(2026, 29);
    let mut outcomes = Outcomes::default();
    let out = d.join("out.exr");
    for k in 0..110 {
        let mut m = if k % 5 < 4 {
            mutate(&bytes, k % 4, &mut rng)
        } else {
            bytes.clone()
        };
        if k % 5 == 4 && m.len() > 48 {
            // Values a file may hold: NaN, inf, negative, huge, just under the hang limit.
            let v = [f32::NAN, f32::INFINITY, -1.0, 1e30, 9e6, 1e-30][below(&mut rng, 6)];
            let cell = 44 + 4 * below(&mut rng, (m.len() - 44) / 4);
            m[cell..cell + 4].copy_from_slice(&v.to_le_bytes());
        }
        let path = d.join(format!("m{k}.ntmaj"));
        std::fs::write(&path, m).unwrap();
        let p = path.to_str().unwrap();
        let run = render_tiny(s, &out, &["--majorant", p]);
        outcomes.record(&run, &format!("majorant mutation {k}"), &[p], Some(&out));
    }
    assert_no_temp_files(d);
    eprintln!("majorant files: {outcomes:?}");
    assert_eq!(outcomes.ok + outcomes.refused, 110);
}

#[test]
fn mutated_environment_maps_are_refused_by_name_or_render_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let map = d.join("map.exr");
    let sc = farm_scene(d, Some(&map));
    let s = sc.to_str().unwrap();
    let base = RgbImage {
        width: 64,
        height: 32,
        rgb: (0..64 * 32)
            .map(|i| glam::Vec3::new(0.2, 0.3, 0.5 + (i % 7) as f32))
            .collect(),
        variance: None,
        samples: None,
        extra: Vec::new(),
        words: Vec::new(),
        attributes: Vec::new(),
    };
    base.write_exr(&map).unwrap();
    let bytes = std::fs::read(&map).unwrap();
    let shipped = std::fs::read(asset("sunset_sky.exr")).unwrap();
    // The header's fields (sizes, channels, compression) lie in the first few hundred bytes.
    let header = 400.min(bytes.len());
    let mut rng = Rng::new(2026, 30);
    let mut outcomes = Outcomes::default();
    let out = d.join("out.exr");
    for k in 0..120 {
        let m = match k % 6 {
            // Flips in the header (its fields: sizes, channels, compression), then anywhere.
            0 => {
                let mut m = bytes.clone();
                for _ in 0..1 + below(&mut rng, 4) {
                    let i = below(&mut rng, header);
                    m[i] ^= 1 << below(&mut rng, 8);
                }
                m
            }
            1 => mutate(&bytes, below(&mut rng, 4), &mut rng),
            2 => mutate(&shipped, below(&mut rng, 4), &mut rng),
            // Pixels no sky holds.
            3 => {
                let mut img = base.clone();
                let v = [f32::NAN, f32::INFINITY, -1.0, f32::MAX, 1e20, 1e8][below(&mut rng, 6)];
                let i = below(&mut rng, img.rgb.len());
                img.rgb[i] = glam::Vec3::splat(v);
                img.write_exr(&map).unwrap();
                std::fs::read(&map).unwrap()
            }
            // Sizes: not 2:1, tiny, one row.
            4 => {
                let (w, h) = [(64, 64), (2, 1), (1, 1), (128, 32), (4096, 1)][below(&mut rng, 5)];
                let img = RgbImage {
                    width: w,
                    height: h,
                    rgb: vec![glam::Vec3::ONE; w * h],
                    ..base.clone()
                };
                img.write_exr(&map).unwrap();
                std::fs::read(&map).unwrap()
            }
            // The data window declared anew.
            _ => {
                let mut m = shipped.clone();
                let key = b"dataWindow\0box2i\0";
                let at = m.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
                let v = [-1i32, 0, 1 << 20, i32::MAX, 65535, 1023][below(&mut rng, 6)];
                let field = below(&mut rng, 4) * 4;
                m[at + field..at + field + 4].copy_from_slice(&v.to_le_bytes());
                m
            }
        };
        std::fs::write(&map, m).unwrap();
        let run = render_tiny(s, &out, &[]);
        let p = map.to_str().unwrap();
        outcomes.record(
            &run,
            &format!("environment map mutation {k}"),
            &[p],
            Some(&out),
        );
    }
    assert_no_temp_files(d);
    eprintln!("environment maps: {outcomes:?}");
    assert_eq!(outcomes.ok + outcomes.refused, 120);
}

#[test]
fn bad_farm_flags_name_the_flag_or_render_finite_images() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sc = farm_scene(d, None);
    let s = sc.to_str().unwrap();
    let out = d.join("out.exr");
    let partial = d.join("partial.exr");
    ok(&nulltrack(&[
        "render",
        s,
        "--passes",
        "1..2",
        "--no-png",
        "-o",
        partial.to_str().unwrap(),
    ]));
    let fifo = d.join("fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path; mkfifo only creates a file.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    let numbers = [
        "0",
        "1",
        "2",
        "4",
        "5",
        "-1",
        "-3",
        "4294967295",
        "4294967296",
        "99999999999",
        "1e3",
        "x",
        "",
        " 2",
        "٣",
        "1.5",
        "+2",
    ];
    let files = [
        d.to_str().unwrap().to_string(),
        fifo.to_str().unwrap().to_string(),
        "/nonexistent/p.exr".to_string(),
        partial.to_str().unwrap().to_string(),
        s.to_string(),
        "/dev/null".to_string(),
    ];
    let mut rng = Rng::new(2026, 31);
    let mut outcomes = Outcomes::default();
    for k in 0..130 {
        let pick = |rng: &mut Rng| numbers[below(rng, numbers.len())].to_string();
        let (flag, value) = match k % 6 {
            0 => ("--part", format!("{}/{}", pick(&mut rng), pick(&mut rng))),
            1 => (
                "--passes",
                format!("{}..{}", pick(&mut rng), pick(&mut rng)),
            ),
            2 => ("--frames", format!("{}-{}", pick(&mut rng), pick(&mut rng))),
            3 => ("--resume", files[below(&mut rng, files.len())].clone()),
            4 => ("--majorant", files[below(&mut rng, files.len())].clone()),
            _ => (
                ["--threads", "--spp", "--write-every", "--pass-spp"][below(&mut rng, 4)],
                pick(&mut rng),
            ),
        };
        // Every third case a final frame: no partial sums (and no range of passes with it).
        let final_frame = k % 3 == 0;
        let what = format!(
            "{flag} {value:?}{}",
            if final_frame { " --no-partial" } else { "" }
        );
        let mut args = vec![
            "render",
            s,
            flag,
            &value,
            "--no-png",
            "-o",
            out.to_str().unwrap(),
        ];
        if final_frame {
            args.push("--no-partial");
        }
        let run = nulltrack_within(LIMIT, &args);
        let names = [flag, value.as_str(), "farm.toml", "--no-partial"];
        let written = run.status.success().then_some(out.as_path());
        if final_frame && run.status.success() {
            assert!(
                nulltrack::job::partial::Partial::read(&out).is_err(),
                "{what}: a final frame reads as a partial"
            );
        }
        outcomes.record(&run, &what, &names, written);
    }
    assert_no_temp_files(d);
    eprintln!("farm flags: {outcomes:?}");
    assert_eq!(outcomes.ok + outcomes.refused, 130);
}

/// `--display-server` values: malformed ones name the flag; well-formed ones where no viewer
/// listens render, saying so.
#[test]
fn bad_display_addresses_name_the_flag_or_render_without_a_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let sc = farm_scene(dir.path(), None);
    let out = dir.path().join("out.exr");
    let mut outcomes = Outcomes::default();
    for value in [
        "",
        ":",
        "x",
        "127.0.0.1",
        "127.0.0.1:",
        "127.0.0.1:0",
        "127.0.0.1:65536",
        ":80",
        "127.0.0.1:-1",
        "127.0.0.1:1",
        "[::1]:1",
        "256.1.1.1:80",
        "a:b:c",
        "٣:1",
    ] {
        let what = format!("--display-server {value:?}");
        let run = render_tiny(sc.to_str().unwrap(), &out, &["--display-server", value]);
        let written = run.status.success().then_some(out.as_path());
        if written.is_some() {
            let said = String::from_utf8_lossy(&run.stderr);
            assert!(said.contains("no viewer answers"), "{what}: {said}");
        }
        outcomes.record(&run, &what, &["--display-server"], written);
    }
    assert_no_temp_files(dir.path());
    eprintln!("display addresses: {outcomes:?}");
    assert!(outcomes.refused >= 9, "{outcomes:?}");
}

#[test]
fn mutated_usd_stages_are_clear_errors_or_render_finite_images() {
    // The shipped stage as text and as binary (written by the openusd crate), beside the
    // assets folder its fields name; each mutated as the VDB files are.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::os::unix::fs::symlink(asset(""), d.join("assets")).unwrap();
    let usda = d.join("fire.usda");
    std::fs::copy(scene("fire.usda"), &usda).unwrap();
    let stage = openusd::usd::Stage::open(usda.to_str().unwrap()).unwrap();
    stage
        .root_layer()
        .export(d.join("fire.usdc").to_str().unwrap())
        .unwrap();
    let mut rng = Rng::new(2026, 31);
    let mut outcomes = Outcomes::default();
    let out = d.join("out.exr");
    for ext in ["usda", "usdc"] {
        let bytes = std::fs::read(d.join(format!("fire.{ext}"))).unwrap();
        ok(&render_tiny(
            d.join(format!("fire.{ext}")).to_str().unwrap(),
            &out,
            &[],
        ));
        for k in 0..60 {
            let path = d.join(format!("m{k}.{ext}"));
            std::fs::write(&path, mutate(&bytes, k % 4, &mut rng)).unwrap();
            let p = path.to_str().unwrap();
            let run = render_tiny(p, &out, &[]);
            outcomes.record(&run, &format!("{ext} mutation {k}"), &[p], Some(&out));
        }
    }
    assert_no_temp_files(d);
    eprintln!("usd stages: {outcomes:?}");
    assert_eq!(outcomes.ok + outcomes.refused, 120);
}

/// The outputs of `schema` and of `bench --report` named where they cannot go (a file where a
/// folder should be, a folder where a file should be) are clear errors naming the path, and
/// leave no temporary file; `schema --check` on a folder without the reference fails naming it.
#[test]
fn unwritable_reference_and_report_paths_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, "").unwrap();
    let (file_s, dir_s) = (file.to_str().unwrap(), dir.path().to_str().unwrap());
    let under_file = format!("{file_s}/report.md");
    let cases: [(&[&str], &str); 4] = [
        (&["schema", "-o", file_s], file_s),
        (&["schema", "--check", "-o", dir_s], "reference.md"),
        (
            &[
                "bench",
                "lookups",
                "--lookups",
                "1000",
                "--report",
                &under_file,
            ],
            file_s,
        ),
        (
            &["bench", "lookups", "--lookups", "1000", "--report", dir_s],
            dir_s,
        ),
    ];
    for (args, name) in cases {
        let out = nulltrack_within(LIMIT, args);
        assert!(
            !check(&out, &format!("{args:?}"), &[name]),
            "{args:?} succeeded"
        );
    }
    assert_no_temp_files(dir.path());
}

/// Tests that take half a minute or more alone on a 2-core machine: the full suite runs them,
/// the quick tier (`scripts/test-quick.sh`) skips every `slow::` test.
mod slow {
    use super::*;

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
                if rendered_finite(&render_tiny(p, &exr, &[]), &exr, &what, &[p]) {
                    rendered += 1;
                }
                cases += 1;
            }
        }
        assert_no_temp_files(dir.path());
        assert_eq!(cases, 300);
        eprintln!("{cases} mutated files, {rendered} rendered, the rest refused");
    }
}
