//! Majorants: DDA traversal, bounding grids, progressive learning, and convergence of the
//! learned render to the render with an exact majorant.

mod common;

use common::*;
use glam::{UVec3, Vec3};
use nulltrack::bbox::Aabb;
use nulltrack::film::Film;
use nulltrack::majorant::grid::CellGrid;
use nulltrack::render::Renderer;
use nulltrack::rng::Rng;
use nulltrack::scene::Scene;

fn load(name: &str, res: [u32; 2], sets: &[&str]) -> Scene {
    let mut o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    o.push(format!("camera.resolution=[{}, {}]", res[0], res[1]));
    Scene::load_with(&scene(name), &o).unwrap_or_else(|e| panic!("{e:#}"))
}

const GRID: &str = "render.majorant.kind=\"grid\"";
/// Learning from a cold start (every cell at `initial`, no pilot), as in the paper.
const COLD: &str = "render.majorant.pilot=0";

/// Brute force: every cell's own ray-box interval, sorted by entry.
fn brute_force(g: &CellGrid, o: Vec3, d: Vec3, t0: f32, t1: f32) -> Vec<(u32, f32, f32)> {
    let mut cells: Vec<(u32, f32, f32)> = (0..g.len() as u32)
        .filter_map(|c| {
            let b = g.cell_box(c);
            let (mut lo, mut hi) = (t0, t1);
            for a in 0..3 {
                if d[a] == 0.0 {
                    // Parallel to this axis: inside the slab, lower face included (a ray on
                    // a cell face belongs to the cell above it, as floor() decides; on the
                    // grid's upper face, to the last cell).
                    if o[a] < b.min[a] || (o[a] >= b.max[a] && b.max[a] < g.bounds.max[a]) {
                        return None;
                    }
                } else {
                    let (ta, tb) = ((b.min[a] - o[a]) / d[a], (b.max[a] - o[a]) / d[a]);
                    lo = lo.max(ta.min(tb));
                    hi = hi.min(ta.max(tb));
                }
            }
            (hi - lo > 1e-4).then_some((c, lo, hi))
        })
        .collect();
    cells.sort_by(|a, b| a.1.total_cmp(&b.1));
    cells
}

#[test]
fn dda_visits_exactly_the_cells_a_brute_force_walk_finds_in_order() {
    let bounds = Aabb::new(Vec3::new(-1.0, 0.0, -0.5), Vec3::new(2.0, 1.0, 0.5));
    let g = CellGrid::constant(bounds, UVec3::new(7, 5, 3), 1.0);
    let mut rng = Rng::new(30, 0);
    let axes = [
        Vec3::X,
        Vec3::Y,
        Vec3::Z,
        Vec3::NEG_X,
        Vec3::NEG_Y,
        Vec3::NEG_Z,
    ];
    for n in 0..3000 {
        let o = match n % 3 {
            0 => rng.in_box(bounds.min, bounds.max), // starts inside
            1 => rng.in_box(bounds.min - 2.0, bounds.max + 2.0), // anywhere
            _ => {
                bounds.min
                    + (bounds.max - bounds.min) / UVec3::new(7, 5, 3).as_vec3()
                        * UVec3::new(rng.next_u32() % 8, rng.next_u32() % 6, rng.next_u32() % 4)
                            .as_vec3()
            } // on a cell corner
        };
        let d = if n % 5 == 0 {
            axes[(rng.next_u32() % 6) as usize]
        } else {
            (rng.in_box(Vec3::splat(-1.0), Vec3::splat(1.0)) + Vec3::splat(1e-3)).normalize()
        };
        let Some((t0, t1)) = bounds.intersect_ray(o, d) else {
            continue;
        };
        let dda: Vec<_> = g
            .walk(o, d, t0, t1)
            .filter(|s| s.t1 - s.t0 > 1e-4)
            .collect();
        let brute = brute_force(&g, o, d, t0, t1);
        let cells: Vec<u32> = dda.iter().map(|s| s.cell).collect();
        let expected: Vec<u32> = brute.iter().map(|c| c.0).collect();
        assert_eq!(cells, expected, "ray {o} + t {d}");
        for (s, b) in dda.iter().zip(&brute) {
            assert!(
                (s.t0 - b.1).abs() < 1e-4 && (s.t1 - b.2).abs() < 1e-4,
                "{s:?} vs {b:?}"
            );
        }
        let all: Vec<_> = g.walk(o, d, t0, t1).collect();
        for w in all.windows(2) {
            assert!((w[0].t1 - w[1].t0).abs() < 1e-5, "segments are contiguous");
        }
        if let (Some(first), Some(last)) = (all.first(), all.last()) {
            assert!(
                (first.t0 - t0).abs() < 1e-5 && (last.t1 - t1).abs() < 1e-4,
                "segments cover the ray {o} + t {d}: {first:?} .. {last:?} vs {t0}..{t1}"
            );
        }
    }
}

