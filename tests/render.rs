//! The path tracer against closed forms and quadrature, determinism, images on disk, and
//! bad scenes (the phase function, the random numbers and the camera are tested beside their
//! sources).

mod common;

use common::*;
use glam::Vec3;
use nulltrack::files::image::RgbImage;
use nulltrack::film::Film;
use nulltrack::medium::phase::HenyeyGreenstein;
use nulltrack::render::Renderer;
use nulltrack::rng::Rng;
use nulltrack::scene::Scene;

fn render(scene: &Scene, spp: u32) -> Film {
    let mut r = Renderer::new(scene).unwrap_or_else(|e| panic!("{e:#}"));
    r.pass(spp);
    r.film().clone()
}

/// |observed - expected| in units of the film's own standard error of the mean.
fn z(observed: f64, expected: f64, variance_of_mean: f64) -> f64 {
    (observed - expected) / variance_of_mean.sqrt().max(1e-12)
}

#[test]
fn white_furnace_every_pixel_equals_the_environment() {
    // Albedo 1 in any medium under a constant environment: every escaping path carries the
    // environment radiance, so every sample (not just the mean) equals it.
    let text = format!(
        r#"
[camera]
eye = [1.2, -5.0, 1.7]
target = [1.2, 1.2, 1.7]
up = [0.0, 0.0, 1.0]
fov = 40.0
resolution = [12, 12]
[environment]
radiance = [0.5, 0.8, 1.1]
[medium]
density_scale = 30.0
albedo = [1.0, 1.0, 1.0]
g = 0.6
[render]
max_depth = 100000
[density]
output = "smoke"
[density.nodes.smoke]
kind = "vdb"
file = "assets/{SMOKE}"
"#
    );
    let film = render(&scene_from(&text), 8);
    let env = Vec3::new(0.5, 0.8, 1.1).as_dvec3();
    // Exact up to float rounding: the collision weights total / majorant are 1 only to
    // within an ulp each, over some hundred collisions per path.
    for p in &film.pixels {
        assert_eq!(p.count, 8);
        let spread = (p.sum_sq / 8.0 - (p.sum / 8.0).powf(2.0)).max(glam::DVec3::ZERO);
        assert!(
            (p.mean() - env).abs().max_element() <= 1e-4 && spread.max_element() <= 1e-8,
            "pixel mean {} (samples spread {spread}), the environment is {env}",
            p.mean()
        );
    }
}

#[test]
fn transmittance_through_a_homogeneous_cube_is_exp_minus_sigma_t_d() {
    for (sigma, offset) in [(0.3, [0.0, 0.0]), (1.0, [0.5, -0.2]), (2.5, [-0.9, 0.7])] {
        let env = "[environment]\nradiance = [1.0, 1.0, 1.0]";
        let film = render(&scene_from(&cube_scene(sigma, 0.0, env, offset)), 40000);
        let p = film.pixels[0];
        let expected = (-2.0 * sigma as f64).exp();
        let zs = z(p.mean().x, expected, p.variance_of_mean().x);
        assert!(
            zs.abs() < 4.0,
            "sigma {sigma}: {} vs {expected} (z = {zs})",
            p.mean().x
        );
    }
}

/// Single scattering in the cube by quadrature: along the camera ray (entering at y = -1),
/// sigma e^{-sigma t} * albedo * E * phase * e^{-sigma s(t)}, s(t) the distance to the sun
/// through the cube.
fn single_scattering(sigma: f64, albedo: f64, g: f32, e: f64, to_sun: Vec3, x0: Vec3) -> f64 {
    let d = Vec3::Y;
    let hg = HenyeyGreenstein { g };
    let phase = hg.eval(d, to_sun) as f64;
    let n = 200_000;
    let dt = 2.0 / n as f64;
    (0..n)
        .map(|i| {
            let t = (i as f64 + 0.5) * dt;
            let p = x0 + d * t as f32;
            let s = exit_distance(p.as_dvec3(), to_sun.as_dvec3());
            sigma * (-sigma * t).exp() * albedo * e * phase * (-sigma * s).exp() * dt
        })
        .sum()
}

