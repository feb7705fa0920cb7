//! The stability suite (scenes/stress): assets and parameters that break other methods.
//! For each, the progressive method stays finite, and what it has not learned yet (lookups
//! above the majorant, bias against an exact-majorant render) falls with the passes, where
//! the pilot left anything to learn.

mod common;

use common::*;
use nulltrack::film::Film;
use nulltrack::measure::compare::REL_EPS;
use nulltrack::render::Renderer;
use nulltrack::scene::Scene;

fn stress(name: &str, sets: &[&str]) -> Renderer {
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Renderer::new(
        &Scene::load_with(&scene(&format!("stress/{name}.toml")), &o)
            .unwrap_or_else(|e| panic!("{name}: {e:#}")),
    )
    .unwrap_or_else(|e| panic!("{name}: {e:#}"))
}

/// The relative difference of the two images' mean radiance (a bias measure: averaging over
/// the image leaves little of either image's noise), and its standard error from the two
/// films' variances (channels taken as fully correlated, which can only overstate it).
fn bias(a: &Film, b: &Film) -> (f64, f64) {
    let n = a.pixels.len() as f64;
    let mean = |f: &Film| f.pixels.iter().map(|p| p.mean().element_sum()).sum::<f64>() / n;
    let var = |f: &Film| {
        f.pixels
            .iter()
            .map(|p| {
                p.variance_of_mean()
                    .to_array()
                    .map(f64::sqrt)
                    .iter()
                    .sum::<f64>()
                    .powi(2)
            })
            .sum::<f64>()
            / (n * n)
    };
    let scale = mean(b) + REL_EPS;
    (
        ((mean(a) - mean(b)) / scale).abs(),
        (var(a) + var(b)).sqrt() / scale,
    )
}

struct Progress {
    /// Lookups above the majorant over the first quarter of the passes, and over the last.
    first_above: u64,
    last_above: u64,
    bad_values: u64,
    /// (bias, its standard error) after the first pass and after all of them.
    error_after_1: (f64, f64),
    error_after_all: (f64, f64),
}

fn run(name: &str, passes: u32) -> Progress {
    // The whole table: the scene's own learning keys (a cold start's) do not apply to it.
    let mut exact = stress(
        name,
        &[
            "render.majorant={ kind = \"grid\", source = \"bound\" }",
            "render.seed=5",
        ],
    );
    for _ in 0..4 {
        exact.pass(8);
    }
    let reference = exact.film();
    let mut r = stress(name, &[]);
    let (mut above, mut bad, mut error_after_1) = (Vec::new(), 0, (0.0, 0.0));
    for pass in 0..passes {
        // Two samples per pixel per pass, so that even the first pass carries a variance.
        let stats = r.pass(2).stats;
        let film = r.film();
        assert!(
            film.pixels
                .iter()
                .all(|p| p.mean().is_finite() && p.variance_of_mean().is_finite()),
            "{name}: non-finite pixel after pass {pass}"
        );
        above.push(stats.above);
        bad += stats.bad_values;
        if pass == 0 {
            error_after_1 = bias(film, reference);
        }
    }
    Progress {
        first_above: above[..above.len() / 4].iter().sum(),
        last_above: above[above.len() - above.len() / 4..].iter().sum(),
        bad_values: bad,
        error_after_1,
        error_after_all: bias(r.film(), reference),
    }
}

#[test]
fn progressive_stays_finite_and_learns_on_every_stress_scene() {
    for name in [
        "tiny_initial",
        "spike",
        "thin_sheet",
        "high_frequency",
        "huge_scale",
        "far_away",
        "inside",
        "bad_values",
    ] {
        let p = run(name, 48);
        // Lookups above the majorant fall: the last quarter of the passes counts fewer than
        // the first by more than 2 standard errors of the difference (the counts as Poisson),
        // unless there are none. (A single pass's count, a few dozen on the slow learners,
        // moves by its own noise.)
        let (a, b) = (p.first_above as f64, p.last_above as f64);
        assert!(
            a - b > 2.0 * (a + b).sqrt() || a + b == 0.0,
            "{name}: lookups above the majorant {} in the first quarter of the passes, {} in the last",
            p.first_above,
            p.last_above
        );
        // Bias falls: by more than 4 standard errors of the difference, unless what is left
        // is already within 4 standard errors of none.
        let ((b1, s1), (b_all, s_all)) = (p.error_after_1, p.error_after_all);
        assert!(
            b_all < b1 - 4.0 * s1.hypot(s_all) || b_all < 4.0 * s_all,
            "{name}: bias (and its standard error) {:?} -> {:?}",
            p.error_after_1,
            p.error_after_all
        );
    }
}

#[test]
fn bad_voxels_are_counted_and_never_reach_the_image() {
    let p = run("bad_values", 4);
    assert!(p.bad_values > 0, "NaN, inf and negative voxels were read");
}

#[test]
fn an_empty_medium_renders_the_environment_exactly() {
    let mut r = stress("empty", &[]);
    let stats = r.pass(4).stats;
    let film = r.film();
    assert_eq!(stats.lookups, 0);
    let env = r.environment.as_ref().unwrap().radiance.as_dvec3();
    assert!(film.pixels.iter().all(|p| p.mean() == env));
}

#[test]
fn an_exploding_unclamped_estimator_is_counted_and_the_image_stays_finite() {
    // sigma_t up to 1e4 against a fixed majorant of 20: weighted delta tracking's weights
    // grow by about sigma / majorant per collision and overflow.
    let mut r = stress(
        "huge_scale",
        &[
            "render.estimator=\"unclamped\"",
            "render.majorant.source=\"fixed\"",
            "render.majorant.initial=20",
            "render.majorant.cap=false",
        ],
    );
    let stats = r.pass(4).stats;
    let film = r.film();
    assert!(stats.non_finite > 0, "the weights overflowed somewhere");
    assert!(
        film.pixels
            .iter()
            .all(|p| p.mean().is_finite() && p.variance_of_mean().is_finite())
    );
}

#[test]
fn an_absurd_density_scale_is_refused_before_it_hangs() {
    let scene = Scene::load_with(
        &scene("stress/huge_scale.toml"),
        &["medium.density_scale=1e12".to_string()],
    )
    .unwrap();
    let err = format!("{:#}", Renderer::new(&scene).err().expect("refused"));
    assert!(
        err.contains("medium.density_scale") && err.contains("absurd"),
        "{err}"
    );
}