#[test]
fn dda_skips_cells_whose_majorant_is_zero() {
    let bounds = Aabb::new(Vec3::ZERO, Vec3::ONE);
    let mut g = CellGrid::constant(bounds, UVec3::new(4, 1, 1), 1.0);
    g.values[1] = 0.0;
    let segs: Vec<_> = g
        .walk(Vec3::new(-1.0, 0.5, 0.5), Vec3::X, 1.0, 2.0)
        .collect();
    assert_eq!(
        segs.iter().map(|s| s.cell).collect::<Vec<_>>(),
        vec![0, 2, 3]
    );
}

/// Checks sigma_t <= majorant at every cell's corners and at random points inside it.
fn assert_bounds(renderer: &Renderer, values: &[f32], what: &str) {
    let grid = &renderer.majorant.grid;
    let mut s = renderer.medium.eval();
    let mut rng = Rng::new(31, 0);
    for c in 0..grid.len() as u32 {
        let b = grid.cell_box(c);
        let corners = (0..8).map(|n| {
            Vec3::new(
                [b.min.x, b.max.x][n & 1],
                [b.min.y, b.max.y][(n >> 1) & 1],
                [b.min.z, b.max.z][n >> 2],
            )
        });
        let inside: Vec<Vec3> = (0..64).map(|_| rng.in_box(b.min, b.max)).collect();
        for p in corners.chain(inside) {
            let sigma = s.sigma_t(p);
            assert!(
                sigma <= values[c as usize] * (1.0 + 1e-5) + 1e-6,
                "{what}: sigma {sigma} above {} in cell {c}",
                values[c as usize]
            );
        }
    }
}

#[test]
fn bound_and_bake_majorants_bound_the_density_in_every_cell() {
    for name in [
        "plume_detail.toml",
        "procedural_cloud.toml",
        "plume_vdb.toml",
    ] {
        let r = Renderer::new(&load(
            name,
            [8, 8],
            &[GRID, "render.majorant.source=\"bound\""],
        ))
        .unwrap();
        assert!(r.majorant.grid.len() > 100);
        assert_bounds(&r, &r.majorant.grid.values, &format!("{name} bound"));
    }
    // A baked majorant is exact for a VDB whose voxels lie on its lattice, and so is the
    // exact reference (the supremum of the trilinear field per cell).
    let r = Renderer::new(&load(
        "plume_vdb.toml",
        [8, 8],
        &[
            GRID,
            "render.majorant.source=\"bake\"",
            "render.majorant.reference=\"lattice\"",
        ],
    ))
    .unwrap();
    assert_bounds(&r, &r.majorant.grid.values, "plume_vdb bake");
    let exact = r.majorant.reference.clone().unwrap();
    assert_bounds(&r, &exact, "plume_vdb exact");
    assert!(
        exact
            .iter()
            .zip(&r.majorant.grid.values)
            .all(|(e, b)| e <= b),
        "the exact majorant is the tightest"
    );
}

