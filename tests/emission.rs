//! Emission and pyro files: blackbody radiance and colour against Planck's law, emitting media
//! against closed forms and quadrature (bounding and clamping majorants), bad emission input,
//! and bare pyro files rendered as fire (and their colour grids as the albedo).

mod common;

use common::*;
use glam::Vec3;
use nulltrack::files::image::RgbImage;
use nulltrack::medium::blackbody;
use nulltrack::render::Renderer;
use nulltrack::scene::Scene;

/// The cube seen along +y through (0.1, -0.2); `extra` adds tables (emission, render).
fn emitting_cube(sigma: f32, albedo: f32, extra: &str) -> String {
    cube_scene(sigma, albedo, extra, [0.1, -0.2])
}

/// The pixel's mean and the variance of that mean, per channel, after `spp` samples.
fn pixel(text: &str, spp: u32) -> (Vec3, Vec3) {
    let mut r = Renderer::new(&scene_from(text)).unwrap_or_else(|e| panic!("{e:#}"));
    r.pass(spp);
    let p = r.film().pixels[0];
    (p.mean().as_vec3(), p.variance_of_mean().as_vec3())
}

/// The largest |z| over the channels.
fn z_max(got: Vec3, expected: Vec3, var: Vec3) -> f32 {
    ((got - expected) / var.max(Vec3::splat(1e-20)).powf(0.5))
        .abs()
        .max_element()
}

#[test]
fn total_blackbody_radiance_is_plancks_law_integrated() {
    for t in [800.0f64, 1500.0, 3000.0, 6500.0, 12000.0] {
        // The integral over wavelength in ln(lambda) from 10 nm to 10 mm: the trapezoid rule.
        let n = 200_000;
        let (a, b) = ((10e-9f64).ln(), (10e-3f64).ln());
        let h = (b - a) / n as f64;
        let f = |i: usize| {
            let l = (a + i as f64 * h).exp();
            blackbody::planck(l, t) * l
        };
        let integral = h * ((1..n).map(f).sum::<f64>() + 0.5 * (f(0) + f(n)));
        let ours = blackbody::total_radiance(t as f32) as f64 * 1e6;
        let rel = (ours - integral).abs() / integral;
        assert!(
            rel < 1e-4,
            "{t} K: {ours} against Planck's {integral} (rel {rel})"
        );
    }
}

#[test]
fn blackbody_colours_match_the_planckian_locus() {
    // CIE illuminant A is Planck's law at 2856 K (today's radiation constants; the CIE
    // writes it as 2848 K with c2 = 1.435e-2 m K): chromaticity (0.44757, 0.40745). The CIE
    // table summed every 5 nm over 360-830 nm lands within 5e-5 of it.
    let [x, y, z] = blackbody::xyz(2856.0);
    let (cx, cy) = (x / (x + y + z), y / (x + y + z));
    assert!(
        (cx - 0.44757).abs() < 1e-4 && (cy - 0.40745).abs() < 1e-4,
        "2856 K at ({cx}, {cy}), illuminant A at (0.44757, 0.40745)"
    );
    // About 6500 K a blackbody is near D65, the white of Rec.709: all channels near 1.
    let w = blackbody::color_exact(6500.0);
    assert!((w - Vec3::ONE).abs().max_element() < 0.1, "6500 K is {w}");
    // Cooler is redder: red above green above blue, and luminance 1 where no channel clips.
    for t in [1200.0f32, 1800.0, 2500.0, 4000.0] {
        let c = blackbody::color(t);
        assert!(c.x > c.y && c.y > c.z, "{t} K is {c}");
    }
    let c = blackbody::color_exact(4000.0);
    let luminance = 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    assert!(
        (luminance - 1.0).abs() < 1e-3,
        "4000 K luminance {luminance}"
    );
    // The table between its entries against the integral itself.
    for t in [777.0f32, 1234.5, 2856.0, 5005.0, 9999.0, 19995.0] {
        let (a, b) = (blackbody::color(t), blackbody::color_exact(t as f64));
        assert!(
            (a - b).abs().max_element() < 2e-3 * b.max_element(),
            "{t} K: table {a}, integral {b}"
        );
    }
    assert_eq!(blackbody::radiance(0.0), Vec3::ZERO);
    assert_eq!(blackbody::radiance(-5.0), Vec3::ZERO);
}

