//! The density graph: noise, interval ranges, supports, composite evaluation, baking.

mod common;

use common::*;
use glam::Vec3;
use nulltrack::bbox::Aabb;
use nulltrack::field::noise::{Fractal, FractalNoise};
use nulltrack::field::spec::GraphSpec;
use nulltrack::field::{Field, bake};
use nulltrack::rng::Rng;
use nulltrack::scene::Scene;
use nulltrack::vdb::{Storage, VdbFile};

fn graph(text: &str) -> Field {
    let spec: GraphSpec = toml::from_str(text).unwrap_or_else(|e| panic!("{e}"));
    Field::compile(&spec, &scene("")).unwrap_or_else(|e| panic!("{e:#}"))
}

fn graph_err(text: &str) -> String {
    let spec: GraphSpec = toml::from_str(text).unwrap_or_else(|e| panic!("{e}"));
    match Field::compile(&spec, &scene("")).and_then(|f| f.check_bounded()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => format!("{e:#}"),
    }
}

const KINDS: [Fractal; 3] = [Fractal::Fbm, Fractal::Ridged, Fractal::Turbulence];

#[test]
fn noise_is_deterministic_per_seed_and_differs_between_seeds() {
    let mut rng = Rng::new(10, 0);
    let pts: Vec<Vec3> = (0..1000)
        .map(|_| rng.in_box(Vec3::splat(-50.0), Vec3::splat(50.0)))
        .collect();
    for kind in KINDS {
        let a = FractalNoise::new(kind, 1.3, 5, 2.0, 0.5, 1.0, 0.0, 42);
        let b = FractalNoise::new(kind, 1.3, 5, 2.0, 0.5, 1.0, 0.0, 42);
        let c = FractalNoise::new(kind, 1.3, 5, 2.0, 0.5, 1.0, 0.0, 43);
        let differ = pts.iter().filter(|p| a.eval(**p) != c.eval(**p)).count();
        assert!(pts.iter().all(|p| a.eval(*p) == b.eval(*p)));
        assert!(
            differ > 900,
            "{kind:?}: seeds 42 and 43 agree at {} of 1000 points",
            1000 - differ
        );
    }
}

#[test]
fn the_octave_kernel_equals_the_reference_bit_for_bit() {
    // Every octave count (chunks of 8 lanes, short last chunks, the 1- and 2-octave
    // fallback), every shape, lacunarities that are not powers of two, and points on both
    // sides of the lattice's zero, far from the origin included.
    let mut rng = Rng::new(11, 0);
    let pts: Vec<Vec3> = (0..2000)
        .map(|i| {
            let r = if i % 4 == 0 { 4000.0 } else { 30.0 };
            rng.in_box(Vec3::splat(-r), Vec3::splat(r))
        })
        .collect();
    for octaves in 1..=24 {
        for kind in KINDS {
            let n = FractalNoise::new(kind, 0.37, octaves, 2.13, 0.55, 1.2, 0.1, octaves as u64);
            for p in &pts {
                let (a, b) = (n.eval(*p), n.eval_reference(*p));
                assert!(
                    a.to_bits() == b.to_bits() || a == b,
                    "{kind:?}, {octaves} octaves at {p}: {a} against the reference's {b}"
                );
            }
        }
    }
}

#[test]
fn noise_stays_within_its_bound_and_its_slope_bound() {
    let mut rng = Rng::new(11, 0);
    for kind in KINDS {
        for (freq, octaves, gain, amplitude, offset) in [
            (1.0, 1, 0.5, 1.0, 0.0),
            (3.7, 6, 0.6, 0.8, 0.5),
            (0.4, 3, 1.3, -2.0, 1.0),
        ] {
            let n = FractalNoise::new(kind, freq, octaves, 2.1, gain, amplitude, offset, 9);
            let (bound, slope) = (n.bound(), n.slope());
            let mut seen = bound.hi;
            for _ in 0..20000 {
                let p = rng.in_box(Vec3::splat(-20.0), Vec3::splat(20.0));
                let v = n.eval(p);
                assert!(bound.contains(v), "{kind:?}: {v} outside {bound:?}");
                seen = seen.min(v);
                // Continuity: a step of d along an axis changes the value by at most slope * d.
                let d = 1e-3 * rng.next_f32();
                let axis = [Vec3::X, Vec3::Y, Vec3::Z][(rng.next_u32() % 3) as usize];
                let dv = (n.eval(p + axis * d) - v).abs();
                assert!(
                    dv <= slope * d + 1e-5,
                    "{kind:?}: step {d} changed {dv} > {}",
                    slope * d
                );
            }
            assert!(seen < bound.hi, "{kind:?} is constant");
        }
    }
}