/// Renders `passes` more passes of 1 spp, returning the film (all passes so far) and each
/// pass's majorant values.
fn progressive(renderer: &mut Renderer, passes: u32) -> (Film, Vec<Vec<f32>>, Vec<Option<f64>>) {
    let mut history = vec![renderer.majorant.grid.values.clone()];
    let mut bounding = Vec::new();
    for _ in 0..passes {
        bounding.push(renderer.pass(1).update.bounding);
        history.push(renderer.majorant.grid.values.clone());
    }
    (renderer.film().clone(), history, bounding)
}

#[test]
fn the_learned_majorant_never_decreases_and_bounds_a_vdb_within_a_few_passes() {
    let mut r = Renderer::new(&load(
        "plume_vdb.toml",
        [96, 108],
        &[GRID, "render.majorant.source=\"progressive\"", COLD],
    ))
    .unwrap();
    let (_, history, bounding) = progressive(&mut r, 8);
    for w in history.windows(2) {
        assert!(
            w[0].iter().zip(&w[1]).all(|(a, b)| b >= a),
            "a cell decreased"
        );
    }
    assert!(
        history[1]
            .iter()
            .zip(&history[0])
            .filter(|(a, b)| a > b)
            .count()
            > 100,
        "the first pass learned"
    );
    let b: Vec<f64> = bounding
        .iter()
        .map(|b| b.expect("a pure VDB has an exact reference"))
        .collect();
    assert!(
        b[7] >= 0.85,
        "visited cells bounding the tree's maxima per pass: {b:?}"
    );
    assert!(b[0] < b[7], "{b:?}");
}

/// Mean over pixels of z^2 (green channel) between two films, and its tolerance: each z is
/// t-distributed with about spp - 1 degrees of freedom (mean (spp-1)/(spp-3)), and the mean of
/// N of them has a standard deviation below sqrt(2 / N) times that.
fn mean_z2(a: &Film, b: &Film) -> (f64, f64, f64) {
    // Pixels that see only the environment carry no noise (and no information).
    let z2s: Vec<f64> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .filter_map(|(p, q)| {
            let var = p.variance_of_mean().y + q.variance_of_mean().y;
            let d = p.mean().y - q.mean().y;
            (var > 0.0).then(|| d * d / var)
        })
        .collect();
    let n = z2s.len() as f64;
    assert!(n > 100.0, "too few pixels see the medium");
    let z2 = z2s.iter().sum::<f64>() / n;
    let spp = a.samples_per_pixel() as f64;
    let expected = (spp - 1.0) / (spp - 3.0);
    (z2, expected, 4.0 * expected * (2.0 / n).sqrt())
}

fn exact_render(name: &str, res: [u32; 2], spp: u32) -> Film {
    let mut r = Renderer::new(&load(
        name,
        res,
        &[GRID, "render.majorant.source=\"bound\"", "render.seed=99"],
    ))
    .unwrap();
    for _ in 0..spp / 8 {
        r.pass(8);
    }
    r.film().clone()
}

/// How far an image is from the empty medium (the environment alone): transparency bias
/// pulls it closer.
fn distance_from_background(film: &Film, env: Vec3) -> f64 {
    film.pixels
        .iter()
        .map(|p| (p.mean().as_vec3() - env).length_squared() as f64)
        .sum::<f64>()
        / film.pixels.len() as f64
}

#[test]
fn progressive_renders_converge_to_the_exact_majorant_render() {
    let res = [32, 36];
    for (name, initial) in [
        ("plume_detail.toml", "0.01"),
        ("plume_vdb.toml", "0.01"),
        ("plume_vdb.toml", "1e-6"),
    ] {
        let exact = exact_render(name, res, 64);
        let mut r = Renderer::new(&load(
            name,
            res,
            &[
                GRID,
                "render.majorant.source=\"progressive\"",
                COLD,
                &format!("render.majorant.initial={initial}"),
            ],
        ))
        .unwrap();
        let env = r.environment.as_ref().unwrap().radiance;
        r.pass(1);
        let first = r.film().clone();
        let (all, _, _) = progressive(&mut r, 63);
        // Early passes: biased towards transparency (closer to the empty medium).
        let (d_first, d_exact) = (
            distance_from_background(&first, env),
            distance_from_background(&exact, env),
        );
        assert!(
            d_first < 0.5 * d_exact,
            "{name}: first pass {d_first} not more transparent than {d_exact}"
        );
        let (z2, expected, tol) = mean_z2(&all, &exact);
        assert!(
            (z2 - expected).abs() < tol,
            "{name} from {initial}: mean z^2 {z2}, expected {expected} +- {tol}"
        );
    }
}

