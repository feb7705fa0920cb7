//! The compositor's frame: a transparent film comps over a plate as the opaque render with
//! that plate as its sky; the light layers sum to the beauty and each holds what its light
//! gives; the layers are named as documented, for OpenEXR's own reader and Blender's
//! compositor; a final frame without its partial sums; merges carry the layers.

mod common;

use common::*;
use glam::Vec3;
use nulltrack::render::Renderer;
use nulltrack::scene::Scene;

const PLATE: [f32; 3] = [0.3, 0.5, 0.7];

/// The shipped smoke at 32x36 under a constant sky of the plate's colour, with `sets`.
fn smoke(sets: &[&str]) -> Renderer {
    let mut overrides = vec![
        "camera.resolution=[32, 36]".to_string(),
        format!("environment.radiance={PLATE:?}"),
    ];
    overrides.extend(sets.iter().map(|s| s.to_string()));
    let scene = Scene::load_with(&scene("plume_vdb.toml"), &overrides).unwrap();
    let mut r = Renderer::new(&scene).unwrap_or_else(|e| panic!("{e:#}"));
    for _ in 0..4 {
        r.pass(16);
    }
    r
}

/// A film's layer channel by its full name (`A`, `sun_direct.R`, ...).
fn channel(r: &Renderer, name: &str) -> Vec<f32> {
    r.film()
        .layer_channels()
        .into_iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no channel {name}"))
        .1
}