/// Boxes of every size, from a point to larger than the medium, some outside it.
fn random_boxes(rng: &mut Rng, lo: Vec3, hi: Vec3, n: usize) -> Vec<Aabb> {
    (0..n)
        .map(|_| {
            let size = (hi - lo) * rng.next_f32().powi(3);
            let a = rng.in_box(lo - size, hi);
            Aabb::new(a, a + size)
        })
        .collect()
}

const SMOKE_NODE: &str = r#"
[nodes.smoke]
kind = "vdb"
file = "assets/smoke_plume_res64_f60_full.vdb"
"#;

/// One graph per node kind, each bounded so that its range is meaningful.
fn every_kind() -> Vec<(&'static str, String)> {
    let one = |kind: &str, body: &str| {
        format!(
            "output = \"n\"\n{SMOKE_NODE}\n[nodes.fbm]\nkind = \"fbm\"\nfrequency = 3.0\n\n[nodes.n]\nkind = \"{kind}\"\n{body}"
        )
    };
    vec![
        ("vdb", ("output = \"v\"\n[nodes.v]\nkind = \"vdb\"\nfile = \"assets/smoke_plume_res64_f60_full.vdb\"\ntranslate = [0.1, -0.3, 0.2]\nrotate = [20, 0, 45]\nscale = [1.5, 1.0, 0.8]\nvalue_scale = -2.0\nvalue_offset = 0.5\n").to_string()),
        ("vdb (translated cloud)", "output = \"v\"\n[nodes.v]\nkind = \"vdb\"\nfile = \"assets/cloud_geonodes_vox0.02.vdb\"\n".to_string()),
        ("constant", one("constant", "value = 1.5")),
        ("fbm", one("fbm", "frequency = 2.0\noctaves = 6\noffset = 0.3")),
        ("ridged", one("ridged", "frequency = 5.0\noctaves = 4\namplitude = 0.7")),
        ("turbulence", one("turbulence", "frequency = 1.0\ngain = 0.7")),
        ("add", one("add", "inputs = [\"smoke\", \"fbm\", \"smoke\"]")),
        ("sub", one("sub", "inputs = [\"smoke\", \"fbm\"]")),
        ("mul", one("mul", "inputs = [\"smoke\", \"fbm\"]")),
        ("min", one("min", "inputs = [\"smoke\", \"fbm\"]")),
        ("max", one("max", "inputs = [\"smoke\", \"fbm\"]")),
        ("clamp", one("clamp", "input = \"fbm\"\nmin = -0.2\nmax = 0.3")),
        ("affine", one("affine", "input = \"fbm\"\nscale = -3.0\nbias = 1.0")),
        ("remap", one("remap", "input = \"fbm\"\nfrom = [0.5, -0.5]\nto = [2.0, 4.0]")),
        ("smoothstep", one("smoothstep", "input = \"smoke\"\nfrom = [0.1, 0.6]")),
        ("pow", one("pow", "input = \"smoke\"\nexponent = 0.5")),
        ("sphere", one("sphere", "center = [1.2, 1.2, 1.5]\nradius = 0.8\nedge = 0.3")),
        ("box", one("box", "center = [1.2, 1.2, 1.5]\nsize = [1.0, 0.5, 2.0]\nedge = 0.2")),
        ("warp", one("warp", "input = \"smoke\"\namplitude = 0.2\nfrequency = 2.0")),
        ("transform", one("transform", "input = \"smoke\"\ntranslate = [0.3, 0.0, -0.2]\nrotate = [0, 30, 0]\nscale = 1.2")),
    ]
}

