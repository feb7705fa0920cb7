//! Farm work: a render split into partial renders merges into the whole render's image (sums
//! within float rounding, counts exact) in any order; partials of different renders,
//! overlapping passes and missing or corrupt files are refused by name; a resumed render
//! equals an uninterrupted one.

mod common;

use common::*;
use nulltrack::files::image::RgbImage;
use nulltrack::job::partial::Partial;
use std::path::{Path, PathBuf};

const SCENE: &str = "plume_detail.toml";

/// Renders the default scene small, 6 passes of 1 spp, with `args` (whose `--set` come
/// later, so they win), into `dir/name`.
fn render(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    render_scene(SCENE, dir, name, args)
}

/// As `render`, of the scene `file`.
fn render_scene(file: &str, dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let scene_path = scene(file);
    let mut all = vec![
        "render",
        scene_path.to_str().unwrap(),
        "--set",
        "camera.resolution=[48, 54]",
        "--set",
        "render.spp=6",
        "--pass-spp",
        "1",
        "--no-png",
        "-o",
        out.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let run = nulltrack(&all);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

fn merge(dir: &Path, parts: &[&Path]) -> std::process::Output {
    let out = dir.join("merged.exr");
    let mut args = vec!["merge", "-o", out.to_str().unwrap(), "--no-png"];
    args.extend(parts.iter().map(|p| p.to_str().unwrap()));
    nulltrack(&args)
}

/// Asserts two partials hold the same sums (to the rounding of f64 additions in another
/// order: the EXR keeps them bit for bit) and the same counts.
fn assert_same_sums(a: &Partial, b: &Partial) {
    assert_eq!(a.passes, b.passes);
    for (p, q) in a.film.pixels.iter().zip(&b.film.pixels) {
        assert_eq!(p.count, q.count);
        let scale = q.sum.abs().max_element().max(1e-3);
        assert!(
            (p.sum - q.sum).abs().max_element() <= 1e-12 * scale,
            "{} vs {}",
            p.sum,
            q.sum
        );
        let scale = q.sum_sq.abs().max_element().max(1e-3);
        assert!((p.sum_sq - q.sum_sq).abs().max_element() <= 1e-12 * scale);
    }
    assert_eq!(a.film.layers, b.film.layers);
    for (p, q) in a.film.sums.iter().zip(&b.film.sums) {
        assert!(
            (p - q).abs() <= 1e-12 * q.abs().max(1e-3),
            "layer sum {p} vs {q}"
        );
    }
}

#[test]
fn three_partials_merge_into_the_whole_render_in_any_order() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = d.join("pilot.ntmaj");
    let scene_path = scene(SCENE);
    let learn = nulltrack(&[
        "learn",
        scene_path.to_str().unwrap(),
        "-o",
        m.to_str().unwrap(),
        "--passes",
        "2",
        "--res",
        "48x54",
    ]);
    assert!(
        learn.status.success(),
        "{}",
        String::from_utf8_lossy(&learn.stderr)
    );
    let pilot = ["--majorant", m.to_str().unwrap()];
    // With layers: they merge exactly too.
    let layers = ["--set", "film.layers=[\"lights\", \"albedo\", \"depth\"]"];
    let with = |range: &'static str| [&pilot[..], &layers, &["--passes", range]].concat();
    let whole = render(d, "whole.exr", &with("1..6"));
    let parts = [
        render(d, "a.exr", &with("4..6")),
        render(d, "b.exr", &with("1..2")),
        render(d, "c.exr", &with("3..3")),
    ];
    let out = merge(d, &[&parts[0], &parts[1], &parts[2]]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let merged = Partial::read(&d.join("merged.exr")).unwrap();
    let whole = Partial::read(&whole).unwrap();
    assert_same_sums(&merged, &whole);
    assert_eq!(merged.film.samples_per_pixel(), 6);
    // The merged image is itself a partial: merged with nothing more it is unchanged, and
    // its mean is the whole render's.
    let img = RgbImage::read_exr(&d.join("merged.exr")).unwrap();
    let whole_img = RgbImage::read_exr(&d.join("whole.exr")).unwrap();
    let (e, _) = nulltrack::measure::compare::errors(&img.rgb, &whole_img.rgb);
    assert!(e < 1e-12, "MSE {e}");
}

/// The same as a library call (what a script or a Python module does): a job in parts K of
/// N, the parts merged, is the whole job of those passes; a part that gets no pass is
/// refused by name before anything renders.
#[test]
fn a_job_in_parts_through_the_library_merges_into_the_whole_job() {
    use nulltrack::job::output::OutputSpec;
    use nulltrack::job::{Event, Job, Passes, merge_files};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut base = nulltrack::scene::Scene::load(&scene(SCENE)).unwrap();
    base.file.camera.resolution = [32, 36];
    (base.file.render.spp, base.file.render.pass_spp) = (5, 1);
    base.validate().unwrap();
    let job = |passes, name: &str| Job {
        passes,
        output: OutputSpec {
            exr: Some(d.join(name)),
            png: false,
            ..OutputSpec::default()
        },
        ..Job::new(base.clone())
    };
    let never = std::sync::atomic::AtomicBool::new(false);
    let mut seen = 0;
    let whole = job(Passes::Range { first: 1, last: 5 }, "whole.exr")
        .run(&never, |e| seen += matches!(e, Event::Pass { .. }) as u32)
        .unwrap();
    assert_eq!((seen, whole[0].spp), (5, 5));
    // Five passes in three contiguous shares: 1, 2 and 2 passes.
    let mut parts = Vec::new();
    for k in [3, 1, 2] {
        let done = job(Passes::Part { k, n: 3 }, &format!("part{k}.exr"))
            .run(&never, |_| {})
            .unwrap();
        assert_eq!(done[0].passes.len(), if k == 1 { 1 } else { 2 }, "part {k}");
        parts.push(done[0].output.as_ref().unwrap().exr.clone());
    }
    let merged = merge_files(&parts, &d.join("merged.exr"), None, false, true).unwrap();
    assert_eq!(merged.passes, vec![(1, 5)]);
    assert_same_sums(&merged, &Partial::read(&d.join("whole.exr")).unwrap());
    let err = job(Passes::Part { k: 1, n: 6 }, "none.exr")
        .run(&never, |_| {})
        .unwrap_err();
    assert!(
        format!("{err:#}").contains("--part 1/6: the render has only 5 passes, none for this part"),
        "{err:#}"
    );
    assert!(!d.join("none.exr").exists());
}

#[test]
fn partials_of_different_renders_and_overlapping_passes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = render(d, "base.exr", &["--passes", "1..2"]);
    let cases: [(&str, Vec<&str>, &str); 5] = [
        (
            "seed.exr",
            vec!["--passes", "3..4", "--seed", "5"],
            "its seed is 5",
        ),
        (
            "res.exr",
            vec!["--passes", "3..4", "--set", "camera.resolution=[40, 54]"],
            "its resolution is 40x54",
        ),
        (
            "scene.exr",
            vec!["--passes", "3..4", "--set", "medium.density_scale=3"],
            "its scene is",
        ),
        (
            "settings.exr",
            vec![
                "--passes",
                "3..4",
                "--set",
                "render.estimator=\"unclamped\"",
            ],
            "its settings is",
        ),
        (
            "overlap.exr",
            vec!["--passes", "2..3"],
            "passes 2-3 overlap passes 1-2",
        ),
    ];
    for (name, args, needle) in cases {
        let other = render(d, name, &args);
        let out = merge(d, &[&base, &other]);
        let err = assert_clean_failure(&out, &[needle]);
        assert!(err.contains(name), "{name}: {err}");
        assert!(!d.join("merged.exr").exists(), "{name}: wrote a merge");
    }
    // A range beyond the render's passes is refused before anything is rendered.
    let scene_path = scene(SCENE);
    let beyond = d.join("beyond.exr");
    let out = nulltrack(&[
        "render",
        scene_path.to_str().unwrap(),
        "--res",
        "48x54",
        "--spp",
        "6",
        "--pass-spp",
        "1",
        "--passes",
        "7..9",
        "-o",
        beyond.to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["--passes 7..9", "only 6 passes"]);
    assert!(!beyond.exists());
    // A whole (learning) render and a frozen range do not mix either.
    let learning = render(d, "learning.exr", &[]);
    let out = merge(d, &[&base, &learning]);
    assert_clean_failure(&out, &["learning.exr", "frozen"]);
    // Missing and corrupt partials.
    let out = merge(d, &[&base, &d.join("missing.exr")]);
    assert_clean_failure(&out, &["missing.exr", "no such partial"]);
    let text = d.join("notes.exr");
    std::fs::write(&text, "not an image").unwrap();
    assert_clean_failure(&merge(d, &[&base, &text]), &["notes.exr"]);
    let plain = d.join("plain.exr");
    RgbImage {
        width: 48,
        height: 54,
        rgb: vec![glam::Vec3::ONE; 48 * 54],
        ..Default::default()
    }
    .write_exr(&plain)
    .unwrap();
    assert_clean_failure(
        &merge(d, &[&base, &plain]),
        &["plain.exr", "not a partial render"],
    );
}

#[test]
fn a_resumed_render_equals_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A learning render: the majorant learns between passes; the partial carries its state.
    let whole = render(d, "whole.exr", &[]);
    let first = render(d, "first.exr", &["--set", "render.spp=3"]);
    let resumed = render(d, "resumed.exr", &["--resume", first.to_str().unwrap()]);
    assert_same_sums(
        &Partial::read(&resumed).unwrap(),
        &Partial::read(&whole).unwrap(),
    );
    // A frozen range resumed by the same range.
    let part = render(d, "part.exr", &["--passes", "1..2"]);
    let whole_range = render(d, "range.exr", &["--passes", "1..6"]);
    let rest = render(
        d,
        "rest.exr",
        &["--passes", "1..6", "--resume", part.to_str().unwrap()],
    );
    assert_same_sums(
        &Partial::read(&rest).unwrap(),
        &Partial::read(&whole_range).unwrap(),
    );
    // A partial that does not start at pass 1 cannot be resumed.
    let late = render(d, "late.exr", &["--passes", "3..4"]);
    let scene_path = scene(SCENE);
    let out = nulltrack(&[
        "render",
        scene_path.to_str().unwrap(),
        "--res",
        "48x54",
        "--spp",
        "6",
        "--pass-spp",
        "1",
        "--passes",
        "1..6",
        "--resume",
        late.to_str().unwrap(),
        "-o",
        d.join("x.exr").to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["late.exr", "resumes from passes 1..N"]);
}

/// A learning render whose guesses settle between passes (the procedural fireball, coarse
/// cells) resumes exactly too: the settled cells travel in the partial's grid.
#[test]
fn a_resumed_render_whose_guesses_settle_equals_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let coarse = [
        "--set",
        "camera.resolution=[96, 108]",
        "--set",
        "render.majorant.resolution=16",
        "--set",
        "render.spp=12",
        "--set",
        "render.pass_spp=4",
    ];
    let fire = |name: &str, more: &[&str]| {
        render_scene(
            "procedural_fire.toml",
            d,
            name,
            &[&coarse[..], more].concat(),
        )
    };
    let whole = fire("whole.exr", &[]);
    let first = fire("first.exr", &["--set", "render.spp=4"]);
    let resumed = fire("resumed.exr", &["--resume", first.to_str().unwrap()]);
    let (a, b) = (
        Partial::read(&resumed).unwrap(),
        Partial::read(&whole).unwrap(),
    );
    assert_same_sums(&a, &b);
    assert_eq!(a.majorant, b.majorant, "the learned grids");
    // The grid's values follow its magic, resolution and bounds (`Majorant::to_bytes`).
    let grid = b
        .majorant
        .expect("a learning render's partial carries its grid");
    let settled = nulltrack::majorant::learn::settled(0.01);
    let n = grid[44..]
        .chunks_exact(4)
        .filter(|v| f32::from_le_bytes([v[0], v[1], v[2], v[3]]) == settled)
        .count();
    assert!(n > 100, "only {n} cells settled: the test shows nothing");
}

#[test]
fn frame_patterns_name_each_frame() {
    use nulltrack::scene::frame_path;
    let p = |s: &str| {
        frame_path(Path::new(s), 7)
            .unwrap()
            .map(|p| p.display().to_string())
    };
    assert_eq!(
        p("cache/smoke_####.vdb").as_deref(),
        Some("cache/smoke_0007.vdb")
    );
    assert_eq!(p("cache/smoke_#.vdb").as_deref(), Some("cache/smoke_7.vdb"));
    assert_eq!(p("f{frame}.vdb").as_deref(), Some("f7.vdb"));
    assert_eq!(p("f{frame:03}.vdb").as_deref(), Some("f007.vdb"));
    assert_eq!(p("plain.vdb"), None);
    // Absurd widths are refused by name (they panicked in the formatter), in a scene's node
    // and in -o, before anything renders.
    for bad in [
        "f{frame:099999999}.vdb",
        &format!("f{}.vdb", "#".repeat(11)),
    ] {
        let err = frame_path(Path::new(bad), 7).unwrap_err().to_string();
        assert!(err.contains(bad) && err.contains("at most 10"), "{err}");
    }
    let dir = tempfile::tempdir().unwrap();
    let seq = test_data("blob_sequence.toml");
    let text = std::fs::read_to_string(&seq)
        .unwrap()
        .replace("blob_####.vdb", "blob_{frame:099999999}.vdb");
    let wide = dir.path().join("wide.toml");
    std::fs::write(
        &wide,
        text.replace(
            "\"blob_",
            &format!("\"{}/blob_", seq.parent().unwrap().display()),
        ),
    )
    .unwrap();
    let out = nulltrack(&["render", wide.to_str().unwrap(), "--frames", "1-1"]);
    assert_clean_failure(&out, &["density node", "at most 10"]);
    let o = dir.path().join("out_{frame:099999999}.exr");
    let out = nulltrack(&[
        "render",
        seq.to_str().unwrap(),
        "--frames",
        "1-1",
        "--res",
        "8x8",
        "-o",
        o.to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["out_{frame:099999999}.exr", "at most 10"]);
}

#[test]
fn a_three_frame_sequence_renders_with_warm_started_majorants() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scene_file = test_data("blob_sequence.toml");
    let pattern = d.join("blob.####.exr");
    let out = nulltrack(&[
        "render",
        scene_file.to_str().unwrap(),
        "--frames",
        "1-3",
        "--set",
        "render.spp=4",
        "--set",
        "render.pass_spp=1",
        "--set",
        "camera.resolution=[48, 32]",
        "--no-png",
        "-o",
        pattern.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    for frame in 1..=3 {
        let p = Partial::read(&d.join(format!("blob.{frame:04}.exr"))).unwrap();
        assert_eq!(
            (p.passes.clone(), p.film.samples_per_pixel()),
            (vec![(1, 4)], 4)
        );
    }
    assert!(
        err.contains("warm-started from frame 1") && err.contains("warm-started from frame 2"),
        "{err}"
    );
    // The frames differ (the puff drifts): the sequence read each file.
    let a = RgbImage::read_exr(&d.join("blob.0001.exr")).unwrap();
    let c = RgbImage::read_exr(&d.join("blob.0003.exr")).unwrap();
    assert!(nulltrack::measure::compare::errors(&a.rgb, &c.rgb).0 > 1e-4);
    // Without a pattern, --frames is refused by name.
    let plain = scene(SCENE);
    let out = nulltrack(&["render", plain.to_str().unwrap(), "--frames", "1-2"]);
    assert_clean_failure(&out, &["plume_detail.toml", "names a sequence"]);
}

/// Runs `scripts/farm/NAME` into a temporary directory with the test suite's binary and
/// asserts that it succeeds and prints `ok`.
fn run_farm_script(name: &str, ok: &str) {
    let dir = tempfile::tempdir().unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scripts/farm")
        .join(name);
    let out = std::process::Command::new(script)
        .arg(dir.path().join("job"))
        .env("NULLTRACK_BIN", env!("CARGO_BIN_EXE_nulltrack"))
        .output()
        .unwrap_or_else(|e| panic!("run scripts/farm/{name}: {e}"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains(ok),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Tests that run a tool beside nulltrack (Blender, a scheduler, pip's packages), which
/// `scripts/setup.sh --tests` installs: the full suite runs them, the quick tier
/// (`scripts/test-quick.sh`) skips every `external::` test.
mod external {
    use super::*;

    #[test]
    fn the_open_job_description_job_runs_end_to_end() {
        // scripts/farm/openjd.sh runs scripts/farm/openjd.yaml with `openjd run` (openjd-cli,
        // which scripts/setup.sh --tests installs; missing, the script says so), three frames of pilots, partial renders and
        // merges, and fails unless each merged frame equals one machine's render.
        run_farm_script("openjd.sh", "OK: every merged frame equals");
    }

    #[test]
    fn the_slurm_job_runs_end_to_end() {
        // scripts/farm/slurm.sh starts a one-node Slurm cluster on the loopback address (as root,
        // with Debian's slurm-wlm, which scripts/setup.sh --tests installs), submits a pilot, an array of partial
        // renders and a merge with dependencies, and fails unless the merged frame equals one
        // machine's render.
        run_farm_script("slurm.sh", "OK: the merged frame equals");
    }
}
