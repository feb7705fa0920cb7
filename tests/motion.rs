//! Motion blur: a blob moving uniformly renders as the average of its still frames over the
//! shutter, with every majorant; velocity grids (staggered and cell-centred) read back as the
//! linear field they hold; a still render is unchanged by a shutter; the one-liner picks the
//! velocity grid; bad motion keys are clear errors.

mod common;

use common::*;
use glam::{DVec3, Vec3};
use nulltrack::film::{Film, Pixel};
use nulltrack::measure::compare::{Agreement, agreement};
use nulltrack::render::Renderer;
use nulltrack::scene::Scene;

/// A soft ball of radius 0.5 centred at `(cx, 0, 0)`, lit by a sun and a sky, seen along +y;
/// `extra` adds tables, `majorant` is the `[render.majorant]` table's body.
fn blob(cx: f32, extra: &str, majorant: &str, seed: u64) -> String {
    format!(
        r#"
[camera]
eye = [0.0, -4.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
fov = 34.0
resolution = [48, 48]
[sun]
direction = [-0.5, 0.6, -0.6]
irradiance = [3.0, 3.0, 3.0]
[environment]
radiance = [0.2, 0.3, 0.5]
[medium]
density_scale = 6.0
albedo = [0.8, 0.8, 0.8]
[render]
max_depth = 8
seed = {seed}
[render.majorant]
{majorant}
{extra}
[density]
output = "ball"
[density.nodes.ball]
kind = "sphere"
center = [{cx}, 0.0, 0.0]
radius = 0.5
edge = 0.5
"#
    )
}

/// The ball moving along +x at 1 scene unit per frame over a shutter of one frame, centred:
/// from x = -0.5 at open to 0.5 at close.
const MOVING: &str = r#"
[motion]
velocity = [1.0, 0.0, 0.0]
velocity_unit = "frame"
"#;
const SHUTTER: &str = "shutter = [-0.5, 0.5]";
/// The camera moving from x = 0.5 to x = -0.5 over the shutter.
const PANNING: &str = "eye = [0.5, -4.0, 0.0]\ntarget = [0.5, 0.0, 0.0]\n\
    close = { eye = [-0.5, -4.0, 0.0], target = [-0.5, 0.0, 0.0] }";

/// `text` with the camera's shutter set.
fn with_shutter(text: &str) -> String {
    text.replace(
        "resolution = [48, 48]",
        &format!("resolution = [48, 48]\n{SHUTTER}"),
    )
}

/// Renders `spp` samples in passes of 16; the film and the lookups above the majorant.
fn render(text: &str, spp: u32) -> (Film, u64) {
    let mut r = Renderer::new(&scene_from(text)).unwrap_or_else(|e| panic!("{e:#}"));
    let mut above = 0;
    for _ in 0..spp / 16 {
        above += r.pass(16).stats.above;
    }
    (r.film().clone(), above)
}

/// The still ball at the midpoints of `frames` equal parts of the shutter (at x = t), `spp`
/// samples each, averaged: a stratified estimate of the image averaged over the shutter, as
/// a film whose pixels hold that mean and its variance (the sum of the frames' variances of
/// their means over `frames^2`).
fn frames_average(frames: u32, spp: u32, seed: u64) -> Film {
    let k = frames as f64;
    let mut stats = Vec::new();
    for i in 0..frames {
        let t = -0.5 + (i as f32 + 0.5) / frames as f32;
        let (film, _) = render(&blob(t, "", "kind = \"global\"", seed + i as u64), spp);
        stats.resize(film.pixels.len(), (DVec3::ZERO, DVec3::ZERO));
        for (s, p) in stats.iter_mut().zip(&film.pixels) {
            s.0 += p.mean() / k;
            s.1 += p.variance_of_mean() / (k * k);
        }
    }
    // A pixel of n samples whose mean is m and whose mean's variance is v.
    let n = (frames * spp) as f64;
    let pixels = stats
        .into_iter()
        .map(|(m, v)| Pixel {
            sum: m * n,
            sum_sq: (m * m + v * (n - 1.0)) * n,
            count: n as u32,
        })
        .collect();
    let mut film = Film::new(48, 48);
    film.pixels = pixels;
    film
}

/// 4x4-pixel blocks of the 48x48 image: 144 blocks.
const BLOCK: u32 = 4;

/// Asserts that `got` agrees with `reference` as well as two references do (`noise`: see
/// `assert_agrees`).
fn assert_within_noise(got: &Film, reference: &Film, noise: &Agreement, what: &str) {
    assert_agrees(&agreement(got, reference, BLOCK), noise, what);
}

/// Without anything that moves, a shutter changes nothing: the same pixels, bit for bit, as
/// the render without one; and a velocity of zero renders the still image too.
#[test]
fn a_shutter_without_motion_leaves_the_image_as_it_was() {
    let majorant = "kind = \"grid\"\nsource = \"bound\"";
    let (still, _) = render(&blob(0.2, "", majorant, 3), 32);
    let (shutter, _) = render(&with_shutter(&blob(0.2, "", majorant, 3)), 32);
    let zero = MOVING.replace("[1.0, 0.0, 0.0]", "[0.0, 0.0, 0.0]");
    let (resting, _) = render(&with_shutter(&blob(0.2, &zero, majorant, 3)), 32);
    for (name, other) in [("shutter", &shutter), ("zero velocity", &resting)] {
        for (a, b) in still.pixels.iter().zip(other.pixels.iter()) {
            assert_eq!(a.sum, b.sum, "{name}");
        }
    }
}

/// The velocity nodes of `grid` (channels x, y, z) in tests/data/velocity_linear.vdb.
fn velocity_scene(grid: &str) -> String {
    let file = test_data("velocity_linear.vdb");
    let file = file.to_str().unwrap();
    let mut text = format!(
        r#"
[camera]
eye = [0.0, -4.0, 0.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]
resolution = [8, 8]
[medium]
density_scale = 1.0
[motion]
velocity = ["vx", "vy", "vz"]
[density]
output = "block"
[density.nodes.block]
kind = "vdb"
file = "{file}"
grid = "density"
"#
    );
    for c in ["x", "y", "z"] {
        text += &format!(
            "[density.nodes.v{c}]\nkind = \"vdb\"\nfile = \"{file}\"\ngrid = \"{grid}\"\ncomponent = \"{c}\"\n"
        );
    }
    text
}

/// Grids written by pyopenvdb (tests/data/make_fixtures.py) holding `v(p) = A p + b`: the
/// staggered one (each component at its face, as Blender writes `velocity`) and the
/// cell-centred one (Houdini's `vel`) both read back as that field at random points inside
/// (trilinear interpolation is exact on a linear field, so only a misplaced sample can make
/// them differ: reading the staggered grid as cell-centred is off by half a voxel times the
/// gradient, 0.025 to 0.075 here).
#[test]
fn velocity_grids_staggered_and_cell_centred_read_back_as_their_linear_field() {
    let a = [[0.5, -0.25, 0.125], [0.75, 1.5, -0.5], [-0.25, 0.375, -1.0]];
    let b = [0.2, -0.4, 0.3];
    let field = |p: Vec3| {
        Vec3::from_array(std::array::from_fn(|r| {
            a[r][0] * p.x + a[r][1] * p.y + a[r][2] * p.z + b[r]
        }))
    };
    // Voxel centres 0.3 + 0.1 i (i = 0..11) and so on: inside, away from the faces' border.
    let (lo, hi) = (
        Vec3::new(0.3, -0.2, 0.1) + 0.1,
        Vec3::new(0.3, -0.2, 0.1) + 1.0,
    );
    for grid in ["vel_staggered", "vel_centred"] {
        let medium = scene_from(&velocity_scene(grid)).medium().unwrap();
        let motion = medium.motion.as_ref().expect("the scene moves");
        let mut rng = nulltrack::rng::Rng::new(5, 0);
        for _ in 0..500 {
            let p = rng.in_box(lo, hi);
            let got = motion.velocity_at(p);
            let want = field(p);
            assert!(
                (got - want).abs().max_element() < 1e-4,
                "{grid} at {p}: {got}, expected {want}"
            );
        }
    }
}

/// Renders `input` at 2 spp with `flags` into `out` by the command line; what it said, once
/// it succeeded.
fn render_ok(input: &std::path::Path, flags: &[&str], out: &std::path::Path) -> String {
    let mut args = vec!["render", input.to_str().unwrap(), "--spp", "2", "--no-png"];
    args.extend(flags);
    args.extend(["-o", out.to_str().unwrap()]);
    let run = nulltrack(&args);
    let said = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{said}");
    said
}

/// A block moving with the sheared, linear velocity of tests/data/velocity_linear.vdb (its
/// staggered grid, by up to about two voxels each way), its albedo read from the graph at the
/// advected point too: the bound majorant bounds every lookup, and the image is finite.
#[test]
fn the_bound_majorant_bounds_a_block_moving_with_a_velocity_grid() {
    let text = velocity_scene("vel_staggered")
        .replace(
            "resolution = [8, 8]",
            "resolution = [24, 24]\nshutter = [-0.5, 0.5]",
        )
        .replace(
            "density_scale = 1.0",
            "density_scale = 8.0\nalbedo = [\"albedo\", 0.8, 0.8]",
        )
        .replace(
            "velocity = [\"vx\", \"vy\", \"vz\"]",
            "velocity = [\"vx\", \"vy\", \"vz\"]\nvelocity_unit = \"frame\"\nvelocity_scale = 0.2",
        )
        + "[density.nodes.albedo]\nkind = \"affine\"\ninput = \"block\"\nscale = 0.5\nbias = 0.3\n\
           [render.majorant]\nkind = \"grid\"\nsource = \"bound\"\n\
           [environment]\nradiance = [1.0, 1.0, 1.0]\n";
    let scene = scene_from(&text);
    let reach = scene.medium().unwrap().motion.unwrap().reach;
    assert!(reach.max_element() > 0.1, "reach {reach}");
    let (film, above) = render(&text, 64);
    assert_eq!(above, 0, "lookups above the bound majorant");
    assert!(film.mean().iter().all(|p| p.is_finite()));
}

/// `render FILE.vdb --motion-blur` picks the velocity grid of a pyro cache and says what it
/// chose (Blender's: staggered, in voxels per second); a file without one, or a scene file,
/// is a clear error.
#[test]
fn the_one_liner_blurs_with_the_velocity_grid_it_finds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fire.exr");
    let fire = asset("fire_res96_f40.vdb");
    let said = render_ok(&fire, &["--motion-blur", "--res", "24x32"], &out);
    assert!(
        said.contains("'velocity' (staggered) as the velocity")
            && said.contains("voxels per second"),
        "{said}"
    );
    assert!(out.exists());
    let none = nulltrack(&[
        "render",
        test_data("coloured_smoke.vdb").to_str().unwrap(),
        "--motion-blur",
        "--res",
        "8x8",
        "--spp",
        "1",
        "-o",
        dir.path().join("x.exr").to_str().unwrap(),
    ]);
    assert_clean_failure(&none, &["coloured_smoke.vdb", "velocity, vel or v"]);
    let scene_file = nulltrack(&[
        "render",
        scene("plume_vdb.toml").to_str().unwrap(),
        "--motion-blur",
    ]);
    assert_clean_failure(&scene_file, &["--motion-blur", "[motion]"]);
}