#[test]
fn the_range_of_every_kind_bounds_dense_samples_in_random_boxes() {
    let (lo, hi) = (Vec3::new(-1.0, -1.0, -1.0), Vec3::new(3.5, 3.5, 4.5));
    for (name, text) in every_kind() {
        let field = graph(&text);
        let mut eval = field.evaluator();
        let mut rng = Rng::new(12, 0);
        let global = field.range(&Aabb::new(lo, hi)).unwrap();
        let mut informative = 0;
        for b in random_boxes(&mut rng, lo, hi, 1500) {
            let r = field.range(&b).unwrap();
            let slack = 1e-5 * (r.lo.abs().max(r.hi.abs()) + 1.0);
            for _ in 0..64 {
                let v = eval.eval(rng.in_box(b.min, b.max));
                assert!(
                    r.lo - slack <= v && v <= r.hi + slack,
                    "{name}: {v} outside {r:?} over {b:?}"
                );
            }
            informative += (r.hi - r.lo < 0.5 * (global.hi - global.lo)) as usize;
        }
        // The ranges depend on the box: some (5%) are much narrower than the whole region's.
        assert!(
            global.hi == global.lo || informative > 75,
            "{name}: only {informative} of 1500 ranges narrower than {global:?}"
        );
    }
}

#[test]
fn every_kind_is_in_the_test_list() {
    let kinds: std::collections::BTreeSet<&str> = every_kind()
        .iter()
        .map(|(name, _)| name.split(' ').next().unwrap())
        .collect();
    let all = [
        "vdb",
        "constant",
        "fbm",
        "ridged",
        "turbulence",
        "add",
        "sub",
        "mul",
        "min",
        "max",
        "clamp",
        "affine",
        "remap",
        "smoothstep",
        "pow",
        "sphere",
        "box",
        "warp",
        "transform",
    ];
    assert_eq!(kinds, all.into_iter().collect());
    // Each is a kind the scene format accepts.
    for kind in all {
        let text = format!("output = \"n\"\n[nodes.n]\nkind = \"{kind}\"\nnot_a_key = 1\n");
        let err = format!("{:#}", toml::from_str::<GraphSpec>(&text).unwrap_err());
        assert!(err.contains("not_a_key"), "{kind}: {err}");
    }
}

#[test]
fn values_are_zero_outside_the_support() {
    // The kinds whose test graph has a bounded support: the others (noise, a sum with it,
    // a map or a grid offset that does not keep 0 at 0) are unbounded, and say so.
    let bounded = [
        "vdb (translated cloud)",
        "mul",
        "smoothstep",
        "pow",
        "sphere",
        "box",
        "warp",
        "transform",
    ];
    let mut checked = Vec::new();
    for (name, text) in every_kind() {
        let field = graph(&text);
        let s = field.support();
        assert_eq!(
            s.is_finite(),
            bounded.contains(&name),
            "{name}: support {s:?}"
        );
        if !s.is_finite() {
            continue;
        }
        checked.push(name);
        let mut eval = field.evaluator();
        let mut rng = Rng::new(13, 0);
        let pad = (s.max - s.min) * 0.5 + 0.1;
        for _ in 0..20000 {
            let p = rng.in_box(s.min - pad, s.max + pad);
            if !s.contains(p) {
                assert_eq!(eval.eval(p), 0.0, "{name}: nonzero at {p} outside {s:?}");
            }
        }
    }
    assert_eq!(checked, bounded);
}