#[test]
fn an_emitting_absorbing_slab_gives_le_times_one_minus_transmittance() {
    // Through 2 units of a pure absorber, L = Le (1 - exp(-2 sigma)), per channel; Le from a
    // constant strength and colour, and from a constant temperature.
    let sigma = 0.7f32;
    let opacity = 1.0 - (-2.0 * sigma).exp();
    for (emission, le) in [
        (
            "strength = 2.0\ncolor = [1.0, 0.5, 0.25]",
            Vec3::new(2.0, 1.0, 0.5),
        ),
        (
            "temperature = 2400.0\nblackbody_intensity = 3.0",
            3.0 * blackbody::radiance(2400.0),
        ),
    ] {
        let text = emitting_cube(sigma, 0.0, &format!("[emission]\n{emission}"));
        let (got, var) = pixel(&text, 40_000);
        let expected = le * opacity;
        let z = z_max(got, expected, var);
        assert!(z < 4.0, "{emission}: {got} against {expected} (z = {z})");
    }
}

/// `convention = "coefficient"`: the medium emits `Le` per unit length, so through 2 units
/// of a pure absorber `L = Le (1 - exp(-2 sigma)) / sigma` (not `Le (1 - exp(-2 sigma))`),
/// whatever the albedo; under a clamping majorant the clamped medium's (sigma = majorant).
#[test]
fn a_coefficient_emits_per_unit_length_whatever_the_density() {
    let sigma = 0.7f32;
    let cases = [
        (String::new(), sigma),
        (
            "[render.majorant]\nkind = \"global\"\nvalue = 0.3".to_string(),
            0.3,
        ),
    ];
    for (majorant, seen) in cases {
        for sampling in SAMPLINGS {
            let text = emitting_cube(
                sigma,
                0.0,
                &format!(
                    "[emission]\nstrength = 2.0\nconvention = \"coefficient\"\n\
                     sampling = \"{sampling}\"\n{majorant}"
                ),
            );
            let (got, var) = pixel(&text, 40_000);
            let expected = Vec3::splat(2.0 * (1.0 - (-2.0 * seen).exp()) / seen);
            let z = z_max(got, expected, var);
            assert!(
                z < 4.0,
                "{sampling} {majorant}: {got} against {expected} (z = {z})"
            );
        }
    }
}

#[test]
fn a_clamped_majorant_emits_with_the_clamped_absorption() {
    // A fixed global majorant at a third of sigma_t, clamped (a progressive majorant before
    // it has learned): the image is the clamped medium's (sigma = majorant), whose emission
    // is its own sigma_a's.
    let sigma = 1.5f32;
    let maj = 0.5f32;
    let text = emitting_cube(
        sigma,
        0.0,
        &format!("[emission]\nstrength = 1.0\n[render.majorant]\nkind = \"global\"\nvalue = {maj}"),
    );
    let (got, var) = pixel(&text, 40_000);
    let expected = Vec3::splat(1.0 - (-2.0 * maj).exp());
    let z = z_max(got, expected, var);
    assert!(z < 4.0, "{got} against {expected} (z = {z})");
    let bounding = 1.0 - (-2.0 * sigma).exp();
    assert!(
        (got.x - bounding).abs() > 0.1,
        "the clamped image should differ from the bounding one ({bounding})"
    );
    // Scattering too, up to one event: tracking alone and with the emission sampled as a
    // light both render the clamped medium (quadrature at sigma = majorant).
    for sampling in SAMPLINGS {
        let text = emitting_cube(
            sigma,
            0.6,
            &format!(
                "[emission]\nstrength = 1.5\nsampling = \"{sampling}\"\n[render]\nmax_depth = 1\n\
                 [render.majorant]\nkind = \"global\"\nvalue = {maj}"
            ),
        );
        let (got, var) = pixel(&text, 100_000);
        let expected = emission_up_to_one_scattering(maj as f64, 0.6, 1.5, CUBE_ENTRY);
        let z = (got.x as f64 - expected) / (var.x as f64).sqrt();
        assert!(
            z.abs() < 4.0,
            "{sampling}: {} against {expected} (z = {z})",
            got.x
        );
    }
}

