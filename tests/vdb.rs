//! The OpenVDB bridge: reading real files, trilinear sampling, bounds over boxes, writing.

mod common;

use common::*;
use glam::{DMat4, DVec3, IVec3, Vec3};
use nulltrack::rng::Rng;
use nulltrack::vdb::{GridInfo, Precision, Reader, ScalarGrid, Storage, VdbFile, VdbWriter};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::process::Command;

fn grid_info(file: &VdbFile, name: &str) -> GridInfo {
    file.info()
        .unwrap()
        .grids
        .into_iter()
        .find(|g| g.name == name)
        .unwrap()
}

/// A rotated, non-uniformly scaled, translated index-to-world map.
fn affine() -> DMat4 {
    DMat4::from_translation(DVec3::new(0.5, -1.25, 2.0))
        * DMat4::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7)
        * DMat4::from_scale(DVec3::new(0.1, 0.15, 0.12))
}

fn linear_field(i: DVec3) -> f64 {
    6.0 + 0.5 * i.x - 0.25 * i.y + 0.125 * i.z
}

/// `linear_field` over an n^3 block of voxels (z fastest), from index 0.
fn linear_block(n: i32) -> Vec<f32> {
    let mut values = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                values.push(linear_field(DVec3::new(i as f64, j as f64, k as f64)) as f32);
            }
        }
    }
    values
}

/// Trilinear lookups at 5000 random points whose whole stencil lies inside a 20^3 block of
/// `linear_field` (of the index relative to `first`, its first voxel) under `index_to_world`
/// reproduce the field to 2e-5.
fn assert_reads_linear_block(
    sampler: &mut nulltrack::vdb::Sampler,
    index_to_world: DMat4,
    first: IVec3,
    rng: &mut Rng,
) {
    let inv = index_to_world.inverse();
    let lo = first.as_vec3();
    for _ in 0..5000 {
        let idx = rng.in_box(lo, lo + Vec3::splat(18.999)).as_dvec3();
        let p = index_to_world.transform_point3(idx).as_vec3();
        let expected = linear_field(inv.transform_point3(p.as_dvec3()) - first.as_dvec3());
        let got = sampler.sample(p) as f64;
        assert!(
            (got - expected).abs() < 2e-5 * expected.abs().max(1.0),
            "block at {first}: {got} vs {expected}"
        );
    }
}

/// Writes a 20^3 block of `linear_field` and reads it back with the given storage.
fn round_trip(storage: Storage) -> (tempfile::TempDir, VdbFile) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("linear.vdb");
    let n = 20;
    let values = linear_block(n);
    let mut w = VdbWriter::default();
    w.add_grid("linear", affine(), storage).unwrap();
    w.set_block(IVec3::splat(-4), IVec3::splat(n), &values)
        .unwrap();
    w.write(&path).unwrap();
    let file = VdbFile::open(&path).unwrap();
    (dir, file)
}

#[test]
fn a_linear_field_is_reproduced_exactly_by_trilinear_lookup_after_a_round_trip() {
    for (storage, type_name) in [(Storage::Float, "float"), (Storage::Double, "double")] {
        let (_dir, file) = round_trip(storage);
        let info = grid_info(&file, "linear");
        assert_eq!(info.value_type, type_name);
        assert_eq!(info.grid_class, "fog volume");
        assert_eq!(info.active_voxels, 8000);
        let m = info.index_to_world();
        assert!(
            m.abs_diff_eq(affine(), 1e-12),
            "transform round trip: {m:?}"
        );
        let mut sampler = file.scalar_grid("linear").unwrap().sampler();
        assert_reads_linear_block(&mut sampler, m, IVec3::splat(-4), &mut Rng::new(1, 0));
    }
}

#[test]
fn a_half_float_grid_with_a_rotated_transform_from_pyopenvdb_reads_as_float() {
    let file = VdbFile::open(&test_data("pyopenvdb_fixtures.vdb")).unwrap();
    let info = grid_info(&file, "linear_half");
    assert!(info.stored_as_half);
    assert_eq!(info.type_label(), "float (half)");
    let m = info.index_to_world();
    let inv = m.inverse();
    let mut sampler = file.scalar_grid("linear_half").unwrap().sampler();
    let mut rng = Rng::new(2, 0);
    for _ in 0..2000 {
        let idx = rng.in_box(Vec3::ZERO, Vec3::splat(10.999)).as_dvec3();
        let p = m.transform_point3(idx).as_vec3();
        let i = inv.transform_point3(p.as_dvec3());
        let expected = 1.0 + 0.25 * i.x + 0.5 * i.y + 0.125 * i.z;
        let got = sampler.sample(p) as f64;
        assert!(
            (got - expected).abs() < 2e-5 * expected,
            "{got} vs {expected}"
        );
    }
}

/// Points along random rays through the grid (coherent) and uniform points (random).
fn test_points(lo: Vec3, hi: Vec3, seed: u64) -> Vec<Vec3> {
    let mut rng = Rng::new(seed, 0);
    let pad = (hi - lo) * 0.1;
    let mut pts: Vec<Vec3> = (0..20000).map(|_| rng.in_box(lo - pad, hi + pad)).collect();
    for _ in 0..50 {
        let (a, b) = (
            rng.in_box(lo - pad, hi + pad),
            rng.in_box(lo - pad, hi + pad),
        );
        pts.extend((0..200).map(|s| a.lerp(b, s as f32 / 199.0)));
    }
    pts
}

/// The flat tree's lookups against OpenVDB's BoxSampler at `pts`; how many read non-zero.
fn assert_flat_matches_openvdb(grid: &ScalarGrid, pts: &[Vec3], what: &str) -> usize {
    let (mut ours, mut theirs) = (grid.sampler(), grid.box_sampler().unwrap());
    let mut nonzero = 0;
    for p in pts {
        let (a, b) = (ours.sample(*p), theirs.sample(*p));
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0) || (a.is_nan() && b.is_nan()),
            "{what} at {p}: {a} vs {b}"
        );
        nonzero += (a != 0.0) as usize;
    }
    nonzero
}