#[test]
fn the_finest_noise_wavelength_is_found_through_transforms_and_warps() {
    // fbm at frequency 4 with 3 octaves of lacunarity 2: finest wavelength 1/16, seen through
    // a transform that scales it by 3 (x) and 0.5 (y, z): 1/32 in the scene; a warp of 2
    // octaves at frequency 2 adds 1/4; a sphere alone has none.
    let field = |output: &str| {
        graph(&format!(
            r#"output = "{output}"
[nodes.ball]
kind = "sphere"
radius = 1.0
[nodes.detail]
kind = "fbm"
frequency = 4.0
octaves = 3
[nodes.squashed]
kind = "transform"
input = "detail"
scale = [3.0, 0.5, 0.5]
[nodes.masked]
kind = "mul"
inputs = ["ball", "squashed"]
[nodes.warped]
kind = "warp"
input = "ball"
frequency = 2.0
octaves = 2
[nodes.both]
kind = "add"
inputs = ["warped", "masked"]
"#
        ))
    };
    assert_eq!(field("ball").finest_wavelength(), None);
    assert_eq!(field("warped").finest_wavelength(), Some(0.25));
    assert_eq!(field("masked").finest_wavelength(), Some(1.0 / 32.0));
    assert_eq!(field("both").finest_wavelength(), Some(1.0 / 32.0));
}

#[test]
fn a_map_that_skips_the_later_terms_of_a_sum_gives_the_same_values() {
    // A smoothstep over coverage minus erosion skips the erosion wherever the coverage is
    // below its lower edge (the cloudscape's pattern); an identity affine in between turns
    // that off. Both graphs must agree bit for bit, inside the box where the skip applies
    // and outside it.
    let graph_with = |between: &str| {
        graph(&format!(
            r#"output = "cloud"
[nodes.layer]
kind = "box"
size = [4.0, 4.0, 2.0]
edge = 0.5
[nodes.coverage]
kind = "fbm"
frequency = 0.7
octaves = 4
[nodes.shaped]
kind = "add"
inputs = ["coverage", "layer"]
[nodes.erosion]
kind = "turbulence"
frequency = 6.0
octaves = 6
amplitude = 0.3
[nodes.eroded]
kind = "sub"
inputs = ["shaped", "erosion"]
[nodes.identity]
kind = "affine"
input = "eroded"
[nodes.body]
kind = "smoothstep"
input = "{between}"
from = [1.0, 1.2]
[nodes.cloud]
kind = "mul"
inputs = ["layer", "body"]
"#
        ))
    };
    let (skipping, full) = (graph_with("eroded"), graph_with("identity"));
    let (mut a, mut b) = (skipping.evaluator(), full.evaluator());
    let mut rng = Rng::new(12, 0);
    let mut inside = 0;
    for _ in 0..100_000 {
        let p = rng.in_box(Vec3::new(-3.0, -3.0, -1.5), Vec3::new(3.0, 3.0, 1.5));
        let (x, y) = (a.eval(p), b.eval(p));
        assert!(
            x == y,
            "at {p}: {x} skipping against {y} evaluating every term"
        );
        inside += (x > 0.0) as u32;
    }
    assert!(
        inside > 1000,
        "only {inside} points inside the cloud: the test shows nothing"
    );
}

#[test]
fn composite_graphs_evaluate_to_the_hand_computed_result() {
    let field = graph(&format!(
        r#"output = "out"
{SMOKE_NODE}
[nodes.two]
kind = "constant"
value = 2.0
[nodes.ball]
kind = "sphere"
center = [1.0, 0.0, 0.0]
radius = 1.0
edge = 0.5
[nodes.moved]
kind = "transform"
input = "ball"
translate = [0.0, 3.0, 0.0]
[nodes.scaled]
kind = "affine"
input = "smoke"
scale = 4.0
bias = -1.0
[nodes.sq]
kind = "pow"
input = "scaled"
exponent = 2.0
[nodes.ramp]
kind = "remap"
input = "sq"
from = [0.0, 4.0]
to = [1.0, 3.0]
[nodes.sum]
kind = "add"
inputs = ["two", "moved", "ramp"]
[nodes.out]
kind = "mul"
inputs = ["sum", "smoke"]
"#
    ));
    let file = VdbFile::open(&asset(SMOKE)).unwrap();
    let mut smoke = file.scalar_grid("density").unwrap().sampler();
    let mut eval = field.evaluator();
    let mut rng = Rng::new(14, 0);
    for _ in 0..5000 {
        let p = rng.in_box(Vec3::splat(-0.5), Vec3::new(3.0, 4.0, 4.0));
        let s = smoke.sample(p);
        // The ball moved to (1, 3, 0): 1 inside 0.5 of the surface, smooth to 0 at it.
        let d = p.distance(Vec3::new(1.0, 3.0, 0.0)) - 1.0;
        let t = ((d / 0.5) + 1.0).clamp(0.0, 1.0);
        let ball = 1.0 - t * t * (3.0 - 2.0 * t);
        let sq = (4.0 * s - 1.0).max(0.0).powi(2);
        let ramp = 1.0 + (sq / 4.0).clamp(0.0, 1.0) * 2.0;
        let expected = (2.0 + ball + ramp) * s;
        let got = eval.eval(p);
        assert!(
            (got - expected).abs() <= 1e-5 * expected.abs().max(1.0),
            "at {p}: {got} vs {expected}"
        );
    }
}