/// The two ways paths find emission (`emission.sampling`).
const SAMPLINGS: [&str; 2] = ["tracking", "light"];

/// Where the camera ray of `emitting_cube` enters the cube.
const CUBE_ENTRY: Vec3 = Vec3::new(0.1, -1.0, -0.2);

/// Emission seen directly and after one scattering event in the cube, by quadrature: along
/// the camera ray (entering at y = -1, from `x0`), `e^{-sigma t} sigma_a Le` plus
/// `sigma_s e^{-sigma t}` times, over the sphere of directions with the isotropic phase,
/// `(1 - albedo) Le (1 - e^{-sigma s(w)})`, `s(w)` the distance out of the cube.
fn emission_up_to_one_scattering(sigma: f64, albedo: f64, le: f64, x0: Vec3) -> f64 {
    let n_t = 200;
    let (n_theta, n_phi) = (200, 200);
    let dt = 2.0 / n_t as f64;
    let sigma_a = (1.0 - albedo) * sigma;
    let direct = le * (1.0 - albedo) * (1.0 - (-2.0 * sigma).exp());
    let mut scattered = 0.0;
    for i in 0..n_t {
        let t = (i as f64 + 0.5) * dt;
        let p = x0.as_dvec3() + glam::DVec3::Y * t;
        let mut sphere = 0.0;
        for j in 0..n_theta {
            let cos = -1.0 + 2.0 * (j as f64 + 0.5) / n_theta as f64;
            let sin = (1.0 - cos * cos).sqrt();
            for k in 0..n_phi {
                let phi = std::f64::consts::TAU * (k as f64 + 0.5) / n_phi as f64;
                let w = glam::DVec3::new(sin * phi.cos(), sin * phi.sin(), cos);
                let s = exit_distance(p, w);
                // sigma_a Le integrated along w to the exit, over sigma (the transmittance's).
                sphere += sigma_a * le * (1.0 - (-sigma * s).exp()) / sigma;
            }
        }
        // Uniform over the sphere: the isotropic phase's 1/(4 pi) times the solid angle.
        let phase_mean = sphere / (n_theta * n_phi) as f64;
        scattered += albedo * sigma * (-sigma * t).exp() * phase_mean * dt;
    }
    direct + scattered
}

/// With `max_depth = 1` the path scatters once and its last flight still collects the
/// emission in front of it: the image is emission seen directly plus after one scattering
/// event, by tracking alone and with the emission sampled as a light.
#[test]
fn emission_with_scattering_matches_quadrature() {
    let (sigma, albedo, le) = (1.2f32, 0.6f32, 1.5f32);
    // As a coefficient, `Le` per unit length is the absorption convention's `sigma_a Le`.
    let sigma_a = (1.0 - albedo as f64) * sigma as f64;
    for (convention, le_absorbed) in [
        ("absorption", le as f64),
        ("coefficient", le as f64 / sigma_a),
    ] {
        let expected =
            emission_up_to_one_scattering(sigma as f64, albedo as f64, le_absorbed, CUBE_ENTRY);
        for sampling in SAMPLINGS {
            let text = emitting_cube(
                sigma,
                albedo,
                &format!(
                    "[emission]\nstrength = {le}\nsampling = \"{sampling}\"\n\
                     convention = \"{convention}\"\n[render]\nmax_depth = 1"
                ),
            );
            let (got, var) = pixel(&text, 100_000);
            let z = (got.x as f64 - expected) / (var.x as f64).sqrt();
            assert!(
                z.abs() < 4.0,
                "{convention}, {sampling}: {} against {expected} (z = {z})",
                got.x
            );
        }
    }
}