#[test]
fn an_initial_guess_of_zero_is_refused_and_one_far_above_is_kept() {
    // Refused when the scene is parsed, before anything is loaded.
    let err = match Scene::load_with(
        &scene("plume_vdb.toml"),
        &[
            GRID.to_string(),
            "render.majorant.source=\"progressive\"".into(),
            "render.majorant.initial=0.0".into(),
        ],
    ) {
        Ok(_) => panic!("initial = 0 accepted"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        err.contains("render.majorant.initial") && err.contains("never sampled"),
        "{err}"
    );
    // Far above the maximum, uncapped: it bounds from the start, so nothing is ever raised,
    // no lookup exceeds it, and the render agrees with the exact one, at a higher cost.
    let res = [32, 36];
    let mut r = Renderer::new(&load(
        "plume_vdb.toml",
        res,
        &[
            GRID,
            "render.majorant.source=\"progressive\"",
            "render.majorant.initial=1000.0",
            "render.majorant.cap=false",
            COLD,
        ],
    ))
    .unwrap();
    let mut lookups = 0;
    for _ in 0..8 {
        let report = r.pass(8);
        assert_eq!(report.stats.above, 0);
        assert_eq!(report.update.raised, 0);
        lookups += report.stats.lookups - report.stats.learning;
    }
    let film = r.film().clone();
    // Every cell at its guess, settled (probed enough, never exceeded) or empty.
    let settled = nulltrack::majorant::learn::settled(1000.0);
    assert!(
        r.majorant
            .grid
            .values
            .iter()
            .all(|v| *v == 1000.0 || *v == settled || *v == 0.0)
    );
    let exact_scene = load(
        "plume_vdb.toml",
        res,
        &[GRID, "render.majorant.source=\"bound\"", "render.seed=99"],
    );
    let mut e = Renderer::new(&exact_scene).unwrap();
    let mut exact_lookups = 0;
    for _ in 0..8 {
        exact_lookups += e.pass(8).stats.lookups;
    }
    let exact = e.film().clone();
    let (z2, expected, tol) = mean_z2(&film, &exact);
    assert!(
        (z2 - expected).abs() < tol,
        "mean z^2 {z2}, expected {expected} +- {tol}"
    );
    assert!(
        lookups > 10 * exact_lookups,
        "a loose majorant costs lookups: {lookups} vs {exact_lookups}"
    );
}

#[test]
fn a_learned_grid_saves_and_loads_and_a_mismatched_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("learned.maj");
    let sets = [GRID, "render.majorant.source=\"progressive\"", COLD];
    let mut r = Renderer::new(&load("plume_vdb.toml", [24, 24], &sets)).unwrap();
    let (_, history, _) = progressive(&mut r, 2);
    assert_ne!(history[0], history[2], "learning changed the grid");
    r.majorant.save(&path).unwrap();
    let load_set = format!("render.majorant.load={:?}", path.to_str().unwrap());
    let warm = Renderer::new(&load(
        "plume_vdb.toml",
        [24, 24],
        &[sets[0], sets[1], sets[2], &load_set],
    ))
    .unwrap();
    assert_eq!(warm.majorant.grid.values, r.majorant.grid.values);
    let other = Renderer::new(&load(
        "plume_vdb.toml",
        [24, 24],
        &[
            sets[0],
            sets[1],
            sets[2],
            &load_set,
            "render.majorant.resolution=5",
        ],
    ));
    let err = format!("{:#}", other.err().expect("a mismatched grid is refused"));
    assert!(
        err.contains("learned.maj") && err.contains("does not match"),
        "{err}"
    );
}