#[test]
fn single_scattering_matches_quadrature() {
    let to_sun = Vec3::new(0.4, -0.5, 0.77).normalize();
    let d = -to_sun;
    for (sigma, g) in [(0.8f32, 0.0f32), (2.0, 0.5), (1.2, -0.3)] {
        let extra = format!(
            "[sun]\ndirection = [{}, {}, {}]\nirradiance = [2.0, 2.0, 2.0]\n[render]\nmax_depth = 1",
            d.x, d.y, d.z
        );
        let text = cube_scene(sigma, 0.7, &extra, [0.2, -0.1]).replace(
            "albedo = [0.7, 0.7, 0.7]",
            &format!("albedo = [0.7, 0.7, 0.7]\ng = {g}"),
        );
        let film = render(&scene_from(&text), 40000);
        let p = film.pixels[0];
        let expected = single_scattering(
            sigma as f64,
            0.7,
            g,
            2.0,
            to_sun,
            Vec3::new(0.2, -1.0, -0.1),
        );
        let zs = z(p.mean().x, expected, p.variance_of_mean().x);
        assert!(
            zs.abs() < 4.0,
            "sigma {sigma} g {g}: {} vs {expected} (z = {zs})",
            p.mean().x
        );
    }
}

/// The cube with per-channel extinction `e` (and `albedo` per channel).
fn chromatic_cube(
    sigma: f32,
    e: [f32; 3],
    albedo: [f32; 3],
    extra: &str,
    offset: [f32; 2],
) -> String {
    cube_scene(sigma, 0.0, extra, offset).replace(
        "albedo = [0, 0, 0]",
        &format!("extinction = {e:?}\nalbedo = {albedo:?}"),
    )
}

#[test]
fn a_coloured_cube_transmits_exp_minus_sigma_c_d_per_channel() {
    // Spectral tracking of the camera ray: one walk decides for all channels.
    let e = [1.0f32, 0.5, 0.2];
    let env = "[environment]\nradiance = [1.0, 1.0, 1.0]";
    for (sigma, offset) in [(0.6, [0.0, 0.0]), (2.0, [0.4, -0.3])] {
        let film = render(
            &scene_from(&chromatic_cube(sigma, e, [0.0; 3], env, offset)),
            40000,
        );
        let p = film.pixels[0];
        for (c, e) in e.iter().enumerate() {
            let expected = (-2.0 * sigma as f64 * *e as f64).exp();
            let zs = z(p.mean()[c], expected, p.variance_of_mean()[c]);
            assert!(
                zs.abs() < 4.0,
                "sigma {sigma} channel {c}: {} vs {expected} (z = {zs})",
                p.mean()[c]
            );
        }
    }
}

#[test]
fn a_coloured_medium_matches_quadrature_of_single_scattering_per_channel() {
    // Chromatic extinction and albedo: the camera ray by spectral tracking, the sun by ratio
    // tracking per channel; each channel against its own grey quadrature.
    let to_sun = Vec3::new(0.4, -0.5, 0.77).normalize();
    let d = -to_sun;
    let (sigma, e, albedo, g) = (1.5f32, [1.0f32, 0.6, 0.25], [0.9f32, 0.7, 0.8], 0.3f32);
    let extra = format!(
        "[sun]\ndirection = [{}, {}, {}]\nirradiance = [2.0, 2.0, 2.0]\n[render]\nmax_depth = 1",
        d.x, d.y, d.z
    );
    let text = chromatic_cube(sigma, e, albedo, &extra, [0.2, -0.1])
        .replace("[medium]", &format!("[medium]\ng = {g}"));
    let film = render(&scene_from(&text), 60000);
    let p = film.pixels[0];
    for c in 0..3 {
        let expected = single_scattering(
            (sigma * e[c]) as f64,
            albedo[c] as f64,
            g,
            2.0,
            to_sun,
            Vec3::new(0.2, -1.0, -0.1),
        );
        let zs = z(p.mean()[c], expected, p.variance_of_mean()[c]);
        assert!(
            zs.abs() < 4.0,
            "channel {c}: {} vs {expected} (z = {zs})",
            p.mean()[c]
        );
    }
}