/// Bad motion and shutter keys name the key and say what was expected.
#[test]
fn bad_motion_keys_are_clear_errors() {
    let base = with_shutter(&blob(0.0, MOVING, "kind = \"global\"", 1));
    for (from, to, needles) in [
        (
            "velocity = [1.0, 0.0, 0.0]",
            "velocity = [1.0, \"nowhere\", 0.0]",
            vec!["nowhere"],
        ),
        (
            "velocity = [1.0, 0.0, 0.0]",
            "velocity = [1.0, 0.0]",
            vec!["motion.velocity"],
        ),
        (
            "velocity_unit = \"frame\"",
            "velocity_unit = \"hour\"",
            vec!["motion.velocity_unit", "second", "frame"],
        ),
        (
            "velocity_unit = \"frame\"",
            "velocity_unit = \"frame\"\nsteps = 0",
            vec!["motion.steps", "between 1 and 8"],
        ),
        (
            "velocity_unit = \"frame\"",
            "velocity_unit = \"frame\"\nvelocity_scale = nan",
            vec!["motion.velocity_scale", "finite"],
        ),
        (
            "velocity_unit = \"frame\"",
            "velocity_unit = \"frame\"\nvelocity_scale = 1e30",
            vec!["motion", "beyond 1e7", "velocity_scale"],
        ),
        (
            SHUTTER,
            "shutter = [0.5, -0.5]",
            vec!["camera.shutter", "open <= close"],
        ),
        (SHUTTER, "shutter = [0.0, inf]", vec!["camera.shutter"]),
        (
            SHUTTER,
            "shutter = [0.0, 0.5]\nfps = 0.0",
            vec!["camera.fps", "above 0"],
        ),
        (
            SHUTTER,
            "shutter = [0.0, 0.5]\nclose = { eye = [0.0, 0.0, 0.0], target = [0.0, 0.0, 0.0] }",
            vec!["camera.close.target", "different from camera.close.eye"],
        ),
    ] {
        assert!(base.contains(from), "{from}");
        let text = base.replace(from, to);
        let err = Scene::parse(&text, &scene("test.toml"), &[])
            .and_then(|s| Renderer::new(&s).map(|_| ()))
            .expect_err(to);
        let msg = format!("{err:#}");
        for n in needles {
            assert!(msg.contains(n), "{to}: {msg}");
        }
    }
}

