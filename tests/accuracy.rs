//! The progressive render at the samples users render: within noise of the exact-majorant
//! render at 64 spp, in passes of 4 and in one pass of 64, on a pure VDB scene (the
//! translated Blender cloud), on the multi-grid + noise scene and on the procedural
//! cloudscape.

mod common;

use common::*;
use nulltrack::measure::compare::{Agreement, agreement};
use nulltrack::measure::converge::Method;
use nulltrack::render::Renderer;
use nulltrack::scene::Scene;
use std::path::Path;
use std::sync::atomic::AtomicBool;

const SPP: u32 = 64;
/// 8x8-pixel blocks of a 128x128 image: 256 blocks.
const BLOCK: u32 = 8;
/// 4x4-pixel blocks: 1024.
const SMALL_BLOCK: u32 = 4;

fn render(name: &str, method: Method, seed: u64, pass_spp: u32) -> Renderer {
    render_with(name, method, seed, pass_spp, &[])
}

fn render_with(name: &str, method: Method, seed: u64, pass_spp: u32, sets: &[&str]) -> Renderer {
    let mut overrides = vec!["camera.resolution=[128, 128]".to_string()];
    overrides.extend(sets.iter().map(|s| s.to_string()));
    let base = Scene::load_with(&scene(name), &overrides).unwrap();
    let mut s = method.scene(&base, 0.0, Path::new("")).unwrap();
    s.file.render.seed = seed;
    let mut r = Renderer::new(&s).unwrap();
    r.render(SPP, pass_spp, None, &AtomicBool::new(false), |_, _, _| {
        Ok(())
    })
    .unwrap();
    r
}

/// Asserts that the progressive render agrees with the exact one, in passes of 4 and of 64.
fn assert_within_noise(name: &str) {
    let exact = render(name, Method::Bound, 1, SPP);
    let noise: Agreement = agreement(
        render(name, Method::Bound, 2, SPP).film(),
        exact.film(),
        BLOCK,
    );
    for pass_spp in [4, 64] {
        let p = agreement(
            render(name, Method::Progressive, 2, pass_spp).film(),
            exact.film(),
            BLOCK,
        );
        assert_agrees(&p, &noise, &format!("{name}, passes of {pass_spp}"));
    }
}

#[test]
fn a_pure_vdb_renders_within_noise_of_the_exact_majorant_at_64_spp() {
    assert_within_noise("cloud_vdb.toml");
}

#[test]
fn multi_grid_noise_renders_within_noise_of_the_exact_majorant_at_64_spp() {
    assert_within_noise("plume_detail.toml");
}

#[test]
fn grids_held_at_half_and_fp8_precision_render_within_noise_of_full_precision() {
    // The Blender cloud and the multi-grid plume (three grids and noise) with every float
    // grid held as halves, then as Fp8, against exact full-precision renders: within noise
    // as a second full-precision render is.
    for name in ["cloud_vdb.toml", "plume_detail.toml"] {
        let full = ["render.precision=\"full\""];
        let exact = render_with(name, Method::Bound, 1, SPP, &full);
        let noise = agreement(
            render_with(name, Method::Bound, 2, SPP, &full).film(),
            exact.film(),
            BLOCK,
        );
        for precision in ["half", "fp8"] {
            let set = format!("render.precision=\"{precision}\"");
            let held = render_with(name, Method::Bound, 2, SPP, &[&set]);
            let p = agreement(held.film(), exact.film(), BLOCK);
            assert_agrees(&p, &noise, &format!("{name} at {precision} precision"));
        }
    }
}

#[test]
fn importance_sampled_shadow_rays_render_within_noise_of_ratio_tracking() {
    // render.transmittance = "importance" changes every shadow ray's estimator: the image
    // agrees with the ratio-tracked exact render as a second ratio-tracked one does.
    let name = "cloud_vdb.toml";
    let exact = render(name, Method::Bound, 1, SPP);
    let noise = agreement(
        render(name, Method::Bound, 2, SPP).film(),
        exact.film(),
        BLOCK,
    );
    let sets = ["render.transmittance=\"importance\""];
    let importance = render_with(name, Method::Bound, 2, SPP, &sets);
    assert_eq!(
        importance.transmittance,
        nulltrack::tracking::Transmittance::Importance
    );
    let p = agreement(importance.film(), exact.film(), BLOCK);
    assert_agrees(&p, &noise, "importance-sampled ratio tracking");
}