#[test]
fn an_albedo_read_from_a_colour_grid_is_used_at_each_collision() {
    // A furnace in the red channel only: its albedo is the x channel of the fixture's `vel`
    // grid (1 wherever the medium is), so every red sample equals the environment, while
    // green and blue (albedo 0.3) lose light.
    let text = format!(
        r#"
[camera]
eye = [3.5, -6.0, 3.5]
target = [3.5, 3.5, 3.5]
up = [0.0, 0.0, 1.0]
fov = 40.0
resolution = [6, 6]
[environment]
radiance = [0.5, 0.5, 0.5]
[medium]
density_scale = 1.5
albedo = ["red", 0.3, 0.3]
[render]
max_depth = 100000
[density]
output = "block"
[density.nodes.block]
kind = "box"
center = [3.5, 3.5, 3.5]
size = [7.0, 7.0, 7.0]
[density.nodes.red]
kind = "vdb"
file = {:?}
grid = "vel"
component = "r"
"#,
        test_data("pyopenvdb_fixtures.vdb").to_str().unwrap()
    );
    let film = render(&scene_from(&text), 16);
    for p in &film.pixels {
        let spread = p.sum_sq.x / 16.0 - (p.sum.x / 16.0).powi(2);
        assert!(
            (p.mean().x - 0.5).abs() < 1e-4 && spread < 1e-8,
            "red {} (spread {spread})",
            p.mean().x
        );
        assert!(p.mean().y < 0.49 && p.mean().z < 0.49, "{}", p.mean());
    }
}

fn small_plume(spp: u32) -> String {
    let mut s = std::fs::read_to_string(scene("plume_detail.toml")).unwrap();
    s = s.replace("resolution = [480, 540]", "resolution = [24, 20]");
    s.replace("spp = 64", &format!("spp = {spp}"))
}

/// `small_plume` with its asset paths absolute, to be written anywhere.
fn small_plume_here(spp: u32) -> String {
    small_plume(spp).replace("assets/", &format!("{}/", asset("").display()))
}

#[test]
fn the_same_seed_gives_the_same_image_for_any_number_of_threads() {
    let scene = scene_from(&small_plume(4));
    let films: Vec<Vec<Vec3>> = [1, 2, 3]
        .iter()
        .map(|n| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(*n)
                .build()
                .unwrap();
            let mut renderer = Renderer::new(&scene).unwrap();
            pool.install(|| {
                renderer.pass(2);
                renderer.pass(2);
            });
            renderer.film().mean()
        })
        .collect();
    assert_eq!(films[0], films[1]);
    assert_eq!(films[0], films[2]);
    assert!(
        films[0].iter().any(|p| *p != films[0][0]),
        "a flat image proves nothing"
    );
}

#[test]
fn exr_round_trips_with_variance_samples_and_settings() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("img.exr");
    let mut rng = Rng::new(21, 0);
    let mut v3 = || Vec3::new(rng.next_f32(), rng.next_f32() * 10.0, rng.next_f32() * 1e-3);
    let image = RgbImage {
        width: 7,
        height: 5,
        rgb: (0..35).map(|_| v3()).collect(),
        variance: Some((0..35).map(|_| v3()).collect()),
        samples: Some((0..35).map(|i| i as f32).collect()),
        extra: vec![("depth".into(), (0..35).map(|i| i as f32 * 0.5).collect())],
        words: vec![("count".into(), (0..35).map(|i| u32::MAX - i).collect())],
        attributes: vec![("nulltrack.spp".into(), "64".into())],
    };
    image.write_exr(&path).unwrap();
    let back = RgbImage::read_exr(&path).unwrap();
    assert_eq!((back.width, back.height), (7, 5));
    assert_eq!(back.rgb, image.rgb);
    assert_eq!(back.variance, image.variance);
    assert_eq!(back.samples, image.samples);
    assert_eq!((back.extra, back.words), (image.extra, image.words));
    assert!(
        back.attributes
            .contains(&("nulltrack.spp".into(), "64".into()))
    );
}

