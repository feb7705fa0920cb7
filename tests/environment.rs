//! HDR environment maps: the sampling density integrates to 1 and matches the samples and the
//! map, orientation and rotation, a medium lit by a map against quadrature of single
//! scattering, and bad maps.

mod common;

use common::*;
use glam::Vec3;
use nulltrack::files::image::RgbImage;
use nulltrack::light::envmap::EnvMap;
use nulltrack::render::Renderer;
use nulltrack::rng::Rng;
use nulltrack::scene::Scene;
use std::f64::consts::PI;

/// A 32x16 map: a dim blue-grey sky brighter towards the zenith, a dark ground, and one
/// bright warm patch (a softbox) at u in [0.6, 0.7), v in [0.25, 0.375); every pixel a little
/// brighter than the one before, so that a radiance names its pixel.
fn softbox_pixels() -> Vec<Vec3> {
    let (w, h) = (32, 16);
    let mut px = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let v = (r as f32 + 0.5) / h as f32;
            let sky = if v < 0.5 {
                Vec3::new(0.2, 0.25, 0.35) * (1.0 - v)
            } else {
                Vec3::splat(0.03)
            };
            let patch = (19..22).contains(&c) && (4..6).contains(&r);
            let v = if patch {
                Vec3::new(40.0, 30.0, 20.0)
            } else {
                sky
            };
            px.push(v * (1.0 + 1e-3 * px.len() as f32));
        }
    }
    px
}

fn softbox(up: Vec3, rotate: f32) -> EnvMap {
    EnvMap::new("test", (32, 16), softbox_pixels(), up, rotate, Vec3::ONE).unwrap()
}

/// Directions on a (theta, phi) grid about +z, with their solid angles.
fn sphere_grid(n_theta: usize, n_phi: usize) -> impl Iterator<Item = (Vec3, f64)> {
    (0..n_theta).flat_map(move |i| {
        let t = PI * (i as f64 + 0.5) / n_theta as f64;
        (0..n_phi).map(move |j| {
            let p = 2.0 * PI * (j as f64 + 0.5) / n_phi as f64;
            let w = Vec3::new(
                (t.sin() * p.cos()) as f32,
                (t.sin() * p.sin()) as f32,
                t.cos() as f32,
            );
            let d_omega = t.sin() * (PI / n_theta as f64) * (2.0 * PI / n_phi as f64);
            (w, d_omega)
        })
    })
}

#[test]
fn the_map_density_integrates_to_one_and_follows_the_map() {
    let map = softbox(Vec3::Z, 0.0);
    let total: f64 = sphere_grid(640, 1280)
        .map(|(w, d)| map.pdf(w) as f64 * d)
        .sum();
    assert!(
        (total - 1.0).abs() < 2e-3,
        "the density integrates to {total}"
    );
    // Proportional to the brightest channel within a row (same solid angle per pixel): the
    // patch against the sky beside it.
    let at = |u: f32, v: f32| {
        let (t, p) = (std::f32::consts::PI * v, std::f32::consts::TAU * (0.5 - u));
        Vec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
    };
    let (patch, sky) = (at(0.64, 0.3), at(0.2, 0.3));
    let ratio = map.pdf(patch) / map.pdf(sky);
    let expected = map.radiance(patch).max_element() / map.radiance(sky).max_element();
    assert!(
        (ratio / expected - 1.0).abs() < 1e-3,
        "{ratio} vs {expected}"
    );
    assert_eq!(map.radiance(patch), softbox_pixels()[4 * 32 + 20]);
}

