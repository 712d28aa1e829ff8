//! Numerical stability of every height solver, asserted where fast (the curves at 256²
//! and 8192² are in `cargo bench --bench solvers -- stress`, BENCHMARKS.md): θ noise,
//! checkerboard noise, masked pixels, the slope scale (α0 = 0.01° … 30°), and fields
//! with kinks and ridges. Every case has an exact solution (`solver::cases`).
//!
//! The third-order marching schemes (`fmm3`, `msfm3`) are held only to finite heights:
//! they are unstable, as these tests first showed (msfm3: 4.4 % on the 128² cone against
//! a 3.8 % bound, and above the Lipschitz bound under 0.001° noise; fmm3: 4.5 % on the
//! 256² cone), which is why neither is a default.

use oneshot_brdf::grid::Grid;
use oneshot_brdf::reconstruct::height::{HeightParams, Polarity, heights};
use oneshot_brdf::solver::cases::{Case, NoisePattern, cone, paper_trig, pyramid};
use oneshot_brdf::solver::{Cell, HeightSolver, Problem, SOLVER_NAMES, by_name};

fn solve(name: &str, c: &Case, slope: &[f64]) -> Vec<f64> {
    let h = by_name(name)
        .unwrap()
        .solve(&Problem {
            slope,
            ..c.problem()
        })
        .unwrap()
        .height_um;
    for (k, (v, cell)) in h.iter().zip(&c.cells).enumerate() {
        assert!(
            *cell != Cell::Unknown || v.is_finite(),
            "{name}: non-finite height {v} at cell {k}"
        );
    }
    h
}

/// Third-order marching: unstable (see the module doc).
fn third_order(name: &str) -> bool {
    name.ends_with('3')
}

fn stable() -> impl Iterator<Item = &'static str> {
    SOLVER_NAMES.into_iter().filter(|s| !third_order(s))
}

/// |Δh| ≤ reach · max|Δ tan α| for the exact solution; each solver's error under noise
/// stays within its noiseless error plus that bound, for uniform and checkerboard noise.
#[test]
fn noise_grows_the_error_no_more_than_the_lipschitz_bound() {
    let c = paper_trig(128, 1.0);
    for name in SOLVER_NAMES {
        let clean = c.errors(&solve(name, &c, &c.slope)).0;
        for pattern in [NoisePattern::Uniform, NoisePattern::Checkerboard] {
            for sigma in [0.001, 0.01, 0.1] {
                let (slope, worst) = c.noisy_slope(sigma, pattern);
                let e = c.errors(&solve(name, &c, &slope)).0;
                let bound = clean + c.reach_um * worst / c.peak_um;
                if !third_order(name) {
                    assert!(
                        e <= bound,
                        "{name}, {pattern:?} σ = {sigma}°: error {e} above bound {bound}"
                    );
                }
            }
        }
    }
}

/// The defect correction must not hand the odd–even mode back, doubled: its central
/// target cannot see a checkerboard, and before the defect was smoothed `fmm2dc2` had
/// 4× the plain march's error under ±0.01° checkerboard θ noise at 256² (0.12 % against
/// 0.030 %). Now each corrected solver stays within 10 % of the march it corrects
/// (measured: `fmm2dc1` 0.031 %, `fmm2dc2` and `fmm2dc3` 0.020 %).
#[test]
fn the_correction_does_not_amplify_checkerboard_noise() {
    let c = paper_trig(256, 1.0);
    let (slope, _) = c.noisy_slope(0.01, NoisePattern::Checkerboard);
    let plain = c.errors(&solve("fmm2", &c, &slope)).0;
    for name in ["fmm2dc1", "fmm2dc2", "fmm2dc3"] {
        let e = c.errors(&solve(name, &c, &slope)).0;
        assert!(e <= 1.1 * plain, "{name}: {e} against fmm2's {plain}");
    }
}

/// The equation scales: tan α → k·tan α gives h → k·h, so the relative error is the
/// same at α0 = 0.01° and 30° as at 1° (the paper's 2.3 % / 1.0 % at 1° / 10° is not a
/// property of the equation). Up to the input's rounding: the order 1–2 marching kernel
/// keeps tan α in single precision (relative 2⁻²⁴), and the solution is Lipschitz in
/// the slope with constant `reach_um`, so each scale's relative error may move by at
/// most `reach_um · 2⁻²⁴ · max tan α / peak` (~1e-7; the f64 solvers agree to 1e-9).
#[test]
fn the_relative_error_does_not_depend_on_the_slope_scale() {
    let base = paper_trig(96, 1.0);
    let rounding = |c: &Case| {
        let max_slope = c.slope.iter().fold(0.0f64, |m, &f| m.max(f.abs()));
        c.reach_um * max_slope * f64::from(f32::EPSILON) / 2.0 / c.peak_um
    };
    for name in SOLVER_NAMES {
        let e1 = base.errors(&solve(name, &base, &base.slope)).0;
        for a0 in [0.01, 30.0] {
            let c = paper_trig(96, a0);
            let e = c.errors(&solve(name, &c, &c.slope)).0;
            let bound = 1e-9 * e1 + rounding(&base) + rounding(&c);
            assert!(
                (e - e1).abs() <= bound,
                "{name}: α0 = {a0}° gives {e}, 1° gives {e1} (bound {bound})"
            );
        }
    }
}