fn baked_sampler(path: &std::path::Path) -> nulltrack::vdb::Sampler {
    VdbFile::open(path)
        .unwrap()
        .scalar_grid("density")
        .unwrap()
        .sampler()
}

#[test]
fn a_baked_grid_sampled_at_voxel_centres_equals_eval() {
    let scene = Scene::load(&scene("plume_detail.toml")).unwrap();
    let field = scene.field().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let h = 0.05;
    for (storage, tol) in [(Storage::Float, 2e-5), (Storage::Half, 1e-3)] {
        let path = dir.path().join("baked.vdb");
        let report = bake::bake(&field, h, &path, storage).unwrap();
        assert!(report.active_voxels > 10000);
        let mut baked = baked_sampler(&path);
        let mut eval = field.evaluator();
        let s = field.support();
        let (lo, hi) = (
            (s.min / h).floor().as_ivec3(),
            (s.max / h).ceil().as_ivec3(),
        );
        let mut rng = Rng::new(15, 0);
        let mut nonzero = 0;
        for _ in 0..20000 {
            let t = rng.in_box(Vec3::ZERO, Vec3::ONE);
            let i = lo + ((hi - lo).as_vec3() * t).as_ivec3();
            let p = bake::voxel_center(i, h);
            let expected = bake::sanitize(eval.eval(p));
            let got = baked.sample(p);
            assert!(
                (got - expected).abs() <= tol * expected.max(1.0),
                "voxel {i}: {got} vs {expected}"
            );
            nonzero += (expected > 0.0) as usize;
        }
        assert!(nonzero > 1000);
    }
}

#[test]
fn the_bake_error_falls_as_the_voxel_size_shrinks() {
    let scene = Scene::load(&scene("procedural_cloud.toml")).unwrap();
    let field = scene.field().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut errors = Vec::new();
    for h in [0.1, 0.05, 0.025] {
        let path = dir.path().join(format!("cloud_{h}.vdb"));
        bake::bake(&field, h, &path, Storage::Float).unwrap();
        let mut baked = baked_sampler(&path);
        let mut eval = field.evaluator();
        let s = field.support();
        let mut rng = Rng::new(16, 0);
        let sq: f64 = (0..20000)
            .map(|_| {
                let p = rng.in_box(s.min, s.max);
                (baked.sample(p) as f64 - bake::sanitize(eval.eval(p)) as f64).powi(2)
            })
            .sum();
        errors.push((h, (sq / 20000.0).sqrt()));
    }
    for w in errors.windows(2) {
        assert!(
            w[1].1 < 0.8 * w[0].1,
            "RMS bake error did not fall: {errors:?}"
        );
    }
}

#[test]
fn bake_skips_blocks_whose_range_is_zero_and_writes_an_empty_medium() {
    let field = graph("output = \"z\"\n[nodes.z]\nkind = \"constant\"\nvalue = 0.0\n");
    assert!(field.support().is_empty());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.vdb");
    let r = bake::bake(&field, 0.1, &path, Storage::Float).unwrap();
    assert_eq!(r.active_voxels, 0);
    let info = VdbFile::open(&path).unwrap().info().unwrap();
    assert!(info.grids[0].empty);
    let scene = Scene::load(&scene("procedural_cloud.toml")).unwrap();
    let r = bake::bake(&scene.field().unwrap(), 0.05, &path, Storage::Float).unwrap();
    assert!(r.blocks_skipped_by_range > 0 && r.leaves > 0, "{r:?}");
}