/// A scene's `render.majorant.load` names a file relative to the scene file, as every path of
/// a scene does (and as the scene's check of its inputs reads it), not to the working directory.
#[test]
fn a_scene_loads_its_majorant_grid_relative_to_the_scene_file() {
    let dir = tempfile::tempdir().unwrap();
    let sets = [GRID, "render.majorant.source=\"progressive\"", COLD];
    let mut r = Renderer::new(&load("plume_vdb.toml", [24, 24], &sets)).unwrap();
    progressive(&mut r, 2);
    std::fs::create_dir(dir.path().join("grids")).unwrap();
    r.majorant
        .save(&dir.path().join("grids/pilot.maj"))
        .unwrap();
    // The shipped scene, moved into the temporary folder (its asset by its absolute path).
    let asset = scene("assets/smoke_plume_res64_f60_full.vdb");
    let text = std::fs::read_to_string(scene("plume_vdb.toml"))
        .unwrap()
        .replace(
            "\"assets/smoke_plume_res64_f60_full.vdb\"",
            &format!("{asset:?}"),
        );
    let sets: Vec<String> = sets
        .iter()
        .map(|s| s.to_string())
        .chain([
            "camera.resolution=[24, 24]".into(),
            "render.majorant.load=\"grids/pilot.maj\"".into(),
        ])
        .collect();
    let moved = Scene::parse(&text, &dir.path().join("moved.toml"), &sets)
        .unwrap_or_else(|e| panic!("{e:#}"));
    assert!(
        !std::path::Path::new("grids/pilot.maj").exists(),
        "the working directory holds it"
    );
    let warm = Renderer::new(&moved).unwrap_or_else(|e| panic!("{e:#}"));
    assert_eq!(warm.majorant.grid.values, r.majorant.grid.values);
}

/// `bytes` (a VDB file of one grid with a `ScaleTranslateMap`) with the map's x scale negated:
/// the map stores translation, scale, voxel size, inverse scale, inverse scale squared and
/// inverse twice the scale, three doubles each; all but the square change sign.
fn flip_x_scale(bytes: &[u8]) -> Vec<u8> {
    let name = b"ScaleTranslateMap";
    let at = bytes
        .windows(name.len())
        .position(|w| w == name)
        .expect("a ScaleTranslateMap")
        + name.len();
    let mut b = bytes.to_vec();
    for k in [3, 6, 9, 15] {
        let j = at + 8 * k;
        let v = f64::from_le_bytes(b[j..j + 8].try_into().unwrap());
        b[j..j + 8].copy_from_slice(&(-v).to_le_bytes());
    }
    b
}