#[test]
fn map_samples_follow_the_density_by_chi_square() {
    // Bins: the map's pixels, in (u, v); expected counts from the density integrated over
    // each pixel numerically.
    let map = softbox(Vec3::new(0.3, 1.0, 0.2), 35.0);
    let (w, h) = (32usize, 16usize);
    let n = 400_000;
    let mut rng = Rng::new(5, 0);
    // A radiance names its pixel.
    let px = softbox_pixels();
    let pixel_of = |l: Vec3| px.iter().position(|p| *p == l).expect("a pixel's radiance");
    let mut observed = vec![0u64; w * h];
    let mut disagree = 0;
    for _ in 0..n {
        let (d, pdf) = map.sample(rng.next_f32(), rng.next_f32());
        assert!(pdf > 0.0);
        // The density the sample reports is the density of where it landed (up to rounding
        // at a pixel's edge, where the direction may fall into its neighbour).
        disagree += ((pdf / map.pdf(d) - 1.0).abs() > 1e-2) as u32;
        observed[pixel_of(map.radiance(d))] += 1;
    }
    assert!(
        disagree < n / 10_000,
        "{disagree} samples disagree with pdf()"
    );
    // Expected mass per pixel: the density integrated over a fine grid of directions.
    let mut mass = vec![0.0f64; w * h];
    for (d, d_omega) in sphere_grid(800, 1600) {
        mass[pixel_of(map.radiance(d))] += map.pdf(d) as f64 * d_omega;
    }
    let (mut chi2, mut dof) = (0.0, 0);
    for (o, m) in observed.iter().zip(&mass) {
        let e = m * n as f64;
        if e > 20.0 {
            chi2 += (*o as f64 - e).powi(2) / e;
            dof += 1;
        }
    }
    // dof - 1 degrees of freedom; the 99.9% quantile is below dof + 5 sqrt(2 dof) here.
    let limit = (dof - 1) as f64 + 5.0 * (2.0 * (dof - 1) as f64).sqrt();
    assert!(
        chi2 < limit,
        "chi-square {chi2} for {} degrees of freedom",
        dof - 1
    );
}

#[test]
fn the_map_is_oriented_like_blender_and_rotates_about_up() {
    let map = softbox(Vec3::Z, 0.0);
    // Blender's (Cycles') convention, u = 0.5 - atan2(y, x) / 2 pi: the patch's centre column
    // 20.5 of 32 (u = 0.64) lies at azimuth 2 pi (0.5 - u) from +x, clockwise seen from above.
    let az = std::f32::consts::TAU * (0.5 - 20.5 / 32.0);
    // Row 5's middle (its top edge would be a rounding away from row 4).
    let v = 5.5 / 16.0;
    let t = std::f32::consts::PI * v;
    let dir = Vec3::new(t.sin() * az.cos(), t.sin() * az.sin(), t.cos());
    let patch = softbox_pixels()[5 * 32 + 20];
    assert_eq!(map.radiance(dir), patch);
    // Rotated by 90 degrees about +z, the patch moves 90 degrees anticlockwise.
    let rotated = softbox(Vec3::Z, 90.0);
    let turned = Vec3::new(-dir.y, dir.x, dir.z);
    assert_eq!(rotated.radiance(turned), patch);
    assert_ne!(rotated.radiance(dir), patch);
    // With y up, the zenith row is seen along +y (at a pole, any of its columns).
    let y_up = softbox(Vec3::Y, 0.0);
    assert!(softbox_pixels()[..32].contains(&y_up.radiance(Vec3::Y)));
    // The nadir is in the bottom row (at a pole, any of its columns).
    assert!(softbox_pixels()[32 * 15..].contains(&y_up.radiance(-Vec3::Y)));
}

/// The cube lit by `map` only, seen along +y through (0.1, -0.2), by quadrature: the map seen
/// through the cube plus single scattering (isotropic phase). The map must not change along
/// the camera's pixel (the camera jitters its rays).
fn single_scattering_under(map: &EnvMap, sigma: f64, albedo: f64) -> Vec3 {
    let x0 = glam::DVec3::new(0.1, -1.0, -0.2);
    let direct = map.radiance(Vec3::Y).as_dvec3() * (-2.0 * sigma).exp();
    let dirs: Vec<(Vec3, f64)> = sphere_grid(256, 512).collect();
    let n_t = 100;
    let dt = 2.0 / n_t as f64;
    let mut scattered = glam::DVec3::ZERO;
    for i in 0..n_t {
        let t = (i as f64 + 0.5) * dt;
        let p = x0 + glam::DVec3::Y * t;
        let mut inscatter = glam::DVec3::ZERO;
        for (w, d_omega) in &dirs {
            let s = exit_distance(p, w.as_dvec3());
            inscatter += map.radiance(*w).as_dvec3() * ((-sigma * s).exp() * d_omega / (4.0 * PI));
        }
        scattered += inscatter * (albedo * sigma * (-sigma * t).exp() * dt);
    }
    (direct + scattered).as_vec3()
}