/// A cone (kinks at apex and rim) and a square pyramid (diagonal ridges): the error
/// stays at the problem's own discretisation level, two cells of slope (the rim's
/// reference cells sit up to one cell outside the true edge).
#[test]
fn kinks_and_ridges_stay_within_two_cells_of_slope() {
    for (what, c) in [("cone", cone(128, 0.03)), ("pyramid", pyramid(128, 0.03))] {
        let bound = 2.0 * c.spacing_um / c.reach_um;
        for name in SOLVER_NAMES {
            let h = solve(name, &c, &c.slope);
            let e = c.errors(&h).0;
            if !third_order(name) {
                assert!(e <= bound, "{name} on the {what}: error {e} above {bound}");
            }
        }
    }
}

/// Masked pixels (NaN θ) through the reconstruct height stage: NaN exactly at the
/// masked pixels, never in valid ones (10 % masking once put NaN on valid flat pixels
/// enclosed by masked ones), and the error stays near the unmasked one: the harmonic
/// fill changes slopes by only O(spacing² · curvature).
#[test]
fn masked_pixels_stay_nan_and_never_spread() {
    let c = paper_trig(256, 1.0);
    for name in stable() {
        let clean = c.errors(&solve(name, &c, &c.slope)).0;
        for frac in [0.001, 0.01, 0.1] {
            let theta = c.masked_theta_deg(frac);
            let grid = Grid::from_vec(c.n, c.n, c.spacing_um, theta.clone()).unwrap();
            let s = by_name(name).unwrap();
            let pol = |_: usize, _: &[usize]| Polarity::Bump;
            let r = heights(
                &grid,
                &HeightParams {
                    flat_theta_deg: 0.0,
                    dead_zone_theta_deg: 0.0,
                    solver: s.as_ref(),
                    polarity: &pol,
                    margin_px: 2,
                    pins: &[],
                    contact_line: true,
                },
            )
            .unwrap();
            let mut worst: f64 = 0.0;
            for (k, h) in r.height_um.data().iter().enumerate() {
                if theta[k].is_nan() {
                    assert!(h.is_nan(), "{name}: masked pixel {k} got height {h}");
                } else {
                    assert!(
                        h.is_finite(),
                        "{name}, {frac}: valid pixel {k} has height {h}"
                    );
                    worst = worst.max((h - c.exact_um[k]).abs());
                }
            }
            let e = worst / c.peak_um;
            assert!(
                e <= 4.0 * clean,
                "{name}, {frac} masked: error {e}, unmasked {clean}"
            );
        }
    }
}

/// The DNN is held to finite heights on the same stress fields (a short training: its
/// accuracy is measured in the benchmark).
#[test]
fn the_dnn_gives_finite_heights_on_stress_fields() {
    use oneshot_brdf::solver::dnn::Dnn;
    let d = Dnn {
        width: 16,
        iterations: 100,
        ..Default::default()
    };
    let base = paper_trig(32, 1.0);
    let (checker, _) = base.noisy_slope(0.1, NoisePattern::Checkerboard);
    for (c, slope) in [
        (cone(32, 0.03), None),
        (pyramid(32, 0.03), None),
        (paper_trig(32, 30.0), None),
        (base.clone(), Some(checker)),
    ] {
        let slope = slope.unwrap_or_else(|| c.slope.clone());
        let h = d
            .solve(&Problem {
                slope: &slope,
                ..c.problem()
            })
            .unwrap()
            .height_um;
        assert!(h.iter().all(|v| v.is_finite()));
    }
}

/// Rough, terraced, creased and capped fields (and noisy and exact smooth ones) against
/// a 4×-refined fine-grid reference: the defect correction is worse than fmm2 on the
/// non-smooth ones, `auto` never measurably worse than fmm2 on any, and as accurate as
/// the defect correction on the smooth paper surface.
#[test]
fn auto_is_never_measurably_worse_than_fmm2() {
    use oneshot_brdf::solver::fields::{refined_reference, stress_fields};
    let err = |name: &str, c: &Case| {
        let sol = by_name(name).unwrap().solve(&c.problem()).unwrap();
        c.errors(&sol.height_um).0
    };
    for n in [128, 256] {
        let mut all: Vec<(String, Case)> = stress_fields()
            .into_iter()
            .map(|(k, f)| (k.to_string(), f.sample(n)))
            .collect();
        let mut noisy = paper_trig(n, 1.0);
        noisy.slope = noisy.noisy_slope(0.02, NoisePattern::Uniform).0;
        noisy.exact_um = refined_reference(n, n, noisy.spacing_um, &noisy.slope, &noisy.cells);
        all.push(("noisy".into(), noisy));
        all.push(("paper".into(), paper_trig(n, 1.0)));
        all.push(("cone".into(), cone(n, 0.03)));
        for (name, c) in &all {
            let (e2, edc, eauto) = (err("fmm2", c), err("fmm2dc2", c), err("auto", c));
            eprintln!("n={n} {name}: fmm2 {e2:.3e} fmm2dc2 {edc:.3e} auto {eauto:.3e}");
            assert!(eauto <= 1.1 * e2, "n={n} {name}: auto {eauto} vs fmm2 {e2}");
            if name.starts_with("rough") || name == "terraced" {
                assert!(
                    edc > 1.3 * e2,
                    "n={n} {name}: the field should stress the correction"
                );
            }
            if name == "paper" {
                assert!(
                    eauto <= 1.05 * edc,
                    "n={n}: auto keeps the correction's accuracy"
                );
            }
        }
        if n == 256 {
            let e = err("auto", &paper_trig(256, 1.0));
            assert!(e < 5e-5, "0.005 % at the paper's grid: {e}");
        }
    }
}