/// A small emitting sphere (strength from a sphere node) inside a larger scattering one:
/// the shell is lit only by the core. Rendered by tracking alone and with the emission
/// sampled as a light, every pixel agrees within noise (the difference's z below 4.5 on
/// each of 64 pixels and channels, and its mean square near 1).
#[test]
fn a_core_inside_a_scattering_shell_renders_the_same_sampled_as_a_light() {
    // Different seeds: renders sharing one would share every camera flight, and their
    // difference would be smaller than the two variances say.
    let text = |sampling: &str, seed: u32| {
        format!(
            r#"
[camera]
eye = [0.0, -4.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
fov = 30.0
resolution = [8, 8]
[environment]
radiance = [0.0, 0.0, 0.0]
[medium]
density_scale = 2.0
albedo = [0.9, 0.9, 0.9]
[emission]
strength = "core"
color = [20.0, 8.0, 2.0]
sampling = "{sampling}"
[render]
max_depth = 8
seed = {seed}
[density]
output = "shell"
[density.nodes.shell]
kind = "sphere"
radius = 1.0
[density.nodes.core]
kind = "sphere"
radius = 0.25
"#
        )
    };
    let film = |sampling: &str, seed: u32| {
        let mut r =
            Renderer::new(&scene_from(&text(sampling, seed))).unwrap_or_else(|e| panic!("{e:#}"));
        r.pass(4000);
        r.film().pixels.clone()
    };
    let (a, b) = (film("tracking", 1), film("light", 2));
    let mut z2 = Vec::new();
    for (p, q) in a.iter().zip(&b) {
        let d = (p.mean().as_vec3() - q.mean().as_vec3()).to_array();
        let var = (p.variance_of_mean().as_vec3() + q.variance_of_mean().as_vec3()).to_array();
        for (d, var) in d.into_iter().zip(var) {
            // Pixels that miss the sphere see nothing in either render: no information.
            if var == 0.0 {
                assert_eq!(d, 0.0, "{} against {}", p.mean(), q.mean());
                continue;
            }
            let z = d / var.sqrt();
            assert!(z.abs() < 4.5, "{} against {} (z {z})", p.mean(), q.mean());
            z2.push(z * z);
        }
    }
    assert!(
        z2.len() > 100,
        "only {} pixel channels see the sphere",
        z2.len()
    );
    // Values of z^2, each of mean 1 and variance 2: their mean within 5 sigma of 1.
    let mean = z2.iter().sum::<f32>() / z2.len() as f32;
    let tol = 5.0 * (2.0 / z2.len() as f32).sqrt();
    assert!((mean - 1.0).abs() < tol, "mean z^2 {mean}");
}

/// The light's density in each cell is the medium's emission bound over the cell's box,
/// divided by the sum of the bounds times the cell's volume (so it integrates to 1), each
/// cell holds that bound, and points fall into cells in proportion to their bounds (a
/// chi-square test over the cells expecting at least 20 of 200000 points, the rest pooled).
#[test]
fn the_emission_light_samples_cells_by_their_bounds() {
    let scene = Scene::load_with(
        &common::scene("fire.toml"),
        &["emission.sampling=\"light\"".to_string()],
    )
    .unwrap();
    let r = Renderer::new(&scene).unwrap();
    let light = r.volume_light.as_ref().expect("the fire emits");
    let grid = light.grid();
    // Each cell's density is its bound (the medium's, over the cell's box) over the sum of
    // the bounds times the cell's volume.
    let bounds: Vec<f64> = (0..grid.len() as u32)
        .map(|c| r.medium.emission_bound(&grid.cell_box(c)).unwrap().max(0.0) as f64)
        .collect();
    let volume = {
        let b = grid.cell_box(0);
        (b.max - b.min).element_product() as f64
    };
    let total: f64 = bounds.iter().sum();
    for (c, bound) in bounds.iter().enumerate() {
        let expected = bound / (total * volume);
        let got = light.pdf(grid.cell_box(c as u32).center()) as f64;
        assert!(
            (got - expected).abs() <= 1e-6 * expected,
            "cell {c}: density {got}, expected {expected}"
        );
    }
    let n = 200_000;
    let mut counts = vec![0u32; grid.len()];
    let mut rng = nulltrack::rng::Rng::new(7, 0);
    for _ in 0..n {
        let v = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let (p, _) = light.sample(rng.next_f32(), v);
        counts[grid.index(grid.cell_of(p)) as usize] += 1;
    }
    let total: f64 = grid.values.iter().map(|v| *v as f64).sum();
    let (mut chi2, mut dof, mut rest, mut rest_expected) = (0.0, 0usize, 0.0, 0.0);
    for (c, v) in grid.values.iter().enumerate() {
        let expected = n as f64 * *v as f64 / total;
        if expected >= 20.0 {
            chi2 += (counts[c] as f64 - expected).powi(2) / expected;
            dof += 1;
        } else {
            rest += counts[c] as f64;
            rest_expected += expected;
        }
    }
    chi2 += (rest - rest_expected).powi(2) / rest_expected.max(1.0);
    // dof bins minus the constraint of the total; chi^2 of k dof has mean k, variance 2k.
    let k = dof as f64;
    assert!(dof > 50, "only {dof} cells expect 20 points");
    assert!(
        (chi2 - k).abs() < 5.0 * (2.0 * k).sqrt(),
        "chi^2 {chi2} over {k} degrees of freedom"
    );
}

#[test]
fn bad_emission_input_is_a_clear_error() {
    let cases = [
        (
            "[emission]\ntemperature = \"nowhere\"",
            "emission.temperature names node 'nowhere'",
        ),
        ("[emission]\ntemperature = -300.0", "emission.temperature"),
        ("[emission]\ntemperature = 1e9", "emission.temperature"),
        ("[emission]\nstrength = nan", "emission.strength"),
        (
            "[emission]\nstrength = 1.0\ncolor = [1.0, -1.0, 0.0]",
            "emission.color",
        ),
        ("[emission]\nblackbody_intensity = 2.0", "nothing emits"),
        ("[emission]\nheat = 2.0", "unknown field `heat`"),
        (
            "[emission]\ntemperature = 1500.0\nlook = \"cycles\"",
            "expected `interpolated` or `blender`",
        ),
        ("[emission]\ntemperature = 1500.0\nlook = 1", "look"),
        (
            "[emission]\nstrength = 1.0\nsampling = \"nee\"",
            "expected `tracking` or `light`",
        ),
        ("[emission]\nstrength = 1.0\nsampling = true", "sampling"),
        (
            "[emission]\nstrength = 1.0\nconvention = \"cycles\"",
            "expected `absorption` or `coefficient`",
        ),
    ];
    for (extra, needle) in cases {
        let text = emitting_cube(1.0, 0.5, extra);
        let err = match Scene::parse(&text, &scene("test.toml"), &[]) {
            Ok(_) => panic!("{extra}: accepted"),
            Err(e) => format!("{e:#}"),
        };
        assert!(err.contains(needle), "{extra}: {err}");
    }
}

#[test]
fn negative_or_nan_temperatures_emit_nothing_and_are_counted() {
    // A temperature node that reads -2000 K wherever the cube has density.
    let text = emitting_cube(
        1.0,
        0.0,
        "[emission]\ntemperature = \"cold\"\n\
         [density.nodes.cold]\nkind = \"affine\"\ninput = \"cube\"\nscale = -2000.0",
    );
    let mut r = Renderer::new(&scene_from(&text)).unwrap_or_else(|e| panic!("{e:#}"));
    let report = r.pass(256);
    let p = r.film().pixels[0].mean();
    assert_eq!(p, glam::DVec3::ZERO, "no light but the (negative) emission");
    assert!(report.stats.bad_values > 0, "{:?}", report.stats);
}

#[test]
fn a_pyro_file_renders_as_fire_and_a_plain_one_as_smoke() {
    use nulltrack::medium::emission::{Input, Look};
    use nulltrack::scene::{Up, scene_for_vdb};
    use nulltrack::vdb::Storage;
    let (fire, chose) =
        scene_for_vdb(&asset("fire_res96_f40.vdb"), None, Some(Up::Z), false).unwrap();
    let e = fire.emission.as_ref().expect("the fire emits");
    let Some(Input::Node(t)) = &e.temperature else {
        panic!("temperature from a grid: {e:?}")
    };
    assert!(chose.contains("'temperature'"), "{chose}");
    let scale = match &fire.density.nodes[t] {
        nulltrack::field::spec::NodeSpec::Vdb(v) => (v.grid.clone(), v.value_scale),
        other => panic!("{other:?}"),
    };
    // Mantaflow's heat reads 0..3: kelvin = 1000 x value, Principled Volume's default.
    assert_eq!(scale, ("temperature".to_string(), 1000.0));
    // Blender wrote it: it emits in Blender's look. A pyro file nobody names keeps the
    // default look.
    assert_eq!(e.look, Look::Blender, "{chose}");
    assert!(chose.contains("in Blender's look"), "{chose}");
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("pyro.vdb");
    let mut w = nulltrack::vdb::VdbWriter::default();
    for grid in ["density", "temperature"] {
        w.add_grid(
            grid,
            glam::DMat4::from_scale(glam::DVec3::splat(0.1)),
            Storage::Float,
        )
        .unwrap();
        w.set_block(glam::IVec3::ZERO, glam::IVec3::splat(4), &[2.0; 64])
            .unwrap();
    }
    w.write(&plain).unwrap();
    let (pyro, chose) = scene_for_vdb(&plain, None, None, false).unwrap();
    let e = pyro.emission.expect("a temperature grid emits");
    assert_eq!(e.look, Look::Interpolated, "{chose}");
    let (smoke, chose) = scene_for_vdb(&asset(CLOUD), None, Some(Up::Z), false).unwrap();
    assert!(smoke.emission.is_none(), "{chose}");
    // The fire's scene renders: the emission lights pixels that no light reaches (no sun, no
    // sky), where the smoke alone would be black.
    let mut text = toml::to_string(&fire).unwrap();
    text = text.replace("[sun]", "[unused_sun]");
    let doc: toml::Table = text.parse().unwrap();
    let mut doc = doc;
    doc.remove("unused_sun");
    doc.remove("environment");
    doc.insert(
        "camera".into(),
        toml::Value::Table({
            let mut c = doc["camera"].as_table().unwrap().clone();
            c.insert(
                "resolution".into(),
                toml::Value::try_from([24, 24]).unwrap(),
            );
            c
        }),
    );
    let mut r = Renderer::new(&scene_from(&toml::to_string(&doc).unwrap()))
        .unwrap_or_else(|e| panic!("{e:#}"));
    r.pass(4);
    let lit = r
        .film()
        .pixels
        .iter()
        .filter(|p| p.mean().max_element() > 0.01)
        .count();
    assert!(lit > 10, "{lit} pixels glow");
}

/// The grid (and channel) each albedo channel of a bare VDB's scene reads.
fn albedo_grids(
    file: &nulltrack::scene::SceneFile,
) -> Vec<(String, Option<nulltrack::field::vdb::Channel>)> {
    use nulltrack::medium::emission::Input;
    file.medium
        .albedo
        .iter()
        .map(|a| match a {
            Input::Node(n) => match &file.density.nodes[n] {
                nulltrack::field::spec::NodeSpec::Vdb(v) => (v.grid.clone(), v.component),
                other => panic!("{other:?}"),
            },
            other => panic!("{other:?}"),
        })
        .collect()
}

#[test]
fn a_colour_grid_becomes_the_albedo_of_a_bare_vdb() {
    use nulltrack::scene::{Up, scene_for_vdb};
    let (file, chose) =
        scene_for_vdb(&test_data("coloured_smoke.vdb"), None, Some(Up::Z), false).unwrap();
    assert!(chose.contains("'color' as the albedo"), "{chose}");
    let channels = albedo_grids(&file);
    use nulltrack::field::vdb::Channel;
    let color = |c| ("color".to_string(), Some(c));
    assert_eq!(
        channels,
        [color(Channel::R), color(Channel::G), color(Channel::B)]
    );
    // Under a white sky alone, the warm albedo (0.9, 0.6, 0.2) makes the smoke warm.
    let mut text = toml::to_string(&file).unwrap();
    text = text.replace("[sun]", "[unused]");
    let mut doc: toml::Table = text.parse().unwrap();
    doc.remove("unused");
    doc.insert(
        "environment".into(),
        toml::from_str("radiance = [1.0, 1.0, 1.0]").unwrap(),
    );
    let mut r = Renderer::new(&scene_from(&toml::to_string(&doc).unwrap()))
        .unwrap_or_else(|e| panic!("{e:#}"));
    r.pass(4);
    // The mean of the centre's 32x32 pixels (one pixel's 4 samples may all be absorbed).
    let film = r.film();
    let (w, h) = (film.width as usize, film.height as usize);
    let centre = (h / 2 - 16..h / 2 + 16)
        .flat_map(|y| (w / 2 - 16..w / 2 + 16).map(move |x| y * w + x))
        .map(|i| film.pixels[i].mean())
        .sum::<glam::DVec3>()
        / 1024.0;
    assert!(
        centre.x > 1.2 * centre.y && centre.y > 1.2 * centre.z,
        "{centre}"
    );
}

/// Blender's smoke colour comes as three float grids, `color_r`, `color_g`, `color_b`
/// (tests/data/blender_colour.vdb, make_fixtures.py: red growing with x, blue falling, with the
/// grid metadata of Blender's caches): the one-liner takes them as the albedo and, since
/// Blender wrote the file, z as up, without flags.
#[test]
fn a_blender_cache_renders_with_its_split_colour_grids_and_z_up() {
    use nulltrack::scene::scene_for_vdb;
    let (file, chose) = scene_for_vdb(&test_data("blender_colour.vdb"), None, None, false).unwrap();
    assert!(
        chose.contains("'color_r', 'color_g', 'color_b' as the albedo"),
        "{chose}"
    );
    assert!(chose.contains("z up (Blender wrote it)"), "{chose}");
    assert_eq!(file.camera.up, [0.0, 0.0, 1.0]);
    let grids: Vec<String> = albedo_grids(&file).into_iter().map(|(g, _)| g).collect();
    assert_eq!(grids, ["color_r", "color_g", "color_b"]);
    // A file Blender did not write (no such metadata) keeps y up.
    let (plain, chose) =
        scene_for_vdb(&test_data("coloured_smoke.vdb"), None, None, false).unwrap();
    assert!(chose.contains("y up"), "{chose}");
    assert_eq!(plain.camera.up, [0.0, 1.0, 0.0]);
}

/// A temperature grid whose voxel layers alternate between 1000 K and 3000 K along x, seen
/// along y halfway between two layers through a box of absorbing density: the default look
/// emits the blackbody of the interpolated 2000 K, Blender's the mean of the two layers'
/// blackbodies (each lookup reads one of the two voxels, with weight 1/2), 5x more in red.
#[test]
fn blenders_look_averages_the_voxels_blackbody_where_the_default_interpolates() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("layers.vdb");
    let (n, h) = (32, 0.1);
    let mut values = Vec::new();
    for x in 0..n {
        for _ in 0..n * n {
            values.push(if x % 2 == 0 { 1000.0 } else { 3000.0 });
        }
    }
    let mut w = nulltrack::vdb::VdbWriter::default();
    let to_world = glam::DMat4::from_scale(glam::DVec3::splat(h))
        * glam::DMat4::from_translation(glam::DVec3::splat(-(n / 2) as f64));
    w.add_grid("temperature", to_world, nulltrack::vdb::Storage::Float)
        .unwrap();
    w.set_block(glam::IVec3::ZERO, glam::IVec3::splat(n), &values)
        .unwrap();
    w.write(&path).unwrap();
    // World x = 0.05 is index 16.5: halfway between layer 16 (1000 K) and 17 (3000 K).
    let opacity = 1.0 - (-1.0f32).exp();
    for (look, le) in [
        ("interpolated", blackbody::radiance(2000.0)),
        (
            "blender",
            0.5 * (blackbody::radiance_signed(1000.0) + blackbody::radiance_signed(3000.0)),
        ),
    ] {
        let extra = format!(
            "[emission]\ntemperature = \"kelvin\"\nlook = \"{look}\"\n\
             [density.nodes.kelvin]\nkind = \"vdb\"\nfile = {:?}\ngrid = \"temperature\"",
            path.to_str().unwrap()
        );
        let (got, var) = pixel(&cube_scene(0.5, 0.0, &extra, [0.05, 0.0]), 40_000);
        let z = z_max(got, le * opacity, var);
        assert!(z < 4.0, "{look}: {got} against {} (z = {z})", le * opacity);
    }
}