#[test]
fn render_writes_exr_and_png_with_its_settings() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = dir.path().join("plume.toml");
    std::fs::write(&scene_path, small_plume_here(4)).unwrap();
    let exr = dir.path().join("out.exr");
    let out = nulltrack(&[
        "render",
        scene_path.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--spp",
        "3",
        "--pass-spp",
        "2",
        "--seed",
        "5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = RgbImage::read_exr(&exr).unwrap();
    assert_eq!((img.width, img.height), (24, 20));
    assert!(img.samples.as_ref().unwrap().iter().all(|n| *n == 3.0));
    let attr = |k: &str| {
        img.attributes
            .iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.clone())
            .unwrap()
    };
    assert_eq!(attr("nulltrack.passes"), "2");
    assert!(attr("nulltrack.scene").contains("seed = 5"));
    assert!(dir.path().join("out.png").exists());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("pass 2/2") && err.contains("lookups"), "{err}");
}

#[test]
fn render_of_a_bare_vdb_frames_it_and_writes_its_scene() {
    let dir = tempfile::tempdir().unwrap();
    let vdb = dir.path().join("plume.vdb");
    std::fs::copy(asset(SMOKE), &vdb).unwrap();
    let scene_out = dir.path().join("made.toml");
    let out = nulltrack(&[
        "render",
        vdb.to_str().unwrap(),
        "--up",
        "z",
        "--res",
        "16x12",
        "--spp",
        "1",
        "--scene-out",
        scene_out.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("plume.exr").exists() && dir.path().join("plume.png").exists());
    let made = Scene::load(&scene_out).unwrap();
    assert_eq!(made.file.camera.up, [0.0, 0.0, 1.0]);
    assert_eq!(made.file.camera.resolution, [16, 12]);
    let img = RgbImage::read_exr(&dir.path().join("plume.exr")).unwrap();
    // Framed: the plume covers the centre, the sky the corners.
    let centre = img.rgb[6 * 16 + 8];
    assert_ne!(centre, img.rgb[0]);
    let out = nulltrack(&["render", vdb.to_str().unwrap(), "--grid", "velocity"]);
    assert_clean_failure(&out, &["velocity", "vec3s"]);
    let out = nulltrack(&["render", vdb.to_str().unwrap(), "--grid", "shadow"]);
    assert_clean_failure(&out, &["'shadow'", "no positive values"]);
}

#[test]
fn an_interrupted_render_keeps_its_finished_passes() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = dir.path().join("plume.toml");
    std::fs::write(&scene_path, small_plume_here(100000)).unwrap();
    let exr = dir.path().join("out.exr");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_nulltrack"))
        .args([
            "render",
            scene_path.to_str().unwrap(),
            "-o",
            exr.to_str().unwrap(),
            "--pass-spp",
            "1",
            "--write-every",
            "1",
        ])
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !exr.exists() {
        assert!(start.elapsed().as_secs() < 60, "no pass finished");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("interrupted after"), "{err}");
    let img = RgbImage::read_exr(&exr).unwrap();
    let passes: f32 = img
        .attributes
        .iter()
        .find(|(k, _)| k == "nulltrack.passes")
        .unwrap()
        .1
        .parse()
        .unwrap();
    assert!((1.0..100000.0).contains(&passes));
    assert!(
        img.samples.unwrap().iter().all(|n| *n == passes),
        "every finished pass is in the image"
    );
    assert_no_temp_files(dir.path());
}