#[test]
fn the_bake_majorant_bounds_a_vdb_under_any_transform() {
    // Every shipped asset, the smoke moved by each kind of placement, and a file whose own
    // transform is rotated: the bake source bounds every lookup, in dense samples per cell
    // and in a render's tentative collisions.
    let placed = |key: &str, value: &str| vec![format!("density.nodes.density.{key}={value}")];
    // The cloud with a mirrored voxel scale in its own transform (x voxel size -0.02), as a
    // Blender export with a negative object scale writes it.
    let dir = tempfile::tempdir().unwrap();
    let flipped = dir.path().join("flipped_cloud.vdb");
    std::fs::write(
        &flipped,
        flip_x_scale(&std::fs::read(asset(CLOUD)).unwrap()),
    )
    .unwrap();
    let info = nulltrack::vdb::VdbFile::open(&flipped)
        .unwrap()
        .info()
        .unwrap();
    assert!(
        info.grids[0].voxel_size.x < 0.0,
        "the file's x scale is negative"
    );
    let cases: Vec<(std::path::PathBuf, &str, Vec<String>)> = vec![
        (asset(SMOKE), "density", vec![]),
        (asset("smoke_plume_res128_f60.vdb"), "density", vec![]),
        (asset(CLOUD), "density", vec![]),
        (
            asset(SMOKE),
            "density",
            placed("translate", "[0.37, -0.21, 0.13]"),
        ),
        (asset(SMOKE), "density", placed("rotate", "[20, 35, 10]")),
        (asset(SMOKE), "density", placed("scale", "[1.3, 0.7, 1.1]")),
        (asset(SMOKE), "density", placed("scale", "[-1, 1, 1]")),
        (test_data("pyopenvdb_fixtures.vdb"), "linear_half", vec![]),
        (flipped.clone(), "density", vec![]),
    ];
    for (file, grid, mut sets) in cases {
        sets.extend([
            GRID.to_string(),
            "render.majorant.source=\"bake\"".into(),
            "camera.resolution=[32, 32]".into(),
        ]);
        let what = format!("{} {grid} {sets:?}", file.display());
        let (s, _) = Scene::for_vdb(
            &file,
            Some(grid),
            Some(nulltrack::scene::Up::Z),
            false,
            &sets,
        )
        .unwrap();
        let mut r = Renderer::new(&s).unwrap();
        assert_bounds(&r, &r.majorant.grid.values.clone(), &what);
        for _ in 0..2 {
            let stats = r.pass(4).stats;
            assert!(stats.lookups > 1000, "{what}: the camera sees the medium");
            assert_eq!(stats.above, 0, "{what}: lookups above the majorant");
        }
    }
}

#[test]
fn a_pure_vdb_gets_its_exact_reference_only_where_its_majorant_can_fall_short() {
    // The default progressive grid of a pure VDB starts at the tree's range (a bound):
    // every cell bounds by construction, so no reference is spent unless asked for (and then
    // it says so). From a cold start the majorant can fall short, and the statistics say how
    // far.
    let pass = |sets: &[&str]| {
        let mut r = Renderer::new(&load("plume_vdb.toml", [32, 36], sets)).unwrap();
        r.pass(1).update.bounding
    };
    assert_eq!(
        pass(&[GRID, "render.majorant.source=\"progressive\""]),
        None
    );
    assert!(pass(&[GRID, "render.majorant.source=\"progressive\"", COLD]).is_some());
    let exact = "render.majorant.reference=\"lattice\"";
    assert_eq!(
        pass(&[GRID, "render.majorant.source=\"progressive\"", exact]),
        Some(1.0)
    );
}