/// Tests that run a tool beside nulltrack (Blender, a scheduler, pip's packages), which
/// `scripts/setup.sh --tests` installs: the full suite runs them, the quick tier
/// (`scripts/test-quick.sh`) skips every `external::` test.
mod external {
    use super::*;

    /// Blender's Cycles (Debian's blender 3.4; its Principled Volume's blackbody is the same as
    /// 5.3's, scripts/blender/blackbody_slab.py) renders a slab that absorbs (sigma_a = 1, unit
    /// thickness) and emits at a uniform temperature as nulltrack renders the same slab (sigma_a
    /// = 0.5 over 2 units): both see `E (1 - exp(-1))`. Cycles integrates a homogeneous slab in
    /// closed form (its 64 pixels agree to 1e-6), so the tolerance is nulltrack's 4 sigma plus
    /// the difference between Cycles' fit of the blackbody and the CIE table's integral, 1e-3 of
    /// the value (measured: at most 4e-4 from 1500 K up). Cycles emits its fit's negative blue
    /// below about 1900 K, where nulltrack emits none: compared as 0.
    #[test]
    fn cycles_renders_an_emitting_slab_as_nulltrack_does() {
        let dir = tempfile::tempdir().unwrap();
        let kelvins = [1500, 3000, 6000];
        let mut args = vec![dir.path().to_str().unwrap().to_string(), "4".to_string()];
        args.extend(kelvins.map(|k| k.to_string()));
        run_blender("blackbody_slab.py", &args);
        for k in kelvins {
            let img = RgbImage::read_exr(&dir.path().join(format!("K{k}.exr"))).unwrap();
            let cycles =
                (img.rgb.iter().copied().sum::<Vec3>() / img.rgb.len() as f32).max(Vec3::ZERO);
            let text = emitting_cube(0.5, 0.0, &format!("[emission]\ntemperature = {k}.0"));
            let (ours, var) = pixel(&text, 40_000);
            let allowed = 4.0 * var.powf(0.5) + 1e-3 * cycles.abs();
            assert!(
                ((ours - cycles).abs() - allowed).max_element() <= 0.0,
                "{k} K: nulltrack {ours}, Cycles {cycles} (allowed {allowed})"
            );
        }
    }
}