/// A sequence blurs each frame with its own velocity: blob_000N.vdb (make_fixtures.py) holds
/// a velocity of (0.1 N, 0, 0) per frame, so over Blender's default shutter (a quarter frame
/// each side) frame N's medium moves by up to 0.025 N along x, and `--frames` renders them.
#[test]
fn each_frame_of_a_sequence_blurs_with_its_own_velocity() {
    let dir = tempfile::tempdir().unwrap();
    let pattern = test_data("blob_####.vdb");
    let pattern = pattern.to_str().unwrap();
    let mut text = std::fs::read_to_string(test_data("blob_sequence.toml"))
        .unwrap()
        .replace("file = \"blob_####.vdb\"", &format!("file = \"{pattern}\""))
        .replace("resolution = [96, 64]", "resolution = [12, 8]");
    text += "[motion]\nvelocity = [\"vx\", \"vy\", \"vz\"]\nvelocity_unit = \"frame\"\n";
    for c in ["x", "y", "z"] {
        text += &format!(
            "[density.nodes.v{c}]\nkind = \"vdb\"\nfile = \"{pattern}\"\ngrid = \"velocity\"\ncomponent = \"{c}\"\n"
        );
    }
    let path = dir.path().join("moving.toml");
    std::fs::write(&path, &text).unwrap();
    let scene = Scene::load(&path).unwrap();
    for frame in 1..=3 {
        let medium = scene.at_frame(frame).unwrap().medium().unwrap();
        let reach = medium.motion.as_ref().unwrap().reach;
        let want = 0.025 * frame as f32;
        assert!(
            (reach.x - want).abs() < 1e-4 * want && reach.y == 0.0 && reach.z == 0.0,
            "frame {frame}: reach {reach}, expected ({want}, 0, 0)"
        );
    }
    let out = dir.path().join("moving.exr");
    let said = render_ok(&path, &["--frames", "1-3"], &out);
    assert_eq!(said.matches("motion blur:").count(), 3, "{said}");
}