#[test]
fn a_medium_under_a_map_matches_quadrature_of_single_scattering() {
    // Tilted, so that the camera's direction (+y) is not on the horizon, a row's edge.
    const UP: [f32; 3] = [0.0, -0.3, 1.0];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("softbox.exr");
    RgbImage {
        width: 32,
        height: 16,
        rgb: softbox_pixels(),
        ..Default::default()
    }
    .write_exr(&path)
    .unwrap();
    let (sigma, albedo) = (2.0f32, 0.8f32);
    let extra = format!(
        "[environment]\nmap = {:?}\nrotate = 20.0\nup = {UP:?}\n[render]\nmax_depth = 1",
        path.to_str().unwrap()
    );
    let text = cube_scene(sigma, albedo, &extra, [0.1, -0.2]);
    let scene = Scene::parse(&text, &scene("test.toml"), &[]).unwrap_or_else(|e| panic!("{e:#}"));
    let mut r = Renderer::new(&scene).unwrap_or_else(|e| panic!("{e:#}"));
    r.pass(300_000);
    let p = r.film().pixels[0];
    let map = EnvMap::load(&path, Vec3::from(UP), 20.0, Vec3::ONE).unwrap();
    let expected = single_scattering_under(&map, sigma as f64, albedo as f64);
    let z = ((p.mean().as_vec3() - expected) / p.variance_of_mean().as_vec3().powf(0.5))
        .abs()
        .max_element();
    assert!(z < 4.0, "{} against {expected} (z = {z})", p.mean());
}

#[test]
fn bad_maps_are_clear_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, w: usize, h: usize, f: &dyn Fn(usize) -> Vec3| {
        let path = dir.path().join(name);
        RgbImage {
            width: w,
            height: h,
            rgb: (0..w * h).map(f).collect(),
            ..Default::default()
        }
        .write_exr(&path)
        .unwrap();
        path
    };
    let square = write("square.exr", 16, 16, &|_| Vec3::ONE);
    let nan = write("nan.exr", 16, 8, &|i| {
        if i == 19 { Vec3::NAN } else { Vec3::ONE }
    });
    let negative = write("negative.exr", 16, 8, &|i| {
        if i == 5 {
            Vec3::new(1.0, -2.0, 0.0)
        } else {
            Vec3::ONE
        }
    });
    let text_file = dir.path().join("notes.exr");
    std::fs::write(&text_file, "not an image").unwrap();
    let cases = [
        (dir.path().join("missing.exr"), "missing.exr"),
        (text_file, "notes.exr"),
        (square, "twice as wide as it is high (got 16x16)"),
        (nan, "pixel (3, 1)"),
        (negative, "pixel (5, 0)"),
    ];
    for (path, needle) in cases {
        let extra = format!("[environment]\nmap = {:?}", path.to_str().unwrap());
        let text = cube_scene(1.0, 0.5, &extra, [0.0, 0.0]);
        let scene = Scene::parse(&text, &scene("test.toml"), &[]).unwrap();
        let err = match Renderer::new(&scene) {
            Ok(_) => panic!("{}: accepted", path.display()),
            Err(e) => format!("{e:#}"),
        };
        assert!(
            err.contains(needle) && err.contains("environment.map"),
            "{}: {err}",
            path.display()
        );
    }
    for (extra, needle) in [
        ("[environment]\nup = [0.0, 0.0, 0.0]", "environment.up"),
        ("[environment]\nrotate = inf", "environment.rotate"),
        (
            "[environment]\nradiance = [1.0, -1.0, 1.0]",
            "environment.radiance",
        ),
    ] {
        let text = cube_scene(1.0, 0.5, extra, [0.0, 0.0]);
        let err = format!(
            "{:#}",
            Scene::parse(&text, &scene("test.toml"), &[]).unwrap_err()
        );
        assert!(err.contains(needle), "{extra}: {err}");
    }
}