#[test]
fn bad_scenes_are_clear_errors_and_write_nothing() {
    let base = small_plume_here(1);
    let cases: Vec<(String, Vec<&str>)> = vec![
        ("[camera\n".to_string(), vec!["line 1"]),
        (
            base.replace("fov = 34.0", "fov = 34.0\nzoom = 2"),
            vec!["zoom"],
        ),
        (
            base.replace("eye = [4.2, -6.4, 3.2]", "eye = [1.22, 1.22, 1.6]"),
            vec!["camera.target", "different from camera.eye"],
        ),
        (
            base.replace("up = [0.0, 0.0, 1.0]", "up = [2.98, -7.62, 1.6]"),
            vec!["camera.up", "parallel"],
        ),
        (
            base.replace("resolution = [24, 20]", "resolution = [0, 20]"),
            vec!["camera.resolution"],
        ),
        (
            base.replace("density_scale = 14.0", "density_scale = -1.0"),
            vec!["medium.density_scale", "non-negative"],
        ),
        (
            base.replace("albedo = [0.92, 0.92, 0.92]", "albedo = [1.2, 0.5, 0.5]"),
            vec!["medium.albedo", "[0, 1]"],
        ),
        (base.replace("g = 0.35", "g = 1.0"), vec!["medium.g"]),
        (
            base.replace("pass_spp = 4", "pass_spp = 0"),
            vec!["render.pass_spp"],
        ),
        (
            base.replace("max_depth = 64", "max_depth = 0"),
            vec!["render.max_depth"],
        ),
        (
            base.replace("eye = [4.2, -6.4, 3.2]", "eye = [1e30, 1e30, 1e30]"),
            vec!["camera.eye", "within 1e7"],
        ),
        // Sizes computed from input are checked before anything is allocated.
        (
            base.replace("resolution = [24, 20]", "resolution = [20000, 20000]"),
            vec!["camera.resolution", "67M pixels"],
        ),
        (
            base.replace(
                "source = \"progressive\"",
                "source = \"progressive\"\nresolution = [1024, 1024, 1024]",
            ),
            vec!["render.majorant.resolution", "67M cells"],
        ),
        (
            base.replace(
                "source = \"progressive\"",
                "source = \"bake\"\nresolution = 1\nvoxel_size = 0.01",
            ),
            vec!["render.majorant.voxel_size", "lattice points per cell"],
        ),
        (
            base.replace("output = \"detailed\"", "output = \"far\"")
                + "\n[density.nodes.far]\nkind = \"transform\"\ninput = \"detailed\"\ntranslate = [1e30, 0, 0]\n",
            vec!["bad.toml", "1e30 scene units from the origin", "placements"],
        ),
        (
            base.replace("max_depth = 64", "max_depth = 64\nestimator = \"fast\""),
            vec!["render.estimator", "`clamped` or `unclamped`", "line "],
        ),
        // Checked before any file is loaded: the missing grid file is not what fails.
        (
            base.replace("max_depth = 64", "max_depth = 64\nestimator = \"fast\"")
                .replace(".vdb", "-missing.vdb"),
            vec!["render.estimator"],
        ),
        (
            base.replace("octaves = 5", "octaves = 99")
                .replace(".vdb", "-missing.vdb"),
            vec!["density node", "octaves", "between 1 and 24"],
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (text, needles) in cases {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, &text).unwrap();
        let exr = dir.path().join("bad.exr");
        let out = nulltrack(&[
            "render",
            path.to_str().unwrap(),
            "-o",
            exr.to_str().unwrap(),
        ]);
        assert_clean_failure(&out, &needles);
        assert!(!exr.exists(), "an image was written for a bad scene");
    }
    let good = dir.path().join("good.toml");
    std::fs::write(&good, &base).unwrap();
    let out = nulltrack(&[
        "render",
        good.to_str().unwrap(),
        "-o",
        "/nonexistent-dir/x.exr",
    ]);
    assert_clean_failure(&out, &["/nonexistent-dir/x.exr"]);
    let out = nulltrack(&["render", good.to_str().unwrap(), "--set", "medium.g=-3"]);
    assert_clean_failure(&out, &["medium.g"]);
    let out = nulltrack(&[
        "render",
        good.to_str().unwrap(),
        "--set",
        "render.majorant.source=\"bogus\"",
    ]);
    assert_clean_failure(
        &out,
        &[
            "render.majorant.source",
            "bogus",
            "\"bound\", \"bake\", \"progressive\" or \"fixed\"",
        ],
    );
    // A key of another kind or source is refused by name, not ignored.
    for (set, key) in [
        ("render.majorant.value=3", "render.majorant.value"),
        (
            "render.majorant.voxel_size=0.1",
            "render.majorant.voxel_size",
        ),
    ] {
        let out = nulltrack(&["render", good.to_str().unwrap(), "--set", set]);
        assert_clean_failure(&out, &[key, "does not apply to kind = \"grid\""]);
    }
}

#[test]
fn outputs_that_would_clobber_or_hang_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = dir.path().join("plume.toml");
    std::fs::write(&scene_path, small_plume_here(1)).unwrap();
    let s = scene_path.to_str().unwrap();
    let fifo = dir.path().join("fifo.exr");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a NUL-terminated path; mkfifo only creates a file.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
    let png = dir.path().join("o.png");
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        // The EXR named .png would be overwritten by its own preview.
        (
            vec!["render", s, "-o", png.to_str().unwrap()],
            vec!["o.png", ".exr"],
        ),
        // A directory, and a pipe, are not files to replace.
        (
            vec!["render", s, "-o", dir.path().to_str().unwrap()],
            vec!["not a regular file"],
        ),
        (
            vec!["render", s, "-o", fifo.to_str().unwrap()],
            vec!["fifo.exr", "not a regular file"],
        ),
        // A pipe as input would block for ever.
        (
            vec!["render", fifo.to_str().unwrap()],
            vec!["fifo.exr", "not a regular file"],
        ),
        (
            vec!["info", fifo.to_str().unwrap()],
            vec!["fifo.exr", "not a regular file"],
        ),
    ];
    for (args, needles) in cases {
        assert_clean_failure(&nulltrack_within(20, &args), &needles);
    }
    assert!(!png.exists(), "nothing written under the refused name");
    let meta = std::fs::metadata(&fifo).unwrap();
    assert!(!meta.is_file(), "the pipe is still a pipe");
    assert_no_temp_files(dir.path());
    // A smaller --spp than the scene's pass size just renders: the passes shrink to it.
    let exr = dir.path().join("one.exr");
    let out = nulltrack(&["render", s, "--spp", "1", "-o", exr.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("1 spp in passes of 1"), "{err}");
}