#[test]
fn a_coloured_medium_renders_within_noise_of_the_exact_majorant_at_64_spp() {
    // Chromatic extinction and albedo on the multi-grid + noise scene: the progressive,
    // learned majorant (of the largest channel) against the exact one, in passes of 4.
    // In 4x4-pixel blocks (1024): in 8x8 blocks its reference pair's block z^2 has a
    // standard error of 0.20-0.25 of its mean (full and half precision), 2.3-2.8x a
    // chi-square's over 256 blocks, near the 3x `assert_agrees` allows; in 4x4 blocks 0.10
    // (2.3x over 1024).
    let name = "plume_detail.toml";
    let sets = [
        "medium.extinction=[1.0, 0.7, 0.4]",
        "medium.albedo=[0.95, 0.8, 0.6]",
    ];
    let exact = render_with(name, Method::Bound, 1, SPP, &sets);
    let noise = agreement(
        render_with(name, Method::Bound, 2, SPP, &sets).film(),
        exact.film(),
        SMALL_BLOCK,
    );
    let p = agreement(
        render_with(name, Method::Progressive, 2, 4, &sets).film(),
        exact.film(),
        SMALL_BLOCK,
    );
    assert_agrees(&p, &noise, "coloured plume, passes of 4");
}

#[test]
fn an_emitting_medium_renders_within_noise_of_the_exact_majorant_at_64_spp() {
    // The procedural fireball: its majorant is learned (a graph of noise), and its emission
    // is collected at tentative collisions of the clamped medium.
    assert_within_noise("procedural_fire.toml");
}

#[test]
fn one_voxel_lookups_render_within_noise_of_trilinear_ones_and_never_above_the_majorant() {
    // A pure VDB under its tree's range (the default progressive majorant): each lookup
    // reads one voxel of the 8 (render.interpolation = "stochastic", the default there). The
    // image agrees with the trilinear exact render as a second trilinear one does, and no
    // voxel read exceeds its cell's majorant (the bound covers the trilinear stencil). On the
    // fire, in Blender's look, the emission's lookups read one voxel too: their picks must be
    // independent of the density's at the same point (its grids share one lattice). The
    // coloured smoke reads its albedo from grids (trilinear) at the collisions one-voxel
    // lookups decide; the moving fire reads the density where the velocity carries from,
    // under its bound over the blurred cells.
    let blender = "emission.look=\"blender\"";
    let bound = "render.majorant={ kind = \"grid\", source = \"bound\" }";
    for (name, extra) in [
        ("plume_vdb.toml", None),
        ("cloud_vdb.toml", None),
        ("fire.toml", Some(blender)),
        ("coloured_smoke.toml", None),
        ("fire_motion.toml", Some(bound)),
    ] {
        let mut trilinear = vec!["render.interpolation=\"trilinear\""];
        trilinear.extend(extra);
        let exact = render_with(name, Method::Bound, 1, SPP, &trilinear);
        assert!(!exact.one_tap());
        let noise = agreement(
            render_with(name, Method::Bound, 2, SPP, &trilinear).film(),
            exact.film(),
            BLOCK,
        );
        let mut sets = vec!["camera.resolution=[128, 128]".to_string()];
        sets.extend(extra.map(String::from));
        let mut s = Scene::load_with(&scene(name), &sets).unwrap();
        s.file.render.seed = 2;
        let mut r = Renderer::new(&s).unwrap();
        assert!(
            r.one_tap(),
            "{name}: stochastic lookups under the tree's range"
        );
        let (mut lookups, mut above) = (0, 0);
        r.render(SPP, 4, None, &AtomicBool::new(false), |_, report, _| {
            (lookups, above) = (lookups + report.stats.lookups, above + report.stats.above);
            Ok(())
        })
        .unwrap();
        assert!(lookups > 100_000, "{name}: {lookups} lookups");
        assert_eq!(above, 0, "{name}: one-voxel lookups above the majorant");
        let p = agreement(r.film(), exact.film(), BLOCK);
        assert_agrees(&p, &noise, &format!("{name}, one-voxel lookups"));
    }
}

/// Tests that take half a minute or more alone on a 2-core machine: the full suite runs them,
/// the quick tier (`scripts/test-quick.sh`) skips every `slow::` test.
mod slow {
    use super::*;

    #[test]
    fn the_procedural_cloudscape_renders_within_noise_of_the_exact_majorant_at_64_spp() {
        // Kilometres of noise down to 1 m, no file: the progressive majorant learns what the
        // pilot's random lookups missed in 62 m cells.
        assert_within_noise("cloudscape.toml");
    }
}