/// A 64x32 map whose columns all differ (red rising, green falling across), written into
/// `dir`; with its column colours.
fn column_map(dir: &std::path::Path) -> (std::path::PathBuf, Vec<Vec3>) {
    let (w, h) = (64, 32);
    let columns: Vec<Vec3> = (0..w)
        .map(|c| Vec3::new(c as f32 / w as f32, 1.0 - c as f32 / w as f32, 0.5))
        .collect();
    let img = RgbImage {
        width: w,
        height: h,
        rgb: (0..w * h).map(|i| columns[i % w]).collect(),
        variance: None,
        samples: None,
        extra: Vec::new(),
        words: Vec::new(),
        attributes: Vec::new(),
    };
    let map = dir.join("columns.exr");
    img.write_exr(&map).unwrap();
    (map, columns)
}

/// The views the orientation tests take, (name, azimuth in degrees anticlockwise from +x seen
/// from above, the column it sees): +x, +y and -y, each turned half a column clockwise so that
/// the ray meets the middle of the column that starts there.
fn views() -> [(&'static str, f32, usize); 3] {
    let half = 180.0 / 64.0;
    [
        ("px", -half, 32),
        ("py", 90.0 - half, 16),
        ("ny", -90.0 - half, 48),
    ]
}

/// What nulltrack's camera at the origin (z up, field of view 0.01 degrees) sees of `map`
/// looking horizontally at `azimuth`, through an empty stretch of sky.
fn nulltrack_view(map: &std::path::Path, azimuth: f32) -> Vec3 {
    let a = azimuth.to_radians();
    let text = format!(
        r#"
[camera]
eye = [0.0, 0.0, 0.0]
target = [{}, {}, 0.0]
up = [0.0, 0.0, 1.0]
fov = 0.01
resolution = [1, 1]
[environment]
map = "{}"
[medium]
density_scale = 1.0
[render]
spp = 1
[density]
output = "far"
[density.nodes.far]
kind = "sphere"
center = [0.0, 0.0, -50.0]
radius = 1.0
"#,
        a.cos(),
        a.sin(),
        map.display()
    );
    let scene = Scene::parse(&text, &map.with_extension("toml"), &[]).unwrap();
    let mut r = Renderer::new(&scene).unwrap();
    r.pass(1);
    r.film().pixels[0].mean().as_vec3()
}

/// As in Blender: a camera looking along +x (z up) sees the map's centre column at the
/// horizon, one looking along +y the column a quarter of the way across (u = 0.25), along
/// -y three quarters.
#[test]
fn a_camera_looking_along_plus_x_sees_the_maps_centre_column_as_in_blender() {
    let dir = tempfile::tempdir().unwrap();
    let (map, columns) = column_map(dir.path());
    for (name, azimuth, column) in views() {
        let seen = nulltrack_view(&map, azimuth);
        assert!(
            (seen - columns[column]).abs().max_element() < 1e-6,
            "{name}: saw {seen}, column {column} is {}",
            columns[column]
        );
    }
}

/// Tests that run a tool beside nulltrack (Blender, a scheduler, pip's packages), which
/// `scripts/setup.sh --tests` installs: the full suite runs them, the quick tier
/// (`scripts/test-quick.sh`) skips every `external::` test.
mod external {
    use super::*;

    /// Blender itself (Debian's blender 3.4, Cycles) renders the same views of the same map
    /// (scripts/blender/envmap_views.py) and sees what nulltrack sees.
    #[test]
    fn blender_sees_a_map_along_each_direction_as_nulltrack_does() {
        let dir = tempfile::tempdir().unwrap();
        let (map, _) = column_map(dir.path());
        let mut args = vec![
            map.to_str().unwrap().to_string(),
            dir.path().to_str().unwrap().to_string(),
        ];
        args.extend(views().map(|(name, azimuth, _)| format!("{name}:{azimuth}")));
        run_blender("envmap_views.py", &args);
        for (name, azimuth, _) in views() {
            let img = RgbImage::read_exr(&dir.path().join(format!("{name}.exr"))).unwrap();
            let ours = nulltrack_view(&map, azimuth);
            for p in &img.rgb {
                assert!(
                    (*p - ours).abs().max_element() < 1e-4,
                    "{name}: Blender sees {p}, nulltrack {ours}"
                );
            }
        }
    }
}