/// The learner's settling rules, cell by cell: a guess whose probes (in a pass, times the
/// passes so far) reach `SETTLE_PROBES` without exceeding it is raised one float above
/// `initial`, where it is probed no more; one that a probe exceeded is raised by the rule
/// instead; too few probes settle nothing, nor a count too small to tell a rate; a frozen
/// range's counts are per pass of the range; a cell at its cap is never probed.
#[test]
fn probed_guesses_that_find_nothing_settle_and_are_probed_no_more() {
    use nulltrack::majorant::learn::{Learner, Rule, SETTLE_PROBES, settled};
    let initial = 0.01;
    let cap = vec![10.0, 10.0, 10.0, 10.0, 0.005];
    let mut l = Learner::new(Rule::Relative(0.1), 0.25, initial, false, 1.0, cap);
    let mut values = vec![initial, initial, initial, initial, 0.005];
    let probe = |l: &Learner, cell: u32, sigma: f32| {
        assert!(l.is_guess(cell, initial), "cell {cell} is a guess");
        l.probed(cell);
        l.record(cell, sigma);
    };
    for _ in 0..SETTLE_PROBES {
        probe(&l, 0, 0.0);
        probe(&l, 1, 0.001);
    }
    probe(&l, 1, 0.5);
    for _ in 0..SETTLE_PROBES / 4 {
        probe(&l, 2, 0.0);
    }
    assert!(
        !l.is_guess(4, 0.005),
        "a cell at its cap has nothing to learn"
    );
    l.update(&mut values, UVec3::new(5, 1, 1), 1, 1);
    assert_eq!(values[0], settled(initial), "found nothing in 64 probes");
    assert!(settled(initial) > initial && !l.is_guess(0, values[0]));
    assert_eq!(values[1], 0.5 * 1.1, "exceeded: raised by the rule");
    assert_eq!(
        values[2], initial,
        "a quarter of the probes in the first pass"
    );
    assert_eq!(values[3], initial, "never probed");
    // In the fourth pass the same quarter stands for the whole count.
    for _ in 0..SETTLE_PROBES / 4 {
        probe(&l, 2, 0.0);
    }
    l.update(&mut values, UVec3::new(5, 1, 1), 4, 1);
    assert_eq!(values[2], settled(initial));
    assert_eq!(values[3], initial);
    // Late passes: a count times the passes reaches 64, but 3 probes in the pass are too few
    // to tell the rate.
    for _ in 0..3 {
        probe(&l, 3, 0.0);
    }
    l.update(&mut values, UVec3::new(5, 1, 1), 40, 1);
    assert_eq!(values[3], initial);
    // A frozen range's counts stand for its length: 64 probes over 8 passes are 8 a pass.
    for _ in 0..SETTLE_PROBES / 2 {
        probe(&l, 3, 0.0);
    }
    l.update(&mut values, UVec3::new(5, 1, 1), 8, 8);
    assert_eq!(values[3], initial, "4 a pass over the first 8 passes: 32");
    for _ in 0..SETTLE_PROBES {
        probe(&l, 3, 0.0);
    }
    l.update(&mut values, UVec3::new(5, 1, 1), 8, 8);
    assert_eq!(
        values[3],
        settled(initial),
        "8 a pass over the first 8 passes: 64"
    );
}

/// On the procedural fireball, whose box holds space the bound cannot prove empty: guesses
/// settle, the learning lookups fall to a small share of the first pass's, the majorant
/// never decreases, and the render agrees with the render under the exact bound majorant.
#[test]
fn a_fireball_s_guesses_settle_and_its_render_stays_exact() {
    use nulltrack::majorant::learn::settled;
    // Coarse cells, so that a small render probes each guess often enough to settle it.
    let res = [48, 40];
    let sets = ["render.max_depth=4", "render.majorant.resolution=16"];
    let mut r = Renderer::new(&load("procedural_fire.toml", res, &sets)).unwrap();
    let initial = 0.01;
    let mut learning = Vec::new();
    let mut before = r.majorant.grid.values.clone();
    for _ in 0..24 {
        let report = r.pass(4);
        learning.push(report.stats.learning as f64 / report.stats.paths as f64);
        let after = &r.majorant.grid.values;
        assert!(
            before.iter().zip(after).all(|(a, b)| b >= a),
            "a cell decreased"
        );
        before = after.clone();
    }
    let settled_cells = before.iter().filter(|v| **v == settled(initial)).count();
    assert!(settled_cells > 100, "{settled_cells} cells settled");
    let late = learning[16..].iter().sum::<f64>() / 8.0;
    assert!(
        late < 0.25 * learning[0],
        "learning lookups per path: {} in the first pass, {late} in the last eight",
        learning[0]
    );
    let film = r.film().clone();
    let exact = [
        sets[0],
        sets[1],
        "render.majorant.source=\"bound\"",
        "render.seed=99",
    ];
    let mut e = Renderer::new(&load("procedural_fire.toml", res, &exact)).unwrap();
    for _ in 0..12 {
        e.pass(8);
    }
    let (z2, expected, tol) = mean_z2(&film, e.film());
    assert!(
        (z2 - expected).abs() < tol,
        "mean z^2 {z2}, expected {expected} +- {tol}"
    );
}