#[test]
fn the_flat_tree_samples_the_assets_as_openvdbs_box_sampler_does() {
    for (asset_name, grid) in [(SMOKE, "density"), (SMOKE, "shadow"), (CLOUD, "density")] {
        let file = VdbFile::open(&asset(asset_name)).unwrap();
        let (lo, hi) = grid_info(&file, grid).world_bounds();
        let pts = test_points(lo, hi, 3);
        let g = file.scalar_grid(grid).unwrap();
        let nonzero = assert_flat_matches_openvdb(&g, &pts, &format!("{asset_name}/{grid}"));
        assert!(
            nonzero > 1000,
            "{asset_name}/{grid}: the points missed the grid"
        );
    }
}

#[test]
fn the_flat_tree_reads_every_kind_of_node_and_a_frustum_as_openvdb_does() {
    // tests/data/tree.vdb (make_fixtures.py): leaves, an 8^3 tile, a 128^3 tile, a root tile,
    // negative coordinates; and a grid under a frustum transform.
    let file = VdbFile::open(&test_data("tree.vdb")).unwrap();
    let tree = file.scalar_grid("tree").unwrap();
    let h = 0.05;
    let mut rng = Rng::new(11, 0);
    // Boxes (index space) around each kind of node and across their borders.
    let boxes = [
        ([-10.0, -10.0, -10.0], [140.0, 140.0, 140.0]),
        ([120.0, -25.0, -10.0], [170.0, 25.0, 35.0]),
        ([-4100.0, -5.0, -5.0], [10.0, 4100.0, 4100.0]),
        ([-20.0, -20.0, -20.0], [5.0, 5.0, 5.0]),
    ];
    let mut pts = Vec::new();
    for (lo, hi) in boxes {
        let (lo, hi) = (Vec3::from(lo) * h, Vec3::from(hi) * h);
        pts.extend((0..20000).map(|_| rng.in_box(lo, hi)));
    }
    let nonzero = assert_flat_matches_openvdb(&tree, &pts, "tree");
    assert!(nonzero > 40000, "the points missed the tiles and leaves");

    let frustum = file.scalar_grid("frustum").unwrap();
    let (lo, hi) = grid_info(&file, "frustum").world_bounds();
    let pts = test_points(lo, hi, 5);
    let nonzero = assert_flat_matches_openvdb(&frustum, &pts, "frustum");
    assert!(nonzero > 1000, "the points missed the frustum grid");
}

#[test]
fn samplers_on_many_threads_read_the_same_values_as_one() {
    let file = VdbFile::open(&asset(SMOKE)).unwrap();
    let grid = file.scalar_grid("density").unwrap();
    let (lo, hi) = grid_info(&file, "density").world_bounds();
    let pts = test_points(lo, hi, 4);
    let mut one = grid.sampler();
    let serial: Vec<f32> = pts.iter().map(|p| one.sample(*p)).collect();
    let parallel: Vec<f32> = pts
        .par_chunks(97)
        .map_init(
            || grid.sampler(),
            |s, chunk| chunk.iter().map(|p| s.sample(*p)).collect::<Vec<_>>(),
        )
        .flatten()
        .collect();
    assert_eq!(serial, parallel);
}