/// Tests that take half a minute or more alone on a 2-core machine: the full suite runs them,
/// the quick tier (`scripts/test-quick.sh`) skips every `slow::` test.
mod slow {
    use super::*;

    /// The blurred ball against the average of 16 still renders at the midpoints of 16 equal
    /// parts of the shutter (the ball at x = t), with the bound, bake and progressive majorants,
    /// and the still ball seen by a camera moving the other way; the bound majorant bounds every
    /// lookup (none above it). The sub-frames' spacing is 1/16
    /// of the ball's travel, whose quadrature error (of order 1e-3 relative) lies far below the
    /// renders' noise.
    #[test]
    fn a_blob_moving_uniformly_renders_as_the_average_of_its_frames_over_the_shutter() {
        let reference = frames_average(16, 64, 100);
        let noise = agreement(&frames_average(16, 64, 200), &reference, BLOCK);
        for (name, majorant) in [
            ("bound", "kind = \"grid\"\nsource = \"bound\""),
            ("bake", "kind = \"grid\"\nsource = \"bake\""),
            ("progressive", "kind = \"grid\"\nsource = \"progressive\""),
        ] {
            let text = with_shutter(&blob(0.0, MOVING, majorant, 7));
            let (film, above) = render(&text, 1024);
            assert_within_noise(&film, &reference, &noise, name);
            if name == "bound" {
                assert_eq!(above, 0, "lookups above the bound majorant");
            }
        }
        // The still ball seen by a camera that moves from x = 0.5 to -0.5 over the shutter: the
        // same image (the sun and the sky are the same everywhere).
        let panning = with_shutter(&blob(0.0, "", "kind = \"global\"", 7))
            .replace("eye = [0.0, -4.0, 0.0]\ntarget = [0.0, 0.0, 0.0]", PANNING);
        assert!(panning.contains("close"), "{panning}");
        let (film, _) = render(&panning, 1024);
        assert_within_noise(&film, &reference, &noise, "a moving camera");
        // The still ball is not that image: the test can tell a blur from none.
        let (still, _) = render(&blob(0.0, "", "kind = \"global\"", 7), 1024);
        let a = agreement(&still, &reference, BLOCK);
        assert!(
            a.block_z2 > 10.0 * noise.block_z2,
            "the still ball's block z^2 is only {} (noise {})",
            a.block_z2,
            noise.block_z2
        );
    }
}