#[test]
fn bad_graphs_are_clear_errors_naming_the_node_and_key() {
    let cases: Vec<(String, Vec<&str>)> = vec![
        (format!("output = \"n\"\n{SMOKE_NODE}\n[nodes.n]\nkind = \"fbm\"\noctaves = 0\n"), vec!["'n'", "octaves", "between 1 and 24"]),
        (format!("output = \"n\"\n{SMOKE_NODE}\n[nodes.n]\nkind = \"ridged\"\nfrequency = -1.0\n"), vec!["'n'", "frequency", "positive"]),
        (format!("output = \"n\"\n{SMOKE_NODE}\n[nodes.n]\nkind = \"add\"\ninputs = [\"smoke\", \"smok\"]\n"), vec!["'n'", "input 'smok' is not a node"]),
        (format!("output = \"n\"\n{SMOKE_NODE}\n[nodes.n]\nkind = \"add\"\ninputs = [\"smoke\"]\n"), vec!["'n'", "inputs", "2 to 64"]),
        ("output = \"a\"\n[nodes.a]\nkind = \"affine\"\ninput = \"b\"\n[nodes.b]\nkind = \"clamp\"\ninput = \"a\"\n".into(), vec!["cycle", "a -> b -> a"]),
        ("output = \"a\"\n[nodes.a]\nkind = \"vdb\"\nfile = \"assets/smoke_plume_res64_f60_full.vdb\"\ngrid = \"dens\"\n".into(), vec!["'a'", "grid", "no grid named 'dens'", "density, flame"]),
        ("output = \"a\"\n[nodes.a]\nkind = \"vdb\"\nfile = \"assets/nope.vdb\"\n".into(), vec!["'a'", "file", "nope.vdb", "no such file"]),
        ("output = \"a\"\n[nodes.a]\nkind = \"vdb\"\nfile = \"assets/smoke_plume_res64_f60_full.vdb\"\ngrid = \"velocity\"\n".into(), vec!["'a'", "vec3s"]),
        ("output = \"x\"\n[nodes.a]\nkind = \"constant\"\nvalue = 1.0\n".into(), vec!["density.output", "'x'", "nodes: a"]),
        ("output = \"m\"\n[nodes.n]\nkind = \"fbm\"\n[nodes.m]\nkind = \"affine\"\ninput = \"n\"\n".into(), vec!["nonzero everywhere", "'n'", "shape"]),
        ("output = \"r\"\n[nodes.s]\nkind = \"sphere\"\nradius = 1.0\n[nodes.r]\nkind = \"remap\"\ninput = \"s\"\nfrom = [1.0, 0.0]\n".into(), vec!["'r'", "maps 0 to 1"]),
        ("output = \"s\"\n[nodes.s]\nkind = \"sphere\"\nradius = 0.0\n".into(), vec!["'s'", "radius", "positive"]),
        ("output = \"s\"\n[nodes.s]\nkind = \"pow\"\ninput = \"s2\"\nexponent = -1.0\n[nodes.s2]\nkind = \"box\"\nsize = [1, 1, 1]\n".into(), vec!["'s'", "exponent"]),
    ];
    for (text, needles) in cases {
        let e = graph_err(&text);
        for n in needles {
            assert!(e.contains(n), "error lacks {n:?}: {e}");
        }
    }
}

#[test]
fn bad_scene_files_name_the_node_the_key_and_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[density]\noutput = \"a\"\n[density.nodes.a]\nkind = \"perlin\"\n",
            vec!["density node 'a'", "perlin", "line 4"],
        ),
        (
            "[density]\noutput = \"a\"\n[density.nodes.a]\nkind = \"sphere\"\nradius = 1.0\nraduis = 2.0\n",
            vec!["density node 'a'", "raduis"],
        ),
        (
            "[density]\noutput = \"a\"\n[density.nodes.a]\nkind = \"sphere\"\nradius = \"big\"\n",
            vec!["density node 'a'", "expected f32", "line 3"],
        ),
        ("[density\noutput = \"a\"\n", vec!["line 1"]),
        ("[densty]\noutput = \"a\"\n", vec!["densty"]),
    ];
    for (text, needles) in cases {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = nulltrack(&[
            "bake",
            path.to_str().unwrap(),
            "--voxel-size",
            "0.1",
            "-o",
            dir.path().join("o.vdb").to_str().unwrap(),
        ]);
        let err = assert_clean_failure(&out, &needles);
        assert!(err.contains("bad.toml"), "{err}");
    }
    assert!(
        !dir.path().join("o.vdb").exists(),
        "nothing written on error"
    );
}