/// Brute force: every voxel a trilinear lookup in the box can read, at its centre.
fn brute_force_range(
    m: DMat4,
    sampler: &mut nulltrack::vdb::Sampler,
    lo: Vec3,
    hi: Vec3,
) -> (f32, f32) {
    let inv = m.inverse();
    let (a, b) = (
        inv.transform_point3(lo.as_dvec3()),
        inv.transform_point3(hi.as_dvec3()),
    );
    let (imin, imax) = (a.min(b).floor().as_ivec3(), a.max(b).floor().as_ivec3() + 1);
    let (mut vmin, mut vmax) = (f32::INFINITY, f32::NEG_INFINITY);
    for i in imin.x..=imax.x {
        for j in imin.y..=imax.y {
            for k in imin.z..=imax.z {
                let p = m
                    .transform_point3(DVec3::new(i as f64, j as f64, k as f64))
                    .as_vec3();
                let v = sampler.sample(p);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
    }
    (vmin, vmax)
}

#[test]
fn the_range_over_a_box_equals_a_brute_force_scan_of_its_voxels() {
    // Power-of-two voxel sizes: voxel centres map to exact index coordinates. At half and
    // fp8 precision the range is of the values as held.
    for precision in [Precision::Full, Precision::Half, Precision::Fp8] {
        let file =
            VdbFile::open_unchecked(&asset(SMOKE), None, Reader::Nulltrack(precision)).unwrap();
        assert_range_is_brute_force(&file, precision);
    }
}

fn assert_range_is_brute_force(file: &VdbFile, precision: Precision) {
    for name in ["density", "shadow", "flame"] {
        let info = grid_info(file, name);
        let m = info.index_to_world();
        let grid = file.scalar_grid(name).unwrap();
        let mut sampler = grid.sampler();
        let (lo, hi) = (Vec3::splat(-0.5), Vec3::new(3.0, 3.0, 4.5));
        let mut rng = Rng::new(5, 0);
        for n in 0..400 {
            let size = (hi - lo) * rng.next_f32().powi(3) * if n % 10 == 0 { 0.0 } else { 1.0 };
            let a = rng.in_box(lo, hi - size);
            let (bmin, bmax) = (a, a + size);
            let ours = grid.range_over_box(bmin, bmax).unwrap();
            let brute = brute_force_range(m, &mut sampler, bmin, bmax);
            assert_eq!(ours, brute, "{name} ({precision:?}) over {bmin}..{bmax}");
        }
    }
}

#[test]
fn the_range_over_a_box_bounds_dense_samples_inside_it() {
    for (asset_name, precision) in [SMOKE, CLOUD]
        .into_iter()
        .flat_map(|a| [Precision::Full, Precision::Half, Precision::Fp8].map(|p| (a, p)))
    {
        let file = VdbFile::open_unchecked(&asset(asset_name), None, Reader::Nulltrack(precision))
            .unwrap();
        let (glo, ghi) = grid_info(&file, "density").world_bounds();
        let grid = file.scalar_grid("density").unwrap();
        let mut sampler = grid.sampler();
        let mut rng = Rng::new(6, 0);
        for _ in 0..300 {
            let size = (ghi - glo) * rng.next_f32().powi(2) * 0.5;
            let a = rng.in_box(glo - size, ghi);
            let (vmin, vmax) = grid.range_over_box(a, a + size).unwrap();
            assert!(vmin <= vmax);
            for _ in 0..200 {
                let v = sampler.sample(rng.in_box(a, a + size));
                assert!(vmin <= v && v <= vmax, "{v} outside [{vmin}, {vmax}]");
            }
        }
    }
}

/// Parses `vdb_print -l`: per grid, (active voxels, index box, min, max) as printed.
fn vdb_print(path: &std::path::Path) -> BTreeMap<String, BTreeMap<String, String>> {
    let out = Command::new("vdb_print")
        .arg("-l")
        .arg(path)
        .output()
        .expect("vdb_print (libopenvdb-tools) is installed by the set-up");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut grids = BTreeMap::new();
    let mut current = None;
    for line in text.lines() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix("Name: ") {
            current = Some(name.to_string());
            grids.insert(name.to_string(), BTreeMap::new());
        } else if let (Some(g), Some((k, v))) = (&current, line.split_once(':')) {
            grids
                .get_mut(g)
                .unwrap()
                .entry(k.to_string())
                .or_insert(v.trim().to_string());
        }
    }
    grids
}

#[test]
fn blender_files_read_as_vdb_print_reports_them() {
    for asset_name in [SMOKE, CLOUD] {
        let path = asset(asset_name);
        let printed = vdb_print(&path);
        let info = VdbFile::open(&path).unwrap().info().unwrap();
        let ours: Vec<&str> = info.grids.iter().map(|g| g.name.as_str()).collect();
        let theirs: Vec<&str> = printed.keys().map(String::as_str).collect();
        let mut sorted = ours.clone();
        sorted.sort();
        assert_eq!(sorted, theirs, "{asset_name}: grid names");
        for g in &info.grids {
            let p = &printed[&g.name];
            let count: u64 = p["Number of active voxels"]
                .replace(',', "")
                .parse()
                .unwrap();
            assert_eq!(g.active_voxels, count, "{}: active voxels", g.name);
            if g.empty {
                continue;
            }
            let bbox = format!(
                "[{}, {}, {}] -> [{}, {}, {}]",
                g.index_min.x,
                g.index_min.y,
                g.index_min.z,
                g.index_max.x,
                g.index_max.y,
                g.index_max.z
            );
            assert_eq!(p["Bounding box of active voxels"], bbox, "{}: bbox", g.name);
            if g.is_scalar() {
                // vdb_print prints 6 significant digits.
                for (key, v) in [("Min value", g.range.min), ("Max value", g.range.max)] {
                    let printed: f64 = p[key].parse().unwrap();
                    assert!(
                        (printed - v).abs() <= 1e-5 * v.abs().max(1e-30),
                        "{}: {key} {printed} vs {v}",
                        g.name
                    );
                }
            }
        }
    }
}

#[test]
fn written_files_are_sparse_blosc_fog_volumes_that_vdb_print_reads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sparse.vdb");
    // A 40^3 block, nonzero only inside a ball: zeros must stay inactive.
    let n = 40;
    let mut values = Vec::new();
    let mut nonzero = 0;
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let r = IVec3::new(i, j, k).as_vec3().distance(Vec3::splat(20.0));
                let v = if r < 10.0 { 1.0 - r / 10.0 } else { 0.0 };
                nonzero += (v != 0.0) as u64;
                values.push(v);
            }
        }
    }
    let mut w = VdbWriter::default();
    w.add_grid(
        "ball",
        DMat4::from_scale(DVec3::splat(0.05)),
        Storage::Float,
    )
    .unwrap();
    w.set_block(IVec3::ZERO, IVec3::splat(n), &values).unwrap();
    w.set_metadata("creator", "nulltrack test");
    w.write(&path).unwrap();
    let printed = vdb_print(&path);
    let p = &printed["ball"];
    assert_eq!(
        p["Number of active voxels"]
            .replace(',', "")
            .parse::<u64>()
            .unwrap(),
        nonzero
    );
    assert_eq!(p["class"], "fog volume");
    assert!(
        p["file_compression"].contains("blosc"),
        "{:?}",
        p["file_compression"]
    );
    let info = VdbFile::open(&path).unwrap().info().unwrap();
    assert!(
        info.metadata
            .iter()
            .any(|m| m.key == "creator" && m.value == "nulltrack test")
    );
    assert!(
        std::fs::read_dir(dir.path()).unwrap().count() == 1,
        "no temporary file left behind"
    );
}