#[test]
fn a_graph_deeper_than_the_limit_is_refused_not_a_stack_overflow() {
    let mut text = String::from(
        "[camera]\neye = [0, -5, 0]\ntarget = [0, 0, 0]\nup = [0, 0, 1]\n[medium]\ndensity_scale = 1.0\n[density]\noutput = \"n10000\"\n[density.nodes.n0]\nkind = \"sphere\"\nradius = 1.0\n",
    );
    for i in 1..=10_000 {
        text += &format!(
            "[density.nodes.n{i}]\nkind = \"affine\"\ninput = \"n{}\"\n",
            i - 1
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("deep.toml");
    std::fs::write(&path, text).unwrap();
    let out = nulltrack_within(60, &["render", path.to_str().unwrap(), "--res", "8x8"]);
    assert_clean_failure(&out, &["256 nodes deep", "deep.toml"]);
}

/// Writes a "density" grid of voxel size `voxel` holding the `n^3` block `values` (z
/// fastest) at the origin.
fn write_block(path: &std::path::Path, voxel: f64, n: i32, values: &[f32]) {
    let mut w = nulltrack::vdb::VdbWriter::default();
    w.add_grid(
        "density",
        glam::DMat4::from_scale(glam::DVec3::splat(voxel)),
        nulltrack::vdb::Storage::Float,
    )
    .unwrap();
    w.set_block(glam::IVec3::ZERO, glam::IVec3::splat(n), values)
        .unwrap();
    w.write(path).unwrap();
}

#[test]
fn a_bare_vdb_stored_dense_is_framed_where_it_has_density() {
    // 64^3 active voxels (all negative: no density) holding a 6^3 blob of density 1 near a
    // corner: the camera aims at the blob, not at the middle of the active box.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dense.vdb");
    let n = 64;
    let blob = |i: i32| (50..56).contains(&i);
    let (mut values, mut blob_voxels) = (Vec::new(), 0);
    for x in 0..n {
        for y in 0..n {
            for z in 0..n {
                let inside = blob(x) && blob(y + 45) && blob(z + 30);
                blob_voxels += inside as u32;
                values.push(if inside { 1.0 } else { -1e-3 });
            }
        }
    }
    assert_eq!(blob_voxels, 216);
    write_block(&path, 0.1, n, &values);
    let (scene, _) =
        nulltrack::scene::scene_for_vdb(&path, None, Some(nulltrack::scene::Up::Y), false).unwrap();
    let target = Vec3::from(scene.camera.target);
    let centre = Vec3::new(5.25, 0.75, 2.25);
    assert!(
        (target - centre).abs().max_element() < 0.2,
        "the camera aims at {target}, the blob is at {centre}"
    );
}

#[test]
fn ctrl_c_before_the_first_pass_ends_the_render_at_once() {
    // A pilot of 4096 lookups in each of 64^3 cells takes minutes: Ctrl-C during it ends the
    // process within a second or so, with a clear message and no file.
    let dir = tempfile::tempdir().unwrap();
    let exr = dir.path().join("out.exr");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_nulltrack"))
        .args([
            "render",
            scene("procedural_cloud.toml").to_str().unwrap(),
            "--set",
            "render.majorant.pilot=4096",
            "-o",
            exr.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // SAFETY: signalling our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let start = std::time::Instant::now();
    let out = child.wait_with_output().unwrap();
    assert!(start.elapsed().as_secs_f64() < 5.0, "it kept building");
    assert_clean_failure(
        &out,
        &["interrupted before the first pass", "nothing was written"],
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().next().is_none(),
        "no file"
    );
}

#[test]
fn a_bare_vdb_beyond_float_precision_is_refused_naming_the_file() {
    // Voxels of 1e30 (a zeroed or corrupted transform looks like this): the error is about
    // the file's transform, not about a camera the user never wrote.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.vdb");
    write_block(&path, 1e30, 2, &[1.0; 8]);
    let p = path.to_str().unwrap();
    let err = assert_clean_failure(&nulltrack(&["render", p]), &[p, "1e7", "transform"]);
    assert!(!err.contains("camera"), "{err}");
}

#[test]
fn tiles_declaring_huge_regions_render_in_time_proportional_to_what_is_stored() {
    // tests/data/tiles.vdb (make_fixtures.py): 4.4e12 voxels of one active tile value in a
    // 1.7 KB grid, and 6.9e10 voxels of NaN tiles around a 64^3 block. Both render (the NaN
    // read as 0, and counted), within a limit that work per declared voxel would blow.
    let dir = tempfile::tempdir().unwrap();
    let file = test_data("tiles.vdb");
    for grid in ["huge_tile", "nan_tile"] {
        let exr = dir.path().join(format!("{grid}.exr"));
        let out = nulltrack_within(
            60,
            &[
                "render",
                file.to_str().unwrap(),
                "--grid",
                grid,
                "--res",
                "16x16",
                "--spp",
                "2",
                "--no-png",
                "-o",
                exr.to_str().unwrap(),
            ],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{grid}: {err}");
        let img = RgbImage::read_exr(&exr).unwrap();
        assert!(img.rgb.iter().all(|c| c.is_finite()), "{grid}");
        if grid == "nan_tile" {
            assert!(err.contains("NaN/inf densities read as 0"), "{err}");
        }
    }
}

#[test]
fn a_grid_of_thousands_of_root_tiles_renders_in_seconds() {
    // tests/data/root_tiles.vdb (make_fixtures.py): 16^3 root tiles of 1.0 (2.8e14 voxels).
    // Each majorant cell's range query walked every root entry: 50 s to the first pixel of a
    // 16x16 render (2.3e15 voxels in 32^3 tiles: past two minutes); now a cell looks up its
    // own root slots.
    let dir = tempfile::tempdir().unwrap();
    let exr = dir.path().join("roots.exr");
    let file = test_data("root_tiles.vdb");
    let args = [
        "render",
        file.to_str().unwrap(),
        "--res",
        "16x16",
        "--spp",
        "1",
    ];
    let out = nulltrack_within(
        15,
        &[&args[..], &["--no-png", "-o", exr.to_str().unwrap()]].concat(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = RgbImage::read_exr(&exr).unwrap();
    assert!(img.rgb.iter().all(|c| c.is_finite()));
}

#[test]
fn the_excess_relmse_is_zero_for_noise_alone_and_the_squared_bias_for_a_shift() {
    // 400 pixels of 64 samples, uniform around 0.5 with variance 0.35^2 / 12; each pixel's
    // term has a standard deviation of about 1.7e-3, their mean over 1200 channels 5e-5.
    let film = |seed: u64, shift: f32| {
        let mut rng = Rng::new(seed, 0);
        let mut f = Film::new(20, 20);
        for p in &mut f.pixels {
            for _ in 0..64 {
                p.add(Vec3::splat(0.5 + shift + (rng.next_f32() - 0.5) * 0.35));
            }
        }
        f
    };
    let (a, b) = (film(1, 0.0), film(2, 0.0));
    let tol = 4.5 * 5e-5;
    let noise_only = nulltrack::measure::compare::excess_rel_mse(&a, &b);
    assert!(noise_only.abs() < tol, "{noise_only}");
    let shifted = nulltrack::measure::compare::excess_rel_mse(&a, &film(3, 0.05));
    let expected = 0.05f64.powi(2) / (0.55f64.powi(2) + 0.01);
    assert!((shifted - expected).abs() < tol, "{shifted} vs {expected}");
}

/// Every scene we ship renders from what the repository holds (CI runs on a fresh clone, so
/// an asset left out by `.gitignore` fails here): a pass of one sample at 16x16 each, finite.
#[test]
fn every_shipped_scene_renders_from_the_repository() {
    let mut scenes = Vec::new();
    for dir in [scene(""), scene("stress"), test_data("")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") || nulltrack::scene::usd::is_usd(&path)
            {
                scenes.push(path);
            }
        }
    }
    assert!(scenes.len() > 10, "found only {scenes:?}");
    let small = ["camera.resolution=[16, 16]".to_string()];
    for path in scenes {
        let framing = nulltrack::scene::Framing::default();
        let (mut s, _) = Scene::open(&path, &framing, &small).unwrap_or_else(|e| panic!("{e:#}"));
        if let Ok(first) = s.at_frame(1) {
            s = first; // a sequence renders its first frame
        }
        let mut r = Renderer::new(&s).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        r.pass(1);
        let film = r.film();
        assert!(
            film.pixels.iter().all(|p| p.mean().is_finite()),
            "{}: non-finite pixels",
            path.display()
        );
    }
}