/// A layer's RGB per pixel.
fn layer(r: &Renderer, name: &str) -> Vec<Vec3> {
    let [x, y, z] = ["R", "G", "B"].map(|c| channel(r, &format!("{name}.{c}")));
    (0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect()
}

/// The transparent render comped over the plate, `RGB + (1 - A) * plate`, is the opaque
/// render with the plate as the sky: per sample the background an opaque render adds is the
/// camera ray's transmittance estimate times the plate, and `A` is 1 minus that estimate, so
/// with the same seed the two agree to float rounding; alpha is 0 where no smoke is and
/// reaches near 1 in the dense core.
#[test]
fn a_transparent_render_comps_over_a_plate_as_the_opaque_render_with_that_sky() {
    let opaque = smoke(&[]);
    let transparent = smoke(&["film.transparent=true"]);
    let alpha = channel(&transparent, "A");
    let plate = Vec3::from(PLATE);
    let (a, b) = (opaque.film().mean(), transparent.film().mean());
    for i in 0..a.len() {
        let comp = b[i] + (1.0 - alpha[i]) * plate;
        assert!(
            (comp - a[i]).abs().max_element() <= 1e-5 * a[i].max_element() + 1e-6,
            "pixel {i}: comp {comp} against opaque {}",
            a[i]
        );
    }
    assert_eq!(alpha, channel(&opaque, "A"), "alpha depends on the film");
    assert!(alpha.contains(&0.0), "no pixel sees the plate alone");
    let densest = alpha.iter().fold(0.0f32, |m, a| m.max(*a));
    assert!(densest > 0.9, "the core's alpha is only {densest}");
    // The transparent film leaves the plate out: its pixels without smoke are black.
    let clear = alpha.iter().position(|a| *a == 0.0).unwrap();
    assert_eq!(b[clear], Vec3::ZERO);
}

/// The fire (sun, sky, emission) split into its seven light layers: they sum to the beauty
/// to float rounding, and each holds its light: the sun's and the sky's direct layers are
/// the larger of their light, no layer is empty, and without a sun its layers are exactly 0;
/// at one scattering event the sun lights nothing indirectly, while emission still arrives
/// after that event. The albedo layer is the medium's albedo times alpha, the depth within
/// the medium's reach from the eye.
#[test]
fn the_light_layers_sum_to_the_beauty_and_hold_their_lights() {
    let fire = |sets: &[&str]| {
        let mut overrides = vec![
            "camera.resolution=[24, 30]".to_string(),
            "film.layers=[\"lights\", \"albedo\", \"depth\"]".to_string(),
        ];
        overrides.extend(sets.iter().map(|s| s.to_string()));
        let scene = Scene::load_with(&scene("fire.toml"), &overrides).unwrap();
        let mut r = Renderer::new(&scene).unwrap_or_else(|e| panic!("{e:#}"));
        r.pass(32);
        r
    };
    let total = |r: &Renderer, name: &str| -> f64 {
        layer(r, name).iter().map(|v| v.element_sum() as f64).sum()
    };
    let r = fire(&[]);
    let beauty = r.film().mean();
    let lights = nulltrack::film::layers::LIGHT_LAYERS.map(|n| layer(&r, n));
    for i in 0..beauty.len() {
        let sum = lights.iter().fold(Vec3::ZERO, |a, l| a + l[i]);
        assert!(
            (sum - beauty[i]).abs().max_element() <= 1e-5 * beauty[i].max_element() + 1e-7,
            "pixel {i}: layers {sum}, beauty {}",
            beauty[i]
        );
    }
    // The sun and the sky light smoke of albedo 0.6 mostly at its first scattering event;
    // the fire lights it from inside (its scattered light outweighs the flame seen directly).
    for (direct, indirect) in [
        ("sun_direct", "sun_indirect"),
        ("environment_direct", "environment_indirect"),
    ] {
        let (d, i) = (total(&r, direct), total(&r, indirect));
        assert!(d > i && i > 0.0, "{direct} {d}, {indirect} {i}");
    }
    assert!(total(&r, "emission_direct") > 0.0 && total(&r, "emission_indirect") > 0.0);
    assert!(total(&r, "background") > 0.0);
    // The albedo where the camera ray scatters is the medium's 0.6 (premultiplied by alpha).
    let (albedo, alpha) = (layer(&r, "albedo"), channel(&r, "A"));
    for (a, o) in albedo.iter().zip(&alpha) {
        assert!((a.x - 0.6 * o).abs() < 1e-4, "albedo {a} at alpha {o}");
    }
    let depth = channel(&r, "depth.Z");
    let eye = Vec3::new(3.9, -5.6, 3.2);
    let near = eye.distance(Vec3::new(1.25, 1.25, 1.75)) - 3.0;
    // A pixel where one of the 32 samples scattered has alpha at least 1/32 (less the escape
    // weights' rounding); one where none did, alpha of that rounding only.
    for (z, o) in depth.iter().zip(&alpha) {
        if *o > 0.02 {
            assert!(*z > near && *z < near + 6.0, "depth {z} at alpha {o}");
        } else {
            assert!(*o < 1e-4, "alpha {o}");
            assert_eq!(*z, nulltrack::film::layers::NO_DEPTH);
        }
    }
    // A sun of no irradiance still draws its samples: every random decision is the same, so
    // every other layer is the same to the bit, and the beauty lost exactly the sun's layers
    // (to rounding): a term the split misplaced, or one the beauty took and no layer did,
    // shows here.
    let no_sun = fire(&["sun.irradiance=[0.0, 0.0, 0.0]"]);
    assert_eq!(
        total(&no_sun, "sun_direct") + total(&no_sun, "sun_indirect"),
        0.0
    );
    for name in nulltrack::film::layers::LIGHT_LAYERS {
        if !name.starts_with("sun") {
            assert_eq!(layer(&no_sun, name), layer(&r, name), "{name}");
        }
    }
    let (sun_d, sun_i) = (layer(&r, "sun_direct"), layer(&r, "sun_indirect"));
    for (i, (a, b)) in beauty.iter().zip(no_sun.film().mean()).enumerate() {
        let lost = *a - b;
        let sun = sun_d[i] + sun_i[i];
        assert!(
            (lost - sun).abs().max_element() <= 1e-5 * a.max_element() + 1e-7,
            "pixel {i}: the beauty lost {lost} without the sun, its layers hold {sun}"
        );
    }
    let single = fire(&["render.max_depth=1"]);
    assert_eq!(total(&single, "sun_indirect"), 0.0);
    assert_eq!(total(&single, "environment_indirect"), 0.0);
    assert!(total(&single, "emission_indirect") > 0.0);
}

/// Tests that run a tool beside nulltrack (Blender, a scheduler, pip's packages), which
/// `scripts/setup.sh --tests` installs: the full suite runs them, the quick tier
/// (`scripts/test-quick.sh`) skips every `external::` test.
mod external {
    use super::*;

    /// A render's EXR lists its layers under the documented names, as OpenEXR's own Python
    /// reader sees them (and no sum: those are in the partial beside it), and Blender's
    /// compositor reads them as passes; `--no-partial` writes no partial, and merge refuses it.
    #[test]
    fn the_layers_are_named_for_openexr_and_blenders_compositor() {
        let dir = tempfile::tempdir().unwrap();
        let exr = dir.path().join("fire.exr");
        let fire = scene("fire.toml");
        let layers = "film.layers=[\"lights\", \"albedo\", \"depth\"]";
        let run = |extra: &[&str]| {
            let mut args = vec![
                "render",
                fire.to_str().unwrap(),
                "--res",
                "16x20",
                "--spp",
                "2",
                "--no-png",
                "--set",
                layers,
                "-o",
                exr.to_str().unwrap(),
            ];
            args.extend(extra);
            let out = nulltrack(&args);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        run(&[]);
        let python = std::env::var("NULLTRACK_PY_VENV").unwrap_or("/tmp/nulltrack-py-venv".into())
            + "/bin/python";
        let list = |path: &std::path::Path| {
            let out = std::process::Command::new(&python)
                .args([
                    "-c",
                    "import OpenEXR, sys\n\
                     f = OpenEXR.File(sys.argv[1], separate_channels=True)\n\
                     for p in f.parts: print(p.name(), ' '.join(sorted(p.channels)))",
                    path.to_str().unwrap(),
                ])
                .output()
                .unwrap_or_else(|e| panic!("{python}: {e} (scripts/setup.sh --tests installs it)"));
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            String::from_utf8(out.stdout).unwrap()
        };
        // The image: one part, every layer and no sum; the partial beside it holds the sums.
        let parts = list(&exr);
        let lines: Vec<&str> = parts.lines().collect();
        assert_eq!(lines.len(), 1, "{parts}");
        let image: Vec<&str> = lines[0].split(' ').collect();
        for c in ["R", "G", "B", "A", "depth.Z", "albedo.R", "variance.G"] {
            assert!(image.contains(&c), "{c}: {parts}");
        }
        for l in nulltrack::film::layers::LIGHT_LAYERS {
            assert!(image.contains(&format!("{l}.R").as_str()), "{l}: {parts}");
        }
        assert!(!lines[0].contains(".hi"), "sums in the image: {parts}");
        let sums = list(&nulltrack::job::partial::beside(&exr));
        assert!(
            sums.contains("sun_direct.sum0.hi") && sums.contains("sum.R.lo"),
            "{sums}"
        );
        // Blender's compositor: an Image node lists the layers as passes.
        let script = dir.path().join("passes.py");
        std::fs::write(
            &script,
            "import bpy, sys\n\
             img = bpy.data.images.load(sys.argv[sys.argv.index('--') + 1])\n\
             bpy.context.scene.use_nodes = True\n\
             node = bpy.context.scene.node_tree.nodes.new('CompositorNodeImage')\n\
             node.image = img\n\
             print('PASSES', ' '.join(o.name for o in node.outputs if o.enabled))\n",
        )
        .unwrap();
        let out = std::process::Command::new("blender")
            .args([
                "-b",
                "--python",
                script.to_str().unwrap(),
                "--",
                exr.to_str().unwrap(),
            ])
            .output()
            .expect("blender (scripts/setup.sh --tests installs it)");
        let said = String::from_utf8_lossy(&out.stdout);
        let passes = said
            .lines()
            .find_map(|l| l.strip_prefix("PASSES "))
            .unwrap_or_else(|| panic!("{said}"));
        for p in [
            "Combined",
            "Alpha",
            "sun_direct",
            "emission_indirect",
            "albedo",
            "depth",
        ] {
            assert!(passes.split(' ').any(|x| x == p), "{p}: {passes}");
        }
        // A merge into a final frame writes no partial.
        let last = dir.path().join("last.exr");
        let out = nulltrack(&[
            "merge",
            exr.to_str().unwrap(),
            "-o",
            last.to_str().unwrap(),
            "--no-partial",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(last.exists() && !nulltrack::job::partial::beside(&last).exists());
        // A final frame: no partial named in it (the earlier one beside it is not its); merge
        // refuses it.
        run(&["--no-partial"]);
        let merged = dir.path().join("m.exr");
        let out = nulltrack(&[
            "merge",
            exr.to_str().unwrap(),
            "-o",
            merged.to_str().unwrap(),
        ]);
        assert_clean_failure(&out, &["not a partial"]);
    }
}