#[test]
fn bad_files_are_clear_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.vdb");
    let not_vdb = dir.path().join("notes.vdb");
    std::fs::write(&not_vdb, "this is not a VDB file\n").unwrap();
    let bytes = std::fs::read(asset(SMOKE)).unwrap();
    let mut cases = vec![
        (missing.clone(), "no such file"),
        (not_vdb.clone(), "not a VDB file"),
    ];
    for cut in [10, 100, 5000, bytes.len() / 2, bytes.len() - 10] {
        let p = dir.path().join(format!("truncated_{cut}.vdb"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        cases.push((p, "ends early"));
    }
    for (path, why) in cases {
        let err = VdbFile::open(&path).err().expect("an error").to_string();
        assert!(
            err.contains(&*path.to_string_lossy()) && err.contains(why),
            "{err}"
        );
        let out = nulltrack(&["info", path.to_str().unwrap()]);
        assert_clean_failure(&out, &[why]);
    }
}

#[test]
fn damaged_names_and_counts_read_as_the_files_fault() {
    // A grid name that is not UTF-8 is shown with U+FFFD (it used to fail the read with the
    // bridge's own words and no file); a grid count of 2^32 - 1 is a corrupt file, not
    // `std::bad_alloc`.
    let bytes = std::fs::read(asset(SMOKE)).unwrap();
    let find = |b: &[u8], pat: &[u8]| b.windows(pat.len()).position(|w| w == pat);
    let dir = tempfile::tempdir().unwrap();
    let renamed = dir.path().join("renamed.vdb");
    let mut b = bytes.clone();
    while let Some(at) = find(&b, b"velocity") {
        b[at + 7] = 0xff;
    }
    std::fs::write(&renamed, &b).unwrap();
    let out = nulltrack(&["info", renamed.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("velocit\u{FFFD}"));
    let counted = dir.path().join("counted.vdb");
    let mut b = bytes.clone();
    let at = find(&b, b"\x08\x00\x00\x00velocity").expect("the first grid's name") - 4;
    b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&counted, &b).unwrap();
    for args in [
        vec!["info", counted.to_str().unwrap()],
        vec![
            "render",
            counted.to_str().unwrap(),
            "--res",
            "8x8",
            "--spp",
            "1",
        ],
    ] {
        let err = assert_clean_failure(&nulltrack(&args), &["counted.vdb", "corrupt VDB file"]);
        assert!(!err.contains("bad_alloc"), "{err}");
    }
}

#[test]
fn grids_that_are_not_densities_are_refused_by_name() {
    let smoke = VdbFile::open(&asset(SMOKE)).unwrap();
    let fixtures = VdbFile::open(&test_data("pyopenvdb_fixtures.vdb")).unwrap();
    let err = |f: &VdbFile, g: &str| f.scalar_grid(g).err().expect("an error").to_string();
    let e = err(&smoke, "densty");
    assert!(
        e.contains("no grid named 'densty'")
            && e.contains("density, flame, shadow, temperature, velocity"),
        "{e}"
    );
    let e = err(&smoke, "velocity");
    assert!(
        e.contains("'velocity'") && e.contains("vec3s") && e.contains("component = \"r\""),
        "{e}"
    );
    let e = err(&fixtures, "mask");
    assert!(e.contains("'mask'") && e.contains("bool"), "{e}");
    let e = err(&fixtures, "sphere_sdf");
    assert!(e.contains("level set") && e.contains("fog volume"), "{e}");
    assert!(smoke.scalar_grid("density").is_ok());
    // Rendered bare, the message names the file the user gave, not a scene made for it.
    let p = test_data("pyopenvdb_fixtures.vdb");
    let out = nulltrack(&["render", p.to_str().unwrap(), "--grid", "sphere_sdf"]);
    let e = assert_clean_failure(&out, &["pyopenvdb_fixtures.vdb", "level set"]);
    assert!(!e.contains(".toml"), "{e}");
}

#[test]
fn info_prints_every_grid_and_json_for_scripts() {
    let path = asset(SMOKE);
    let out = nulltrack(&["info", path.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for g in [
        "density",
        "flame",
        "shadow",
        "temperature",
        "velocity",
        "vec3s",
        "staggered",
        "39255",
    ] {
        assert!(text.contains(g), "table lacks {g}: {text}");
    }
    let out = nulltrack(&["info", "--json", path.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let density = v["grids"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == "density")
        .unwrap();
    assert_eq!(density["active_voxels"], 39255);
    assert_eq!(
        density["index_bbox"],
        serde_json::json!([[1, 1, 1], [38, 38, 54]])
    );
    assert_eq!(density["voxel_size"][0], 0.0625);
}

/// Offsets of the blosc chunks' stored sizes in a VDB file: a little-endian i64 `n` followed
/// by a blosc header (version 2, type size 4 or 2) whose compressed size is `n` again.
fn blosc_chunk_sizes(bytes: &[u8]) -> Vec<usize> {
    let u32_at = |j: usize| u32::from_le_bytes(bytes[j..j + 4].try_into().unwrap());
    (0..bytes.len().saturating_sub(24))
        .filter(|&j| {
            let n = i64::from_le_bytes(bytes[j..j + 8].try_into().unwrap());
            (17..1 << 24).contains(&n)
                && bytes[j + 8] == 2
                && matches!(bytes[j + 11], 2 | 4)
                && u32_at(j + 20) as i64 == n
        })
        .collect()
}

#[test]
fn a_file_whose_chunk_sizes_would_crash_openvdb_is_refused_before_its_values_are_read() {
    // A stored chunk size patched to -1 MiB makes OpenVDB 10 copy a megabyte into a small
    // buffer (glibc aborts or the read segfaults); one patched to 1 GiB makes it allocate a
    // gigabyte and read past the grid. The walk over the leaf records refuses both, naming
    // the file, the grid and the leaf, before any value is read. (The file's last chunks are
    // its last grid's leaves; its first ones can be internal nodes' tiles, which OpenVDB
    // reads with the topology, in the checking child.)
    let bytes = std::fs::read(asset(SMOKE)).unwrap();
    let chunks = blosc_chunk_sizes(&bytes);
    assert!(chunks.len() > 10, "found {} chunks", chunks.len());
    let dir = tempfile::tempdir().unwrap();
    for (k, at) in chunks.iter().rev().take(6).enumerate() {
        let (size, says) = if k % 2 == 0 {
            (-(1i64 << 20), "uncompressed chunk of 1048576 bytes")
        } else {
            (1i64 << 30, "runs past the grid's end")
        };
        let mut b = bytes.clone();
        b[*at..*at + 8].copy_from_slice(&size.to_le_bytes());
        let path = dir.path().join(format!("patched{k}.vdb"));
        std::fs::write(&path, &b).unwrap();
        let p = path.to_str().unwrap();
        for args in [
            vec!["info", p],
            vec!["render", p, "--res", "8x8", "--spp", "1"],
        ] {
            let err = assert_clean_failure(&nulltrack(&args), &[p]);
            for part in ["', leaf at (", says] {
                assert!(err.contains(part), "{args:?}: {err}");
            }
        }
    }
}

#[test]
fn a_file_that_makes_openvdb_abort_is_refused_by_name_and_the_renderer_lives() {
    // Patched in its second chunk (an internal node's tiles, read with the topology), the
    // smoke makes OpenVDB 10 corrupt its heap and glibc abort, in the worker the checker
    // forks (`vdb::guard`): the command fails naming the file and the signal, and is not
    // itself killed.
    let bytes = std::fs::read(asset(SMOKE)).unwrap();
    let at = blosc_chunk_sizes(&bytes)[1];
    let mut b = bytes.clone();
    b[at..at + 8].copy_from_slice(&(-(1i64 << 20)).to_le_bytes());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("aborts.vdb");
    std::fs::write(&path, &b).unwrap();
    let p = path.to_str().unwrap();
    for args in [
        vec!["info", p],
        vec!["render", p, "--res", "8x8", "--spp", "1"],
    ] {
        assert_clean_failure(
            &nulltrack(&args),
            &[p, "reading it made OpenVDB fail with", "separate process"],
        );
    }
}

/// Every value of every float, double, half and vec3 grid of `path` (each voxel of its
/// active box and a voxel beyond, sampled at the voxel centres), bit for bit.
fn all_values(path: &std::path::Path, reader: Reader) -> Vec<(String, u8, Vec<u32>)> {
    let file = VdbFile::open_unchecked(path, None, reader).unwrap();
    let mut out = Vec::new();
    for g in file.info().unwrap().grids {
        let name = g.name.clone();
        let grids: Vec<ScalarGrid> = if g.is_vec3() {
            (0..3)
                .map(|c| file.component_grid(&g.name, c).unwrap())
                .collect()
        } else if g.is_scalar() && g.grid_class != "level set" {
            vec![file.scalar_grid(&g.name).unwrap()]
        } else {
            continue;
        };
        let m = g.index_to_world();
        let (lo, hi) = (g.index_min, g.index_max);
        for (c, grid) in (0u8..).zip(&grids) {
            let mut s = grid.sampler();
            let mut values = Vec::new();
            for i in lo.x - 1..=hi.x + 1 {
                for j in lo.y - 1..=hi.y + 1 {
                    for k in lo.z - 1..=hi.z + 1 {
                        let p = m.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                        values.push(s.sample(p.as_vec3()).to_bits());
                    }
                }
            }
            out.push((name.clone(), c, values));
        }
    }
    out
}

#[test]
fn nulltrack_s_reader_reads_every_value_openvdb_s_reader_does() {
    // Every record layout OpenVDB writes (tests/data/make_layouts.cc: inactive values of
    // every kind, leaves with no active voxel) under blosc, zip and no compression, as float,
    // half, double and vec3; pyopenvdb's half grid under a rotated transform, its NaN and
    // infinite values, its vec3; and the shipped assets.
    let files = [
        test_data("layouts_blosc.vdb"),
        test_data("layouts_zip.vdb"),
        test_data("layouts_none.vdb"),
        test_data("pyopenvdb_fixtures.vdb"),
        asset(SMOKE),
        asset(CLOUD),
    ];
    for path in files {
        let ours = all_values(&path, Reader::Nulltrack(Precision::Full));
        let theirs = all_values(&path, Reader::OpenVdb);
        assert_eq!(ours.len(), theirs.len(), "{}", path.display());
        assert!(!ours.is_empty(), "{}", path.display());
        for ((name, c, a), (_, _, b)) in ours.iter().zip(&theirs) {
            let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
            assert_eq!(
                differ,
                0,
                "{}, {name}.{c}: {differ} values differ",
                path.display()
            );
        }
        // Not all background: a reader that read nothing would fail.
        assert!(
            ours.iter().any(|(_, _, v)| v.iter().any(|x| *x != v[0])),
            "{}",
            path.display()
        );
    }
}

#[test]
fn half_to_f32_widens_every_half_exactly() {
    for bits in 0..=u16::MAX {
        let (sign, exponent, mantissa) = (bits >> 15, (bits >> 10) & 31, bits & 1023);
        let magnitude = match exponent {
            0 => mantissa as f64 * 2f64.powi(-24),
            31 if mantissa == 0 => f64::INFINITY,
            31 => f64::NAN,
            e => 2f64.powi(e as i32 - 15) * (1.0 + mantissa as f64 / 1024.0),
        };
        let expected = if sign == 1 { -magnitude } else { magnitude } as f32;
        let got = nulltrack::vdb::half_to_f32(bits);
        if expected.is_nan() {
            assert!(got.is_nan(), "{bits:#06x}: {got}");
        } else {
            assert_eq!(
                got.to_bits(),
                expected.to_bits(),
                "{bits:#06x}: {got} against {expected}"
            );
        }
    }
}

#[test]
fn a_float_grid_held_at_half_reads_each_value_rounded_to_the_nearest_half() {
    // Every record layout, pyopenvdb's half grid (exact at half) with its NaN and infinite
    // values, and the shipped assets: each value within half's rounding (2^-11 of it, or
    // 2^-25 below its normals; 2^-22 more for the lookup's own float arithmetic), NaN where
    // the value is NaN. Double and vec3 grids are held at full precision.
    for path in [
        test_data("layouts_blosc.vdb"),
        test_data("pyopenvdb_fixtures.vdb"),
        asset(SMOKE),
        asset(CLOUD),
    ] {
        let full = all_values(&path, Reader::Nulltrack(Precision::Full));
        let half = all_values(&path, Reader::Nulltrack(Precision::Half));
        assert_eq!(full.len(), half.len());
        let mut rounded = 0;
        for ((name, c, f), (_, _, h)) in full.iter().zip(&half) {
            for (f, h) in f
                .iter()
                .zip(h)
                .map(|(f, h)| (f32::from_bits(*f), f32::from_bits(*h)))
            {
                let ok = if f.is_nan() || f.is_infinite() {
                    h.to_bits() == f.to_bits() || (f.is_nan() && h.is_nan())
                } else {
                    (h - f).abs() <= f.abs() * (2f32.powi(-11) + 2f32.powi(-22)) + 2f32.powi(-25)
                };
                assert!(ok, "{} grid {name}[{c}]: {h} held for {f}", path.display());
                rounded += usize::from(h != f);
            }
        }
        let file =
            VdbFile::open_unchecked(&path, None, Reader::Nulltrack(Precision::Half)).unwrap();
        let floats: Vec<String> = (file.info().unwrap().grids.into_iter())
            .filter(|g| g.value_type == "float" && g.grid_class != "level set")
            .map(|g| g.name)
            .collect();
        assert!(!floats.is_empty(), "{}", path.display());
        for name in &floats {
            assert!(
                file.scalar_grid(name).unwrap().precision() == Precision::Half,
                "{name} of {}",
                path.display()
            );
        }
        if path.ends_with(SMOKE) {
            assert!(
                rounded > 1000,
                "{}: only {rounded} values rounded",
                path.display()
            );
        }
    }
}

#[test]
fn a_float_grid_held_at_fp8_reads_each_value_within_a_510th_of_its_leaf_s_range() {
    // Every record layout and the shipped assets: each value of a float grid within half a
    // step of its leaf's 255 (bounded here by the grid's whole range over 510, and 2^-20 of
    // it for the float arithmetic), other grids' exact; a grid with NaN or infinite values
    // is refused by name.
    for path in [test_data("layouts_blosc.vdb"), asset(SMOKE), asset(CLOUD)] {
        let full = all_values(&path, Reader::Nulltrack(Precision::Full));
        let fp8 = all_values(&path, Reader::Nulltrack(Precision::Fp8));
        let file = VdbFile::open_unchecked(&path, None, Reader::Nulltrack(Precision::Fp8)).unwrap();
        let mut rounded = 0;
        for ((name, c, f), (_, _, q)) in full.iter().zip(&fp8) {
            let f: Vec<f32> = f.iter().map(|b| f32::from_bits(*b)).collect();
            let q: Vec<f32> = q.iter().map(|b| f32::from_bits(*b)).collect();
            let float = (file.info().unwrap().grids.iter())
                .any(|g| g.name == *name && g.value_type == "float");
            // Every value of the grid, inactive ones and tiles too, at full precision.
            let (lo, hi) = if float {
                let whole =
                    VdbFile::open_unchecked(&path, None, Reader::Nulltrack(Precision::Full))
                        .unwrap()
                        .scalar_grid(name)
                        .unwrap()
                        .range_over_box(Vec3::splat(-1e6), Vec3::splat(1e6))
                        .unwrap();
                assert_eq!(file.scalar_grid(name).unwrap().precision(), Precision::Fp8);
                whole
            } else {
                (0.0, 0.0)
            };
            let tol = (hi - lo) * (1.0 / 510.0 + 2f32.powi(-20));
            for (f, q) in f.iter().zip(&q) {
                assert!(
                    (q - f).abs() <= tol,
                    "{} grid {name}[{c}]: {q} held for {f}",
                    path.display()
                );
                rounded += usize::from(q != f);
            }
        }
        assert!(rounded > 0, "{}: no value rounded", path.display());
    }
    let path = test_data("pyopenvdb_fixtures.vdb");
    let err = VdbFile::open_grids(&path, &["bad_values".into()], Precision::Fp8).err();
    let err = format!("{:#}", err.expect("NaN values refused at fp8"));
    for part in [
        path.to_str().unwrap(),
        "'bad_values'",
        "NaN or infinite",
        "render.precision",
    ] {
        assert!(err.contains(part), "{err}");
    }
}

/// A file of one float grid holding `value` in a 4x4x4 block.
fn file_of_value(dir: &std::path::Path, value: f32) -> std::path::PathBuf {
    let path = dir.join(format!("value_{value}.vdb"));
    let mut w = VdbWriter::default();
    w.add_grid("density", DMat4::IDENTITY, Storage::Float)
        .unwrap();
    w.set_block(IVec3::ZERO, IVec3::splat(4), &[value; 64])
        .unwrap();
    w.write(&path).unwrap();
    path
}

#[test]
fn auto_holds_each_grid_at_the_smallest_precision_that_holds_it_and_half_refuses_the_others() {
    let dir = tempfile::tempdir().unwrap();
    for (value, fits_half) in [(0.5, true), (60000.0, true), (1e5, false), (1e-5, false)] {
        let path = file_of_value(dir.path(), value);
        let open = |p| VdbFile::open_grids(&path, &["density".into()], p);
        let held = |p| open(p).unwrap().scalar_grid("density").unwrap().precision();
        // Finite values: fp8; at most half, half where the values fit it.
        assert_eq!(held(Precision::Auto), Precision::Fp8, "auto for {value}");
        let half = if fits_half {
            Precision::Half
        } else {
            Precision::Full
        };
        assert_eq!(
            held(Precision::AutoHalf),
            half,
            "auto (half or full) for {value}"
        );
        assert_eq!(held(Precision::Full), Precision::Full);
        match open(Precision::Half) {
            Ok(f) => {
                assert!(value < 65504.0, "{value} held at half");
                let grid = f.scalar_grid("density").unwrap();
                assert_eq!(grid.precision(), Precision::Half);
            }
            Err(e) => {
                let e = format!("{e:#}");
                assert!(value > 65504.0, "{value}: {e}");
                for part in [path.to_str().unwrap(), "'density'", "render.precision"] {
                    assert!(e.contains(part), "{e}");
                }
            }
        }
    }
    // NaN and infinite values: not fp8, half (they hold NaN and infinity).
    let path = test_data("pyopenvdb_fixtures.vdb");
    let auto = VdbFile::open_grids(&path, &["bad_values".into()], Precision::Auto).unwrap();
    let grid = auto.scalar_grid("bad_values").unwrap();
    assert_eq!(grid.precision(), Precision::Half);
    // In a render: fp8 only for grids that feed the density alone and up to the samples
    // its rounding would show at, half up to half's, then full.
    use Precision::*;
    let fp8 = Precision::AUTO_FP8_SPP;
    assert_eq!(Auto.resolve(fp8, true), Auto);
    assert_eq!(Auto.resolve(fp8 + 1, true), AutoHalf);
    assert_eq!(Auto.resolve(1, false), AutoHalf);
    assert_eq!(Auto.resolve(Precision::AUTO_HALF_SPP, false), AutoHalf);
    assert_eq!(Auto.resolve(Precision::AUTO_HALF_SPP + 1, true), Full);
    for p in [Full, Half, Fp8] {
        assert_eq!(p.resolve(u32::MAX, false), p);
    }
    // The shipped fire: its density at fp8, its temperature (read into blackbody emission)
    // at half; past fp8's samples both at half.
    let fire = nulltrack::scene::Scene::load(&scene("fire.toml")).unwrap();
    let held = fire.field().unwrap().precisions();
    assert_eq!(held, "grids at half precision (1), fp8 (1)");
    let sets = [format!("render.spp={}", fp8 + 1)];
    let many = nulltrack::scene::Scene::load_with(&scene("fire.toml"), &sets).unwrap();
    assert_eq!(
        many.field().unwrap().precisions(),
        "grids at half precision"
    );
}

#[test]
fn the_check_reads_no_values_and_accepts_what_opens() {
    // Checking walks the records without decoding: every fixture passes it, and a file whose
    // values cannot be decoded (a blosc chunk's payload zeroed, its sizes intact) passes the
    // check yet fails to open, as an error naming the file.
    for path in [
        test_data("layouts_blosc.vdb"),
        test_data("layouts_zip.vdb"),
        test_data("layouts_none.vdb"),
        test_data("pyopenvdb_fixtures.vdb"),
        asset(SMOKE),
    ] {
        VdbFile::check(&path, None).unwrap();
    }
    let bytes = std::fs::read(asset(SMOKE)).unwrap();
    let at = blosc_chunk_sizes(&bytes)[3];
    let mut b = bytes.clone();
    // The blosc header's first 16 bytes stay; the payload after them is zeroed.
    let n = i64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    b[at + 8 + 16..at + 8 + n].fill(0);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("zeroed.vdb");
    std::fs::write(&path, &b).unwrap();
    VdbFile::check(&path, None).unwrap();
    let p = path.to_str().unwrap();
    assert_clean_failure(&nulltrack(&["info", p]), &[p]);
}

#[test]
fn a_file_opened_for_some_grids_reads_only_those_and_the_same_values() {
    // The 128-cube plume holds velocity (three floats a voxel), density, shadow, temperature
    // and flame.
    let path = asset("smoke_plume_res128_f60.vdb");
    let all = VdbFile::open(&path).unwrap();
    let names = ["velocity", "density", "shadow", "temperature", "flame"];
    assert_eq!(all.resident_grids(), names);
    let one = VdbFile::open_grids(&path, &["density".into()], Precision::Full).unwrap();
    assert_eq!(one.resident_grids(), ["density"]);
    let two = VdbFile::open_grids(
        &path,
        &["temperature".into(), "density".into()],
        Precision::Full,
    )
    .unwrap();
    assert_eq!(two.resident_grids(), ["density", "temperature"]);

    let (lo, hi) = grid_info(&all, "density").world_bounds();
    let pts = test_points(lo, hi, 9);
    let (mut a, mut b) = (
        all.scalar_grid("density").unwrap().sampler(),
        one.scalar_grid("density").unwrap().sampler(),
    );
    assert!(pts.iter().all(|p| a.sample(*p) == b.sample(*p)));
    // A name that is not there lists the file's grids.
    let none = VdbFile::open_grids(&path, &["heat".into()], Precision::Full).unwrap();
    assert!(none.resident_grids().is_empty());
    let err = format!("{:#}", none.scalar_grid("heat").err().unwrap());
    for n in names {
        assert!(err.contains(n), "{err}");
    }
}

#[test]
fn damage_after_the_grids_a_scene_names_does_not_stop_it() {
    // The 64-cube plume cut inside its later grids: reading every grid fails, a scene that
    // names only the density (its second grid) renders; one that names the cut grid fails.
    let dir = tempfile::tempdir().unwrap();
    let whole = std::fs::read(asset("smoke_plume_res64_f60_full.vdb")).unwrap();
    let cut = dir.path().join("cut.vdb");
    std::fs::write(&cut, &whole[..whole.len() * 8 / 10]).unwrap();
    let err = format!("{:#}", VdbFile::open(&cut).err().unwrap());
    assert!(err.contains("file ends early"), "{err}");
    let scene = |grid: &str| {
        let path = dir.path().join(format!("{grid}.toml"));
        std::fs::write(
            &path,
            format!(
                "[camera]\neye = [1.2, -4.0, 1.6]\ntarget = [1.2, 1.2, 1.6]\nup = [0, 0, 1]\n\
                 resolution = [16, 16]\n\
                 [environment]\nradiance = [1, 1, 1]\n[medium]\ndensity_scale = 10\n\
                 [render]\nspp = 1\n[density]\noutput = \"d\"\n\
                 [density.nodes.d]\nkind = \"vdb\"\nfile = \"cut.vdb\"\ngrid = \"{grid}\"\n"
            ),
        )
        .unwrap();
        let out = dir.path().join(format!("{grid}.exr"));
        nulltrack(&[
            "render",
            path.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--no-png",
        ])
    };
    let ok = scene("density");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_clean_failure(&scene("temperature"), &["cut.vdb", "file ends early"]);
}

#[test]
fn a_channel_of_a_vec3_grid_reads_as_a_float_grid() {
    // The fixture's `vel` is (1, 0, 0) over the index block 0..7, voxel size 1.
    let fixtures = VdbFile::open(&test_data("pyopenvdb_fixtures.vdb")).unwrap();
    let mut x = fixtures.component_grid("vel", 0).unwrap().sampler();
    let mut y = fixtures.component_grid("vel", 1).unwrap().sampler();
    for p in [
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(3.5, 3.5, 3.5),
        Vec3::new(6.9, 0.2, 5.0),
    ] {
        assert_eq!((x.sample(p), y.sample(p)), (1.0, 0.0), "at {p}");
    }
    assert_eq!(x.sample(Vec3::splat(20.0)), 0.0, "the background's x");
    let e = fixtures
        .component_grid("linear_half", 0)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("'linear_half'") && e.contains("vec3 grid"),
        "{e}"
    );
    let e = fixtures.component_grid("vel", 3).err().unwrap().to_string();
    assert!(e.contains("channels 0, 1 and 2"), "{e}");
}

/// OpenVDB's logger wrote its warning about a newer file version to stdout, so `info --json`
/// printed something that is not JSON: warnings go to stderr.
#[test]
fn openvdb_warnings_never_reach_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(asset(SMOKE)).unwrap();
    bytes[8] ^= 1; // the file format version: 224 becomes 225
    let path = dir.path().join("newer.vdb");
    std::fs::write(&path, bytes).unwrap();
    let out = nulltrack(&["info", path.to_str().unwrap(), "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        serde_json::from_str::<serde_json::Value>(&stdout).is_ok(),
        "not JSON: {stdout}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("version"));
}

#[test]
fn a_one_tap_lookup_reads_one_of_its_eight_voxels_with_its_trilinear_weight() {
    // Each one-tap value is one of the 8 voxels the trilinear lookup at the point weighs
    // (read at their centres: power-of-two voxel sizes map them to exact index coordinates),
    // and its mean over 4096 uniform picks is the trilinear value within 4.5 standard errors
    // (the picks' own spread), at full precision and as Fp8 holds the values.
    for precision in [Precision::Full, Precision::Fp8] {
        let file =
            VdbFile::open_unchecked(&asset(SMOKE), None, Reader::Nulltrack(precision)).unwrap();
        let info = grid_info(&file, "density");
        let (m, (lo, hi)) = (info.index_to_world(), info.world_bounds());
        let inv = m.inverse();
        let grid = file.scalar_grid("density").unwrap();
        let (mut tap, mut trilinear) = (grid.sampler(), grid.sampler());
        let mut rng = Rng::new(3, 0);
        let mut spread = 0;
        for _ in 0..300 {
            let p = rng.in_box(lo, hi);
            let want = trilinear.sample(p) as f64;
            let cell = inv.transform_point3(p.as_dvec3()).floor().as_ivec3();
            let voxels: Vec<f32> = (0..8)
                .map(|n| {
                    let c = cell + IVec3::new(n >> 2, (n >> 1) & 1, n & 1);
                    trilinear.sample(m.transform_point3(c.as_dvec3()).as_vec3())
                })
                .collect();
            let n = 4096;
            let (mut s, mut s2) = (0.0f64, 0.0f64);
            for _ in 0..n {
                let u = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                let v = tap.sample_one_tap(p, u);
                assert!(
                    voxels.contains(&v),
                    "{precision:?} at {p}: {v} is none of {voxels:?}"
                );
                (s, s2) = (s + v as f64, s2 + (v as f64).powi(2));
            }
            let mean = s / n as f64;
            let se = ((s2 / n as f64 - mean * mean).max(0.0) / n as f64).sqrt();
            if se > 0.0 {
                spread += 1;
                let z = (mean - want) / se;
                assert!(
                    z.abs() < 4.5,
                    "{precision:?} at {p}: mean {mean} against {want}, z {z}"
                );
            } else {
                assert!(
                    (mean - want).abs() <= 1e-6 * want.abs().max(1.0),
                    "{precision:?} at {p}"
                );
            }
        }
        assert!(
            spread > 50,
            "{precision:?}: the points missed the plume ({spread} spread)"
        );
    }
}

/// Writes a 20^3 block of `linear_field` at `first` under an axis-aligned map, and reads it.
fn axis_aligned_block_reads_exactly(first: IVec3) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("aligned.vdb");
    let n = 20;
    let values = linear_block(n);
    let m = DMat4::from_translation(DVec3::new(0.5, -1.25, 2.0))
        * DMat4::from_scale(DVec3::new(0.01, 0.015, 0.012));
    let mut w = VdbWriter::default();
    w.add_grid("aligned", m, Storage::Float).unwrap();
    w.set_block(first, IVec3::splat(n), &values).unwrap();
    w.write(&path).unwrap();
    let file = VdbFile::open(&path).unwrap();
    let mut sampler = file.scalar_grid("aligned").unwrap().sampler();
    assert_reads_linear_block(&mut sampler, m, first, &mut Rng::new(2, 0));
}

#[test]
fn an_axis_aligned_grid_reads_exactly_near_index_zero_and_far_from_it() {
    // The index map runs in double precision: at 2^17 voxels a float would place a point
    // only to 1/64 of a voxel (1e-3 of this field).
    axis_aligned_block_reads_exactly(IVec3::new(-4, 3, -10));
    axis_aligned_block_reads_exactly(IVec3::new(1 << 17, -(1 << 17), 5));
}