/// A sequence's next frame starts warm from the previous frame's grid, but not from its
/// settled marks: what one frame found empty may hold the next frame's density, so those
/// cells are guesses again (probed), while the cells the frame learned start high.
#[test]
fn a_warm_start_takes_learned_cells_but_not_settled_ones() {
    use nulltrack::majorant::learn::settled;
    let sets = ["render.max_depth=4", "render.majorant.resolution=16"];
    let mut r = Renderer::new(&load("procedural_fire.toml", [48, 40], &sets)).unwrap();
    for _ in 0..12 {
        r.pass(4);
    }
    let prev = r.majorant.to_bytes();
    let learned = r.majorant.grid.values.clone();
    let mut next = Renderer::new(&load("procedural_fire.toml", [48, 40], &sets)).unwrap();
    let start = next.majorant.grid.values.clone();
    next.majorant
        .warm_start(&prev, "the previous frame")
        .unwrap();
    let warm = &next.majorant.grid.values;
    let initial = 0.01;
    let was_settled = learned.iter().filter(|v| **v == settled(initial)).count();
    assert!(was_settled > 100, "{was_settled} cells settled");
    for ((l, s), w) in learned.iter().zip(&start).zip(warm) {
        if *l == settled(initial) {
            assert_eq!(w, s, "a settled cell keeps its own start");
        } else {
            assert_eq!(*w, s.max(*l), "a learned cell starts at the larger of both");
        }
    }
    assert!(warm.iter().all(|v| *v != settled(initial)));
}

#[test]
fn lookups_read_one_voxel_only_where_the_majorant_bounds_every_voxel() {
    // Stochastic interpolation (the default) applies where the grid is the tree's range of a
    // pure VDB medium from the start: the progressive default, the bound, the bake at the
    // grid's own voxels, the global bound; under motion blur the bound (its range is taken
    // over the blurred box), not the progressive default (its pilot looks instead). Not
    // under a majorant that may fall short (a fixed guess, a pilot of random lookups, a
    // given global value), on a graph, over negative voxels, with the emission as a
    // coefficient, or when trilinear lookups are asked for.
    let bound = "render.majorant={ kind = \"grid\", source = \"bound\" }";
    let fixture = test_data("pyopenvdb_fixtures.vdb").display().to_string();
    let negative = [
        format!("density.nodes.smoke.file={fixture:?}"),
        "density.nodes.smoke.grid=\"bad_values\"".to_string(),
    ];
    let negative: Vec<&str> = negative.iter().map(String::as_str).collect();
    let cases: [(&str, &[&str], bool); 14] = [
        ("cloud_vdb.toml", &[], true),
        ("cloud_vdb.toml", &[bound], true),
        (
            "cloud_vdb.toml",
            &["render.majorant={ kind = \"grid\", source = \"bake\" }"],
            true,
        ),
        (
            "cloud_vdb.toml",
            &["render.majorant={ kind = \"global\" }"],
            true,
        ),
        (
            "cloud_vdb.toml",
            &["render.majorant={ kind = \"global\", value = 50.0 }"],
            false,
        ),
        (
            "cloud_vdb.toml",
            &["render.majorant={ kind = \"grid\", source = \"fixed\", initial = 1.0 }"],
            false,
        ),
        ("cloud_vdb.toml", &["render.majorant.pilot=16"], false),
        (
            "cloud_vdb.toml",
            &["render.interpolation=\"trilinear\""],
            false,
        ),
        // A grid with a voxel of -2 (and a NaN and an inf) in a block of 0.5.
        ("plume_vdb.toml", &negative, false),
        ("plume_detail.toml", &[], false),
        ("fire.toml", &[], true),
        ("fire.toml", &["emission.convention=\"coefficient\""], false),
        ("fire_motion.toml", &[], false),
        ("fire_motion.toml", &[bound], true),
    ];
    for (name, sets, want) in cases {
        let mut overrides = vec!["camera.resolution=[8, 8]".to_string()];
        overrides.extend(sets.iter().map(|s| s.to_string()));
        let s = Scene::load_with(&scene(name), &overrides).unwrap();
        let r = Renderer::new(&s).unwrap();
        assert_eq!(r.one_tap(), want, "{name} {sets:?}: {}", r.majorant.label);
    }
}