/// A fold evaluates every input at every lookup: one of 10,000 inputs (all one node) made a
/// 16x16 render take minutes. Folds take at most 64, and the error names the node.
#[test]
fn folds_of_more_than_64_inputs_are_refused_by_name() {
    let fold = |n: usize| {
        let inputs = vec!["\"s\""; n].join(", ");
        format!(
            "output = \"a\"\n[nodes.s]\nkind = \"sphere\"\nradius = 1.0\n\
             [nodes.a]\nkind = \"add\"\ninputs = [{inputs}]\n"
        )
    };
    graph(&fold(64));
    let e = graph_err(&fold(65));
    assert!(
        e.contains("'a'") && e.contains("inputs") && e.contains("2 to 64"),
        "{e}"
    );
}

/// A lookup of several outputs at one point evaluates what they share once: nodes read by
/// several parents or outputs (a grid among them), and two warps of one displacement noise (other amplitudes,
/// other inputs). One evaluator interleaving the outputs, at repeated and new points, one-tap
/// lookups included, gives the values a fresh evaluator gives each alone, bit for bit; and
/// the graph finds the sharing (a warp of another seed shares nothing).
#[test]
fn outputs_sharing_nodes_evaluate_them_once_with_the_same_values() {
    let spec: GraphSpec = toml::from_str(
        r#"output = "smoke"
[nodes.plume]
kind = "vdb"
file = "assets/smoke_plume_res64_f60_full.vdb"
[nodes.billows]
kind = "fbm"
frequency = 3.0
octaves = 4
offset = 0.5
[nodes.shape]
kind = "warp"
input = "plume"
amplitude = 0.05
frequency = 2.0
seed = 7
[nodes.hot]
kind = "warp"
input = "billows"
amplitude = 0.2
frequency = 2.0
seed = 7
[nodes.other]
kind = "warp"
input = "billows"
amplitude = 0.2
frequency = 2.0
seed = 8
[nodes.smoke]
kind = "mul"
inputs = ["shape", "billows"]
[nodes.heat]
kind = "add"
inputs = ["hot", "billows", "other"]
"#,
    )
    .unwrap();
    let field = Field::compile_with(
        &spec,
        &scene(""),
        &[("temperature", "heat"), ("strength", "plume")],
        nulltrack::vdb::Precision::Full,
        1,
    )
    .unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(
        field.shared(),
        (2, 1),
        "billows and plume shared; shape's and hot's displacement"
    );
    let support = field.support();
    let mut shared = field.evaluator();
    let mut rng = Rng::new(3, 0);
    let mut p = support.center();
    let mut nonzero = 0;
    for i in 0..20_000 {
        if i % 3 != 0 {
            p = rng.in_box(support.min, support.max);
        }
        let k = rng.next_u32() as usize % 3;
        let one_tap = rng.next_f32() < 0.3;
        let alone = |e: &mut nulltrack::field::FieldEval| {
            if one_tap {
                e.one_tap(p, 0, |e| e.output(k, p))
            } else {
                e.output(k, p)
            }
        };
        let (got, expected) = (alone(&mut shared), alone(&mut field.evaluator()));
        assert!(
            got.to_bits() == expected.to_bits(),
            "output {k} at {p} (one tap {one_tap}): {got} sharing, {expected} alone"
        );
        nonzero += (got != 0.0) as u32;
    }
    assert!(
        nonzero > 5000,
        "only {nonzero} non-zero values: the test shows nothing"
    );
}
